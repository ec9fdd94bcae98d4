"""The test-time methods behind ``--policy.sdn.method``: one object per method, which owns its traits.

``SelectedDiffusionNoise.step`` runs every method the same way: draw ``method.num_candidates(sdn)`` noises per
environment, sample the candidates with the method's sampler from the observations it reads (the real one, the
real and the negative one with the same noises, or the negative one alone), then let the method choose one
chunk per environment. Each method also says what it needs from the policy (:mod:`lerobot_sdn.core.capabilities`),
whether adaptive N applies to it, and checks its own settings. Adding a method is adding one class here and its
instance to :data:`METHODS`; configuration, validation and the refusal messages ask this registry.
"""

from __future__ import annotations

import dataclasses
import enum
from dataclasses import dataclass
from typing import TYPE_CHECKING, ClassVar

import torch
from torch import Tensor

from lerobot_sdn.adapters.base import CandidateSampler
from lerobot_sdn.core.baselines.guidance import (
    GuidedSampler,
    IdentityAttentionBranch,
    PerturbedBranch,
    UnconditionalBranch,
    WhiteNoiseBranch,
)
from lerobot_sdn.core.baselines.pcd import contrast_decode
from lerobot_sdn.core.capabilities import Capability
from lerobot_sdn.core.selection import SelectionResult, density_scores, select
from lerobot_sdn.plumbing.errors import SDNConfigError

if TYPE_CHECKING:
    from lerobot_sdn.core.config import SDNConfig


class Observations(enum.Enum):
    """Which observations a method samples its candidates from."""

    REAL = "real"
    REAL_AND_NEGATIVE = "real and negative"
    NEGATIVE = "negative"


@dataclass
class Choice:
    """One chunk per environment and what the choice was based on.

    Attributes:
        chunk: ``(B, L, D)`` the chunk that runs.
        selection: the chosen candidate per environment with its scores (NaN where the method has none).
    """

    chunk: Tensor
    selection: SelectionResult


def unscored(index: Tensor, num_candidates: int) -> SelectionResult:
    """The selection record of a method without grounding or smoothness scores."""
    b = index.shape[0]
    nan = torch.full((b, num_candidates), float("nan"), device=index.device)
    shortlist = torch.arange(num_candidates, device=index.device).expand(b, num_candidates)
    return SelectionResult(index=index, grounding=nan, smoothness=nan.clone(), shortlist=shortlist)


def _pick(positives: Tensor, index: Tensor) -> Tensor:
    return positives[torch.arange(positives.shape[0], device=positives.device), index]


def _fail(name: str, problem: str, fix: str) -> None:
    raise SDNConfigError(f"sdn.{name}", problem, fix)


def _check_knn(sdn: SDNConfig, what: str, fix_other: str) -> None:
    """``knn_k`` and ``num_samples`` for a method that compares each candidate with its ``knn_k`` nearest."""
    if sdn.num_samples < 2:
        _fail("num_samples", f"{what} compares candidates: needs at least 2, got {sdn.num_samples}",
              f"raise --policy.sdn.num_samples{fix_other}")
    if not 0 < sdn.knn_k < sdn.num_samples:
        _fail("knn_k", f"must be in [1, num_samples - 1] = [1, {sdn.num_samples - 1}], got {sdn.knn_k}",
              "lower --policy.sdn.knn_k or raise --policy.sdn.num_samples")


