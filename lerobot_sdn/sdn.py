"""One SDN replanning step: sample from real and negative observations with shared noises, then select.

This is the only place where the method's steps are put together; adapters know their model, the selection
module knows the math, and the policy classes only route ``predict_action_chunk`` here when SDN is on.
"""

from __future__ import annotations

import dataclasses
import logging
import time
from dataclasses import dataclass
from typing import Any

import torch
from torch import Tensor

from lerobot_sdn.adapters.base import CandidateSampler, draw_noise, sample_candidates
from lerobot_sdn.corruption import negative_observation, stack_observations
from lerobot_sdn.finite import check_candidates, check_observation
from lerobot_sdn.masking.missing import missing_objects
from lerobot_sdn.methods import METHODS, Choice
from lerobot_sdn.selection import SelectionResult

logger = logging.getLogger("lerobot_sdn")


@dataclass
class SDNStep:
    """Everything one replanning step produced, kept on the policy for logging and metrics.

    Attributes:
        chunk: ``(B, L, D)`` the selected chunk per environment.
        positives: ``(B, N, L, D)`` candidates from the real observation.
        negatives: ``(B, N, L, D)`` candidates from the negative observation, or ``None`` without stage 1.
        selection: scores and the chosen index.
        noise: ``(B, N, L, noise_dim)`` the initial noises, shared by both sets.
        seconds: wall time of the step (sampling and selection).
        method: the ``sdn.method`` that ran (``sdn`` or a baseline, see :mod:`lerobot_sdn.methods`).
    """

    chunk: Tensor
    positives: Tensor
    negatives: Tensor | None
    selection: SelectionResult
    noise: Tensor
    seconds: float
    method: str = "sdn"

    def summary(self) -> str:
        """One log line: chosen candidates with their scores."""
        rows = torch.arange(self.chunk.shape[0])
        idx = self.selection.index.cpu()
        grounding = self.selection.grounding.cpu()[rows, idx]
        smoothness = self.selection.smoothness.cpu()[rows, idx]
        return (f"{self.method.upper()} picked {idx.tolist()} of {self.positives.shape[1]} | grounding R="
                f"{[round(v, 4) for v in grounding.tolist()]} | smoothness S={[round(v, 4) for v in smoothness.tolist()]}"
                f" | {self.seconds * 1000:.0f} ms")


def _batch_size(batch: dict[str, Any]) -> int:
    for value in batch.values():
        if isinstance(value, Tensor) and value.ndim > 0:
            return value.shape[0]
    raise ValueError("the observation holds no batched tensor")


