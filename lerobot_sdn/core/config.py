"""Typed configuration of Selected Diffusion Noise, reachable as ``--policy.sdn.*``."""

from __future__ import annotations

import logging
from collections.abc import Callable
from dataclasses import dataclass, field
from typing import Literal

from lerobot_sdn.core.baselines.config import (
    GuidanceConfig,
    LayerGuidanceConfig,
    PCDConfig,
    WhiteNoiseGuidanceConfig,
)
from lerobot_sdn.core.capabilities import Capabilities, refusal
from lerobot_sdn.core.corruption import CORRUPTIONS, combined, corruption_parts
from lerobot_sdn.core.methods import METHODS, Method, Observations
from lerobot_sdn.core.setting_checks import check_field_values, refuse_unused
from lerobot_sdn.masking.config import MaskingConfig
from lerobot_sdn.plumbing.errors import SDNConfigError

STAGES = ("full", "grounding", "smoothness")
SCORES = ("paper", "official")

logger = logging.getLogger("lerobot_sdn")


def check_dims(name: str, dims: list[int], size: int) -> None:
    """Raise :class:`SDNConfigError` unless every index of ``dims`` names one of ``size`` dimensions
    (negative indices count from the end)."""
    outside = [d for d in dims if not -size <= d < size]
    if outside:
        raise SDNConfigError(name, f"{outside} outside the policy's {size} action dims", f"use indices in "
                             f"[{-size}, {size - 1}] (negative ones count from the end)")


