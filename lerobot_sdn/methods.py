"""The test-time methods behind ``--policy.sdn.method``.

``SelectedDiffusionNoise.step`` runs every method the same way: draw ``sdn.num_candidates`` noises per
environment, sample the candidates with the method's sampler from the real observation (and, when
``sdn.uses_negatives``, from the negative one with the same noises), then let the method choose one chunk per
environment. A method is therefore two things: the sampler it integrates, and how it chooses.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass
from typing import Protocol

import torch
from torch import Tensor

from lerobot_sdn.adapters.base import CandidateSampler, SelfIntegratingSampler
from lerobot_sdn.baselines.guidance import (
    GuidedSampler,
    IdentityAttentionBranch,
    PerturbedBranch,
    UnconditionalBranch,
    WhiteNoiseBranch,
)
from lerobot_sdn.baselines.pcd import contrast_decode
from lerobot_sdn.config import SDNConfig
from lerobot_sdn.errors import SDNConfigError
from lerobot_sdn.selection import SelectionResult, select


@dataclass
class Choice:
    """One chunk per environment and what the choice was based on.

    Attributes:
        chunk: ``(B, L, D)`` the chunk that runs.
        selection: the chosen candidate per environment with its scores (NaN where the method has none).
    """

    chunk: Tensor
    selection: SelectionResult


class Method(Protocol):
    """A value of ``sdn.method``."""

    def sampler(
        self, base: CandidateSampler, sdn: SDNConfig, generator: torch.Generator | None
    ) -> CandidateSampler:
        """The sampler that draws the candidates, built from the policy's adapter."""

    def choose(
        self,
        positives: Tensor,
        negatives: Tensor | None,
        sdn: SDNConfig,
        horizons: tuple[int, int],
        generator: torch.Generator | None,
    ) -> Choice:
        """One chunk per environment from candidates ``(B, N, L, D)``; ``horizons`` are the resolved
        ``(grounding_horizon, smoothness_horizon)``."""


def unscored(index: Tensor, num_candidates: int) -> SelectionResult:
    """The selection record of a method without grounding or smoothness scores."""
    b = index.shape[0]
    nan = torch.full((b, num_candidates), float("nan"), device=index.device)
    shortlist = torch.arange(num_candidates, device=index.device).expand(b, num_candidates)
    return SelectionResult(index=index, grounding=nan, smoothness=nan.clone(), shortlist=shortlist)


def _pick(positives: Tensor, index: Tensor) -> Tensor:
    return positives[torch.arange(positives.shape[0], device=positives.device), index]


class PolicySamplerMethod:
    """A method that samples with the policy's own sampler and differs only in how it chooses."""

    def sampler(
        self, base: CandidateSampler, sdn: SDNConfig, generator: torch.Generator | None
    ) -> CandidateSampler:
        return base


class SDNSelection(PolicySamplerMethod):
    """``sdn``: the two-stage selection of :mod:`lerobot_sdn.selection`."""

    def choose(
        self,
        positives: Tensor,
        negatives: Tensor | None,
        sdn: SDNConfig,
        horizons: tuple[int, int],
        generator: torch.Generator | None,
    ) -> Choice:
        selection = select(
            positives,
            negatives,
            stages=sdn.stages,
            score=sdn.score,
            knn_k=sdn.knn_k,
            top_m=sdn.top_m,
            grounding_horizon=horizons[0],
            smoothness_horizon=horizons[1],
            ignore_dims=sdn.ignore_action_dims,
            energy_weight=sdn.energy_weight,
        )
        return Choice(_pick(positives, selection.index), selection)


class RandomPick(PolicySamplerMethod):
    """``best_of_n_random``: one of the N candidates uniformly at random: the cost of N, no criterion."""

    def choose(
        self,
        positives: Tensor,
        negatives: Tensor | None,
        sdn: SDNConfig,
        horizons: tuple[int, int],
        generator: torch.Generator | None,
    ) -> Choice:
        b, n = positives.shape[:2]
        device = positives.device if generator is None else generator.device
        index = torch.randint(n, (b,), generator=generator, device=device).to(positives.device)
        return Choice(_pick(positives, index), unscored(index, n))


class ContrastDecoding(PolicySamplerMethod):
    """``pcd``: every chunk element from the real candidate the contrast prefers, see
    :mod:`lerobot_sdn.baselines.pcd`. The recorded index is the candidate that supplied most elements."""

    def choose(
        self,
        positives: Tensor,
        negatives: Tensor | None,
        sdn: SDNConfig,
        horizons: tuple[int, int],
        generator: torch.Generator | None,
    ) -> Choice:
        if negatives is None:
            raise ValueError("sdn.method='pcd' needs candidates from the negative observation")
        result = contrast_decode(
            positives,
            negatives,
            alpha=sdn.pcd.alpha,
            bandwidth_factor=sdn.pcd.bandwidth_factor,
            keep_threshold=sdn.pcd.keep_threshold,
            base_dims=sdn.pcd.base_dims,
        )
        index = result.picks.flatten(1).mode(dim=1).values
        return Choice(result.chunk, unscored(index, positives.shape[1]))


BranchFactory = Callable[[CandidateSampler, SDNConfig, "torch.Generator | None"], PerturbedBranch]


class Guidance:
    """``cfg``, ``wng``, ``acg``: one chunk per environment from a :class:`GuidedSampler`."""

    def __init__(self, name: str, branch: BranchFactory) -> None:
        self.name = name
        self.branch = branch

    def sampler(
        self, base: CandidateSampler, sdn: SDNConfig, generator: torch.Generator | None
    ) -> CandidateSampler:
        if isinstance(base, SelfIntegratingSampler):
            # the guided velocity would be integrated by lerobot's Euler loop, not the model's own
            raise SDNConfigError("sdn.method", f"{self.name!r} guides lerobot's Euler integrator, and "
                                 f"{type(base).__name__} integrates with its own loop", "use sdn, pcd or best_of_n_random")
        return GuidedSampler(base, self.branch(base, sdn, generator), getattr(sdn, self.name).weight)

    def choose(
        self,
        positives: Tensor,
        negatives: Tensor | None,
        sdn: SDNConfig,
        horizons: tuple[int, int],
        generator: torch.Generator | None,
    ) -> Choice:
        index = torch.zeros(positives.shape[0], dtype=torch.long, device=positives.device)
        return Choice(positives[:, 0], unscored(index, positives.shape[1]))


METHODS: dict[str, Method] = {
    "sdn": SDNSelection(),
    "best_of_n_random": RandomPick(),
    "pcd": ContrastDecoding(),
    "cfg": Guidance("cfg", lambda base, sdn, generator: UnconditionalBranch(base)),
    "wng": Guidance(
        "wng",
        lambda base, sdn, generator: WhiteNoiseBranch(base, sdn.wng.layers, sdn.wng.noise_std, generator),
    ),
    "acg": Guidance("acg", lambda base, sdn, generator: IdentityAttentionBranch(base, sdn.acg.layers)),
}
"""Every value of ``sdn.method``, keyed as in ``lerobot_sdn.config.METHODS``."""