class Method:
    """A value of ``sdn.method``: its traits, its settings check, its sampler and how it chooses.

    The defaults describe a method that samples ``num_samples`` candidates from the real observation with the
    policy's own sampler and needs nothing more from the policy.
    """

    name: ClassVar[str]
    """The value of ``sdn.method``."""

    summary: ClassVar[str]
    """What it does, in a few words (the README's settings table says the same)."""

    requires: ClassVar[frozenset[Capability]] = frozenset()
    """What the policy's adapter must be able to do, beyond what the corruption needs."""

    adaptive: ClassVar[bool] = False
    """Whether adaptive N (``sdn.adaptive``) applies: its stopping rule watches this method's pick."""

    def observations(self, sdn: SDNConfig) -> Observations:
        """The observations the candidates are sampled from."""
        return Observations.REAL

    def num_candidates(self, sdn: SDNConfig) -> int:
        """Chunks sampled per environment and observation."""
        return sdn.num_samples

    def grounds(self, sdn: SDNConfig) -> bool:
        """Whether SDN's stage 1 (grounding) runs."""
        return False

    def smooths(self, sdn: SDNConfig) -> bool:
        """Whether SDN's stage 2 (smoothness) runs."""
        return False

    def check(self, sdn: SDNConfig) -> None:
        """Raise :class:`SDNConfigError` for settings this method cannot run with."""

    def sampler(self, base: CandidateSampler, sdn: SDNConfig, generator: torch.Generator | None) -> CandidateSampler:
        """The sampler that draws the candidates, built from the policy's adapter."""
        return base

    def choose(self, positives: Tensor, negatives: Tensor | None, sdn: SDNConfig, horizons: tuple[int, int],
               generator: torch.Generator | None) -> Choice:
        """One chunk per environment from candidates ``(B, N, L, D)``; ``horizons`` are the resolved
        ``(grounding_horizon, smoothness_horizon)``."""
        raise NotImplementedError

    def without_grounding(self, choice: Choice, missing: Tensor, positives: Tensor, sdn: SDNConfig,
                          horizons: tuple[int, int]) -> Choice:
        """``choice`` where the ``missing`` environments' negatives hide nothing (no object mask, see
        :mod:`lerobot_sdn.masking.missing`); a method that cannot choose without them stops the step."""
        raise RuntimeError(f"object masks are missing for environments {missing.nonzero()[:, 0].tolist()} and "
                           f"sdn.method={self.name!r} cannot run without them; set "
                           "--policy.sdn.masking.on_missing_object=error to stop at the masking step instead")


class SDNSelection(Method):
    """``sdn``: the two-stage selection of :mod:`lerobot_sdn.core.selection`."""

    name = "sdn"
    summary = "stage 1 keeps the M best-grounded of N candidates, stage 2 runs the smoothest of them"
    adaptive = True

    def observations(self, sdn: SDNConfig) -> Observations:
        return Observations.REAL_AND_NEGATIVE if self.grounds(sdn) else Observations.REAL

    def grounds(self, sdn: SDNConfig) -> bool:
        return sdn.stages in ("full", "grounding")

    def smooths(self, sdn: SDNConfig) -> bool:
        return sdn.stages in ("full", "smoothness")

    def check(self, sdn: SDNConfig) -> None:
        if self.grounds(sdn):
            _check_knn(sdn, f"stages={sdn.stages!r}", " or set --policy.sdn.stages=smoothness")
        if self.grounds(sdn) and self.smooths(sdn) and not 0 < sdn.top_m <= sdn.num_samples:
            _fail("top_m", f"must be in [1, num_samples] = [1, {sdn.num_samples}], got {sdn.top_m}",
                  "lower --policy.sdn.top_m or raise --policy.sdn.num_samples")

    def choose(self, positives: Tensor, negatives: Tensor | None, sdn: SDNConfig, horizons: tuple[int, int],
               generator: torch.Generator | None) -> Choice:
        selection = select(positives, negatives, stages=sdn.stages, score=sdn.score, knn_k=sdn.knn_k,
                           top_m=sdn.top_m, grounding_horizon=horizons[0], smoothness_horizon=horizons[1],
                           ignore_dims=sdn.ignore_action_dims, energy_weight=sdn.energy_weight)
        return Choice(_pick(positives, selection.index), selection)

    def smoothest(self, positives: Tensor, sdn: SDNConfig, horizons: tuple[int, int]) -> Choice:
        """What stage 2 alone picks among all candidates (no negatives needed)."""
        return self.choose(positives, None, dataclasses.replace(sdn, stages="smoothness"), horizons, None)

    def without_grounding(self, choice: Choice, missing: Tensor, positives: Tensor, sdn: SDNConfig,
                          horizons: tuple[int, int]) -> Choice:
        """The ``missing`` environments run stage 2 alone, as ``masking.on_missing_object='smoothness_only'``
        allows."""
        fallback = self.smoothest(positives, sdn, horizons)
        keep, grounded = missing[:, None], choice.selection
        selection = SelectionResult(
            index=torch.where(missing, fallback.selection.index, grounded.index),
            grounding=grounded.grounding.masked_fill(keep, float("nan")),
            smoothness=torch.where(keep, fallback.selection.smoothness, grounded.smoothness),
            shortlist=grounded.shortlist,
        )
        return Choice(torch.where(keep[..., None], fallback.chunk, choice.chunk), selection)