@dataclass
class SDNConfig:
    """Selected Diffusion Noise settings of one policy.

    With ``enable=False`` (the default) the policy runs lerobot's own sampling, untouched.
    """

    enable: bool = False
    """Run SDN at every replanning step instead of the policy's single-noise sampler."""

    method: str = "sdn"
    """What runs at every replanning step when enabled, one of :data:`lerobot_sdn.core.methods.METHODS`: ``sdn``;
    the paper's baselines ``cfg``, ``wng``, ``acg`` (a guided velocity field, one chunk per step, settings
    below) and ``pcd`` (per-element contrast of the real and negative candidates); ``best_of_n_random`` (N
    candidates, one drawn uniformly: the cost of N without a criterion); the controls ``density`` (the densest
    of N candidates, no negatives) and ``masked_input`` (one sample from the negative observation)."""

    cfg: GuidanceConfig = field(default_factory=GuidanceConfig)
    """``method=cfg``: classifier-free guidance, the unconditional branch sees no instruction tokens."""

    wng: WhiteNoiseGuidanceConfig = field(default_factory=WhiteNoiseGuidanceConfig)
    """``method=wng``: white-noise guidance, Gaussian noise on the action expert's hidden states."""

    acg: LayerGuidanceConfig = field(default_factory=LayerGuidanceConfig)
    """``method=acg``: action coherence guidance, each action token attends only to itself in the layers."""

    pcd: PCDConfig = field(default_factory=PCDConfig)
    """``method=pcd``: policy contrastive decoding over ``num_samples`` real and negative candidates."""

    num_samples: int = 12
    """N: noises drawn per step; each yields one chunk from the real and one from the negative observation."""

    knn_k: int = 6
    """k of the k-nearest-neighbour grounding score; must be smaller than ``num_samples``."""

    top_m: int = 3
    """M: candidates that stage 1 (grounding) passes on to stage 2 (smoothness)."""

    adaptive: bool = False
    """Adaptive N: draw the ``num_samples`` noises up front, sample their candidates ``adaptive_round`` at a time
    (the prefix encoded once per step) and stop as soon as the pick has settled
    (:func:`lerobot_sdn.core.selection.pick_settled`), never beyond ``num_samples``; off, every step samples all N.
    Only for ``method=sdn``."""

    adaptive_round: int = 4
    """Adaptive N: candidates added per round; must divide ``num_samples``, so that every round has one shape
    (one compiled graph under ``compile_model``)."""

    adaptive_patience: int = 1
    """Adaptive N: consecutive rounds that must leave every environment's pick and stage-1 shortlist unchanged
    before the step stops; higher agrees more often with fixed N and samples more."""

    stages: Literal["full", "grounding", "smoothness"] = "full"
    """``full`` = grounding then smoothness; ``grounding`` or ``smoothness`` alone (the paper's ablations)."""

    score: Literal["paper", "official"] = "paper"
    """``paper``: mean kNN distances and JerkRMS as written in the paper; ``official``: the released code's
    log-ratio of summed squared kNN distances and standardised acceleration plus energy."""

    energy_weight: float = 0.05
    """Weight of the mean squared action in the ``official`` smoothness score (unused by ``paper``)."""

    grounding_horizon: int | None = None
    """Leading chunk steps that stage 1 compares; ``None`` means the policy's ``n_action_steps`` (what runs)."""

    smoothness_horizon: int | None = None
    """Leading chunk steps that stage 2 scores: an extended horizon, longer than the executed
    ``n_action_steps`` and at most ``chunk_size``; ``None`` means the whole chunk."""

    corruption: str = "mask"
    """How the negative observation is built (:data:`lerobot_sdn.core.corruption.CORRUPTIONS`): ``mask`` zero-fills
    object pixels given under ``observation.sdn_masks.<camera>``, ``text`` hides the instruction tokens,
    ``state`` zeroes the (normalised) proprioceptive state; several joined by ``+`` (``mask+text``) hide all of
    theirs in one negative observation."""

    mask_pad_px: int = 3
    """Pixels by which object masks are grown before zero-filling (the paper pads its boxes by 3)."""

    masking: MaskingConfig = field(default_factory=MaskingConfig)
    """Where the object masks of ``corruption='mask'`` come from and how they are drawn
    (``--policy.sdn.masking.*``)."""

    ignore_action_dims: list[int] = field(default_factory=list)
    """Action dimensions left out of the smoothness score, e.g. ALOHA's grippers ``[6, 13]``; negative indices
    count from the end."""

    seed: int | None = None
    """Seed of SDN's own noise generator, set once when the policy is built; ``None`` draws from torch's
    global generator like lerobot's sampler does."""

    record_candidates: bool = False
    """lerobot-eval also writes every replanning step's candidates from the real observation (in the policy's
    output space), their scores and the pick to ``sdn_candidates.jsonl`` beside ``eval_info.json``, one line
    per step and environment (N chunks a line: large)."""

    def __post_init__(self) -> None:
        def fail(name: str, problem: str, fix: str) -> None:
            raise SDNConfigError(f"sdn.{name}", problem, fix)

        def at_least(name: str, minimum: int, fix: str) -> None:
            value = getattr(self, name)
            if value is not None and value < minimum:
                fail(name, f"must be at least {minimum}, got {value}", fix)

        def choose(name: str, allowed: tuple[str, ...]) -> None:
            value = getattr(self, name)
            if value not in allowed:
                fail(name, f"{value!r} is not one of {allowed}", f"set --policy.sdn.{name} to one of them")

        check_field_values(self, "sdn.")
        for name, allowed in (("stages", STAGES), ("score", SCORES), ("method", tuple(METHODS))):
            choose(name, allowed)
        try:
            corruption_parts(self.corruption)
        except ValueError as error:
            fail("corruption", str(error), "set --policy.sdn.corruption to one of them (or mask+text, ...)")
        for name in ("cfg", "wng", "acg", "pcd"):
            getattr(self, name).check(f"sdn.{name}")
            if self.method != name:
                refuse_unused(getattr(self, name), f"sdn.{name}.", None, f"sdn.method={name}",
                              f"method={self.method!r}")
        at_least("num_samples", 1, "raise --policy.sdn.num_samples")
        self.registered_method.check(self)
        at_least("mask_pad_px", 0, "set --policy.sdn.mask_pad_px=0 or more")
        at_least("energy_weight", 0, "set --policy.sdn.energy_weight=0 or more")
        at_least("adaptive_round", 1, "set --policy.sdn.adaptive_round to a divisor of num_samples")
        at_least("adaptive_patience", 1, "set --policy.sdn.adaptive_patience=1 or more")
        for name in ("grounding_horizon", "smoothness_horizon"):
            at_least(name, 1, f"set --policy.sdn.{name} to a number of steps, or leave it out for the default")
        if self.score == "paper":
            refuse_unused(self, "sdn.", ["energy_weight"], "sdn.score=official", "score='paper'")
        if not self.enable:
            refuse_unused(self, "sdn.", ["record_candidates"], "sdn.enable=true", "enable=false")
        if self.masking.source == "observation":  # the caller's masks are final
            refuse_unused(self, "sdn.", ["mask_pad_px"], "sdn.masking.source=grounded_sam2|simulator",
                          "masking.source='observation'")
        self._check_adaptive(fail)

    def check_for_policy(self, chunk_size: int, n_action_steps: int, action_dim: int | None) -> None:
        """The checks that need the policy: the method runs, horizons fit the chunk, dimension indices exist.

        ``action_dim`` is ``None`` while the policy's features are not known yet (``--policy.type`` before
        lerobot reads them from the dataset or env); the policy checks again when it is built.
        """
        if self.method != "sdn" and not self.enable:
            raise SDNConfigError("sdn.method", f"{self.method!r} is set but sdn.enable is false, so "
                                 "lerobot's own sampler would run instead", "add --policy.sdn.enable=true")
        self.horizons(chunk_size, n_action_steps)
        if action_dim is not None:
            check_dims("sdn.ignore_action_dims", self.ignore_action_dims, action_dim)
            check_dims("sdn.pcd.base_dims", self.pcd.base_dims, action_dim)
            ignored = {d % action_dim for d in self.ignore_action_dims}
            if self.uses_smoothness and len(ignored) == action_dim:
                raise SDNConfigError("sdn.ignore_action_dims", f"{self.ignore_action_dims} leaves none of "
                                     f"the {action_dim} action dims to score", "ignore fewer dimensions")

    def check_fits(self, capabilities: Capabilities) -> None:
        """Raise :class:`SDNConfigError` when the policy with ``capabilities`` cannot run ``method`` or build
        ``corruption``, naming the values that would fit."""
        for error in (refusal("sdn.method", self.registered_method, METHODS.values(), capabilities),
                      refusal("sdn.corruption", combined(self.corruption), CORRUPTIONS.values(), capabilities)):
            if error is not None:
                raise error

    def _check_adaptive(self, fail: Callable[[str, str, str], None]) -> None:
        if not self.adaptive:
            refuse_unused(self, "sdn.", ["adaptive_round", "adaptive_patience"], "sdn.adaptive=true",
                          "adaptive=false")
            return
        if not self.registered_method.adaptive:
            adaptive = [name for name, method in METHODS.items() if method.adaptive]
            needs = " or ".join(f"method={name!r}" for name in adaptive)
            fail("adaptive", f"the stopping rule watches SDN's two-stage pick, so it needs {needs}, "
                 f"got method={self.method!r}",
                 f"set --policy.sdn.adaptive=false or --policy.sdn.method={'|'.join(adaptive)}")
        if self.num_samples % self.adaptive_round:
            divisors = [d for d in range(1, self.num_samples + 1) if self.num_samples % d == 0]
            fail("adaptive_round", f"must divide num_samples={self.num_samples} (every round has the same "
                 f"shape), got {self.adaptive_round}", f"set --policy.sdn.adaptive_round to one of {divisors}")
        if self.adaptive_earliest_stop >= self.num_samples:
            logger.warning(
                "sdn.adaptive: with knn_k=%d, top_m=%d, adaptive_round=%d and adaptive_patience=%d the pick is "
                "first compared after %d candidates and can settle after %d at the earliest, so every step "
                "samples all num_samples=%d: choose a smaller adaptive_round or patience, or more num_samples",
                self.knn_k, self.top_m, self.adaptive_round, self.adaptive_patience,
                self.adaptive_earliest_stop - self.adaptive_patience * self.adaptive_round,
                self.adaptive_earliest_stop, self.num_samples)

    @property
    def adaptive_earliest_stop(self) -> int:
        """Adaptive N: the fewest candidates after which a step can stop (the first round with enough candidates
        for the selection, then ``adaptive_patience`` stable rounds)."""
        first = -(-self.fewest_candidates // self.adaptive_round) * self.adaptive_round
        return first + self.adaptive_patience * self.adaptive_round

    @property
    def fewest_candidates(self) -> int:
        """The fewest candidates the selection accepts under these settings (stage 1 compares each candidate
        with ``knn_k`` others, stage 2 needs ``top_m``)."""
        fewest = 1
        if self.uses_grounding:
            fewest = self.knn_k + 1
        if self.uses_grounding and self.uses_smoothness:
            fewest = max(fewest, self.top_m)
        return fewest

    @property
    def registered_method(self) -> Method:
        """The :data:`~lerobot_sdn.core.methods.METHODS` entry of ``method``."""
        return METHODS[self.method]

    @property
    def uses_grounding(self) -> bool:
        """Whether SDN's stage 1 (grounding) runs."""
        return self.registered_method.grounds(self)

    @property
    def uses_smoothness(self) -> bool:
        """Whether SDN's stage 2 (smoothness) runs."""
        return self.registered_method.smooths(self)

    @property
    def uses_negatives(self) -> bool:
        """Whether the method reads the negative observation (so it is built, with masks for ``mask``)."""
        return self.registered_method.observations(self) is not Observations.REAL

    @property
    def num_candidates(self) -> int:
        """Chunks sampled per environment and observation (1 for the guidance methods and ``masked_input``)."""
        return self.registered_method.num_candidates(self)

    def horizons(self, chunk_size: int, n_action_steps: int) -> tuple[int, int]:
        """``(grounding_horizon, smoothness_horizon)`` resolved and checked against the policy's chunk."""
        grounding = self.grounding_horizon or n_action_steps
        smoothness = self.smoothness_horizon or chunk_size
        for name, value in (("grounding_horizon", grounding), ("smoothness_horizon", smoothness)):
            if value > chunk_size:
                raise SDNConfigError(f"sdn.{name}", f"{value} exceeds the policy's chunk_size {chunk_size}",
                                     f"set --policy.sdn.{name} to at most {chunk_size}")
        if self.uses_smoothness:
            minimum = 4 if self.score == "paper" else 3
            if smoothness < minimum:
                raise SDNConfigError("sdn.smoothness_horizon", f"the {self.score} smoothness score needs at "
                                     f"least {minimum} steps, got {smoothness}",
                                     f"set --policy.sdn.smoothness_horizon to {minimum} or more")
            if smoothness <= n_action_steps < chunk_size:
                raise SDNConfigError("sdn.smoothness_horizon", f"{smoothness} must extend past the "
                                     f"{n_action_steps} executed steps (up to chunk_size {chunk_size})",
                                     "set --policy.sdn.smoothness_horizon in "
                                     f"[{n_action_steps + 1}, {chunk_size}]")
        return grounding, smoothness