class SelectedDiffusionNoise:
    """Runs SDN for one policy; reads ``policy_config.sdn`` at every step, so settings may change between steps."""

    def __init__(self, sampler: CandidateSampler, policy_config: Any) -> None:
        self.sampler = sampler
        self.policy_config = policy_config
        sdn = getattr(policy_config, "sdn", None)
        self.generator = None if sdn is None or sdn.seed is None else torch.Generator().manual_seed(sdn.seed)

    def noise_shape(self, batch_size: int) -> tuple[int, int, int, int]:
        """Shape of the candidate noises for ``batch_size`` environments."""
        sdn = self.policy_config.sdn
        return (batch_size, sdn.num_candidates, self.sampler.chunk_size, self.sampler.noise_dim)

    def step(
        self,
        batch: dict[str, Any],
        image_keys: list[str],
        noise: Tensor | None = None,
        **rtc_kwargs: Any,
    ) -> SDNStep:
        """Select one chunk per environment of ``batch`` (the policy's preprocessed input).

        Args:
            batch: the observation batch as the policy's ``predict_action_chunk`` receives it.
            image_keys: camera keys of the batch that the model reads (masked by ``corruption="mask"``).
            noise: optional ``(B, N, chunk_size, noise_dim)`` candidate noises; drawn when omitted.
            **rtc_kwargs: ``inference_delay``, ``prev_chunk_left_over`` ``(B, T, A)``, ``execution_horizon``:
                RTC guidance applied to every candidate of both sets.
        """
        start = time.perf_counter()
        sdn = self.policy_config.sdn
        grounding_horizon, smoothness_horizon = self.policy_config.sdn_horizons()
        b = _batch_size(batch)
        expected = self.noise_shape(b)
        device = next(v.device for v in batch.values() if isinstance(v, Tensor))
        if noise is None:
            noise = draw_noise(expected, device, self.generator)
        elif tuple(noise.shape) != expected:
            raise ValueError(f"with SDN on, noise must hold one noise per candidate: shape {expected} "
                             f"(B, sdn.num_candidates, chunk_size, noise_dim), got {tuple(noise.shape)}")
        unknown = set(rtc_kwargs) - {"inference_delay", "prev_chunk_left_over", "execution_horizon"}
        if unknown:
            raise TypeError(f"SDN got unexpected keyword arguments {sorted(unknown)}")
        check_observation(batch)
        masked = sdn.uses_negatives and sdn.corruption == "mask"
        missing = missing_objects(batch, image_keys, sdn.masking) if masked else None

        method = METHODS[sdn.method]
        sampler = method.sampler(self.sampler, sdn, self.generator)
        if sdn.uses_negatives:
            negative = negative_observation(batch, sdn.corruption, image_keys)
            prev = rtc_kwargs.get("prev_chunk_left_over")
            if prev is not None:
                rtc_kwargs = {**rtc_kwargs, "prev_chunk_left_over": torch.cat([prev, prev])}
            both = sample_candidates(sampler, stack_observations(batch, negative), torch.cat([noise, noise]),
                                     **rtc_kwargs)
            positives, negatives = both[:b], both[b:]
        else:
            positives, negatives = sample_candidates(sampler, batch, noise, **rtc_kwargs), None
        check_candidates("real", positives)
        if negatives is not None:
            check_candidates("negative", negatives)

        horizons = (grounding_horizon, smoothness_horizon)
        choice = method.choose(positives, negatives, sdn, horizons, self.generator)
        if missing is not None:
            choice = self._without_grounding(choice, missing.to(positives.device), positives, horizons)
        result = SDNStep(choice.chunk, positives, negatives, choice.selection, noise, time.perf_counter() - start,
                         sdn.method)
        logger.info(result.summary())
        return result

    def _without_grounding(
        self, choice: Choice, missing: Tensor, positives: Tensor, horizons: tuple[int, int]
    ) -> Choice:
        """The ``missing`` environments have no object to hide (see :mod:`lerobot_sdn.masking.missing`: their
        negatives say nothing): those run stage 2 alone, as ``masking.on_missing_object='smoothness_only'`` allows."""
        sdn = self.policy_config.sdn
        if sdn.method != "sdn":
            raise RuntimeError(f"object masks are missing for environments {missing.nonzero()[:, 0].tolist()} and "
                               f"sdn.method={sdn.method!r} cannot run without them; set "
                               "--policy.sdn.masking.on_missing_object=error to stop at the masking step instead")
        logger.warning("SDN: no object mask for environments %s, stage 1 skipped for them",
                       missing.nonzero()[:, 0].tolist())
        fallback = METHODS["sdn"].choose(positives, None, dataclasses.replace(sdn, stages="smoothness"), horizons,
                                         self.generator)
        keep, grounded = missing[:, None], choice.selection
        selection = SelectionResult(
            index=torch.where(missing, fallback.selection.index, grounded.index),
            grounding=grounded.grounding.masked_fill(keep, float("nan")),
            smoothness=torch.where(keep, fallback.selection.smoothness, grounded.smoothness),
            shortlist=grounded.shortlist,
        )
        return Choice(torch.where(keep[..., None], fallback.chunk, choice.chunk), selection)