class RandomPick(Method):
    """``best_of_n_random``: one of the N candidates uniformly at random: the cost of N, no criterion."""

    name = "best_of_n_random"
    summary = "N candidates, one drawn uniformly (SDN's cost, no criterion)"

    def choose(self, positives: Tensor, negatives: Tensor | None, sdn: SDNConfig, horizons: tuple[int, int],
               generator: torch.Generator | None) -> Choice:
        b, n = positives.shape[:2]
        device = positives.device if generator is None else generator.device
        index = torch.randint(n, (b,), generator=generator, device=device).to(positives.device)
        return Choice(_pick(positives, index), unscored(index, n))


class DensityPick(Method):
    """``density``: the candidate whose ``knn_k`` nearest other candidates are closest
    (:func:`~lerobot_sdn.core.selection.density_scores`): the densest mode of the real candidates, with no negative
    set (N chunks, no masks). A control for what stage 1 does without object information."""

    name = "density"
    summary = "N candidates, the one in the densest neighbourhood (k nearest), no negatives"

    def check(self, sdn: SDNConfig) -> None:
        _check_knn(sdn, "method='density'", "")

    def choose(self, positives: Tensor, negatives: Tensor | None, sdn: SDNConfig, horizons: tuple[int, int],
               generator: torch.Generator | None) -> Choice:
        density = density_scores(positives[:, :, : horizons[0]], sdn.knn_k)
        index = density.argmax(dim=-1)
        return Choice(_pick(positives, index), dataclasses.replace(unscored(index, positives.shape[1]),
                                                                   density=density))


class MaskedInput(Method):
    """``masked_input``: the policy's own single sample from the negative observation (the corruption applied
    to its input): the paper's diagnostic of whether the policy reads what the corruption hides."""

    name = "masked_input"
    summary = "one sample from the negative observation (does the policy read what it hides?)"

    def observations(self, sdn: SDNConfig) -> Observations:
        return Observations.NEGATIVE

    def num_candidates(self, sdn: SDNConfig) -> int:
        return 1

    def choose(self, positives: Tensor, negatives: Tensor | None, sdn: SDNConfig, horizons: tuple[int, int],
               generator: torch.Generator | None) -> Choice:
        index = torch.zeros(positives.shape[0], dtype=torch.long, device=positives.device)
        return Choice(positives[:, 0], unscored(index, positives.shape[1]))

    def without_grounding(self, choice: Choice, missing: Tensor, positives: Tensor, sdn: SDNConfig,
                          horizons: tuple[int, int]) -> Choice:
        """The sample stands: an environment with no object pixels (the cube out of sight, under a gripper) has
        nothing to zero-fill, so its masked view is the view itself; the step record still marks it (``-``)."""
        return choice


class ContrastDecoding(Method):
    """``pcd``: every chunk element from the real candidate the contrast prefers, see
    :mod:`lerobot_sdn.core.baselines.pcd`. The recorded index is the candidate that supplied most elements."""

    name = "pcd"
    summary = "per-element contrast of N real and N negative candidates (policy contrastive decoding)"

    def observations(self, sdn: SDNConfig) -> Observations:
        return Observations.REAL_AND_NEGATIVE

    def check(self, sdn: SDNConfig) -> None:
        if sdn.num_samples < 2:
            _fail("num_samples", f"method='pcd' estimates densities over candidates: needs at least 2, got "
                  f"{sdn.num_samples}", "raise --policy.sdn.num_samples")

    def choose(self, positives: Tensor, negatives: Tensor | None, sdn: SDNConfig, horizons: tuple[int, int],
               generator: torch.Generator | None) -> Choice:
        if negatives is None:
            raise ValueError("sdn.method='pcd' needs candidates from the negative observation")
        result = contrast_decode(positives, negatives, alpha=sdn.pcd.alpha, bandwidth_factor=sdn.pcd.bandwidth_factor,
                                 keep_threshold=sdn.pcd.keep_threshold, base_dims=sdn.pcd.base_dims)
        index = result.picks.flatten(1).mode(dim=1).values
        return Choice(result.chunk, unscored(index, positives.shape[1]))


class Guidance(Method):
    """``cfg``, ``wng``, ``acg``: one chunk per environment from a :class:`GuidedSampler`, whose velocity
    lerobot's Euler loop integrates."""

    def branch(self, base: CandidateSampler, sdn: SDNConfig, generator: torch.Generator | None) -> PerturbedBranch:
        """The perturbed branch the velocity is pushed away from."""
        raise NotImplementedError

    def num_candidates(self, sdn: SDNConfig) -> int:
        return 1

    def sampler(self, base: CandidateSampler, sdn: SDNConfig, generator: torch.Generator | None) -> CandidateSampler:
        return GuidedSampler(base, self.branch(base, sdn, generator), getattr(sdn, self.name).weight)

    def choose(self, positives: Tensor, negatives: Tensor | None, sdn: SDNConfig, horizons: tuple[int, int],
               generator: torch.Generator | None) -> Choice:
        index = torch.zeros(positives.shape[0], dtype=torch.long, device=positives.device)
        return Choice(positives[:, 0], unscored(index, positives.shape[1]))


class ClassifierFreeGuidance(Guidance):
    name = "cfg"
    summary = "classifier-free guidance: pushed away from the policy without its instruction"
    requires = frozenset({Capability.EULER_VELOCITY, Capability.INSTRUCTION})

    def branch(self, base: CandidateSampler, sdn: SDNConfig, generator: torch.Generator | None) -> PerturbedBranch:
        return UnconditionalBranch()


class WhiteNoiseGuidance(Guidance):
    name = "wng"
    summary = "white-noise guidance: pushed away from noisy action-expert hidden states"
    requires = frozenset({Capability.EULER_VELOCITY, Capability.EXPERT_LAYERS})

    def branch(self, base: CandidateSampler, sdn: SDNConfig, generator: torch.Generator | None) -> PerturbedBranch:
        return WhiteNoiseBranch(base, sdn.wng.layers, sdn.wng.noise_std, generator)


class ActionCoherenceGuidance(Guidance):
    name = "acg"
    summary = "action coherence guidance: pushed away from incoherent (self-attending) action tokens"
    requires = frozenset({Capability.EULER_VELOCITY, Capability.EXPERT_LAYERS})

    def branch(self, base: CandidateSampler, sdn: SDNConfig, generator: torch.Generator | None) -> PerturbedBranch:
        return IdentityAttentionBranch(base, sdn.acg.layers)


METHODS: dict[str, Method] = {
    method.name: method
    for method in (SDNSelection(), ClassifierFreeGuidance(), WhiteNoiseGuidance(), ActionCoherenceGuidance(),
                   ContrastDecoding(), RandomPick(), DensityPick(), MaskedInput())
}
"""Every value of ``sdn.method``."""
