"""One SDN replanning step: sample from real and negative observations with shared noises, then select.

This is the only place where the method's steps are put together; adapters know their model, the selection
module knows the math, and the policy classes only route ``predict_action_chunk`` here when SDN is on.
"""

from __future__ import annotations

import dataclasses
import functools
import logging
import math
import time
from collections.abc import Iterator
from dataclasses import dataclass
from typing import Any

import torch
from torch import Tensor

from lerobot_sdn.adapters.base import CandidateSampler, candidate_rounds, draw_noise
from lerobot_sdn.compile import for_compile_model
from lerobot_sdn.corruption import negative_observation, stack_observations
from lerobot_sdn.finite import check_candidates, check_observation
from lerobot_sdn.masking.missing import missing_objects
from lerobot_sdn.methods import METHODS, Choice, Method
from lerobot_sdn.selection import SelectionResult, pick_settled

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
        adaptive_limit: with adaptive N, ``num_samples``, the most candidates the step could have sampled (the
            candidates it did sample are ``positives.shape[1]``, their noises ``noise``); ``None`` without.
    """

    chunk: Tensor
    positives: Tensor
    negatives: Tensor | None
    selection: SelectionResult
    noise: Tensor
    seconds: float
    method: str = "sdn"
    adaptive_limit: int | None = None

    @property
    def num_candidates(self) -> int:
        """Candidates sampled per environment and observation."""
        return self.positives.shape[1]

    def summary(self) -> str:
        """One log line: chosen candidates with the scores that were computed. A score no environment has (a
        stage that did not run, a baseline's pick) is left out, one that an environment lacks (its grounding
        skipped for a missing object) is ``-``: NaN marks a score not computed, never a value."""
        rows = torch.arange(self.chunk.shape[0])
        idx = self.selection.index.cpu()
        adaptive = "" if self.adaptive_limit is None else f" (adaptive, at most {self.adaptive_limit})"
        parts = [f"{self.method.upper()} picked {idx.tolist()} of {self.num_candidates}{adaptive}"]
        for label, scores in (("grounding R", self.selection.grounding), ("smoothness S", self.selection.smoothness)):
            picked = scores.cpu()[rows, idx].tolist()
            if not all(math.isnan(v) for v in picked):
                parts.append(f"{label}=[{', '.join('-' if math.isnan(v) else str(round(v, 4)) for v in picked)}]")
        return " | ".join([*parts, f"{self.seconds * 1000:.0f} ms"])


def _batch_size(batch: dict[str, Any]) -> int:
    for value in batch.values():
        if isinstance(value, Tensor) and value.ndim > 0:
            return value.shape[0]
    raise ValueError("the observation holds no batched tensor")


def _extended(candidates: Tensor | None, more: Tensor) -> Tensor:
    """``candidates`` ``(B, n, L, D)`` followed by ``more`` along the candidate axis."""
    return more if candidates is None else torch.cat([candidates, more], dim=1)


class SelectedDiffusionNoise:
    """Runs SDN for one policy; reads ``policy_config.sdn`` at every step, so settings may change between steps."""

    def __init__(self, sampler: CandidateSampler, policy_config: Any) -> None:
        self.sampler = sampler
        self.policy_config = policy_config
        sdn = getattr(policy_config, "sdn", None)
        self.generator = None if sdn is None or sdn.seed is None else torch.Generator().manual_seed(sdn.seed)
        self._eager_logged: set[str] = set()
        """Methods already logged as running eager under ``compile_model`` (logged once each)."""
        if sdn is not None and sdn.enable:
            # a method the model cannot run (guidance layers it lacks, a loop it cannot guide) is a setting
            # error now, when the policy is built, not at the first step of the first episode
            METHODS[sdn.method].sampler(sampler, sdn, self.generator)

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
        horizons = self.policy_config.sdn_horizons()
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
        sampler = self._sampler(method)
        observation, noises = batch, noise
        if sdn.uses_negatives:
            observation = stack_observations(batch, negative_observation(batch, sdn.corruption, image_keys))
            noises = torch.cat([noise, noise])
            prev = rtc_kwargs.get("prev_chunk_left_over")
            if prev is not None:
                rtc_kwargs = {**rtc_kwargs, "prev_chunk_left_over": torch.cat([prev, prev])}
        round_size = sdn.adaptive_round if sdn.adaptive else noise.shape[1]
        rounds = candidate_rounds(sampler, observation, noises, round_size, **rtc_kwargs)
        positives, negatives, choice = self._choose(method, rounds, b, horizons, missing)
        result = SDNStep(choice.chunk, positives, negatives, choice.selection, noise[:, : positives.shape[1]],
                         time.perf_counter() - start, sdn.method, sdn.num_samples if sdn.adaptive else None)
        logger.info(result.summary())
        return result

    def _choose(
        self, method: Method, rounds: Iterator[Tensor], b: int, horizons: tuple[int, int], missing: Tensor | None
    ) -> tuple[Tensor, Tensor | None, Choice]:
        """Positives, negatives and ``method``'s choice over the candidates of ``rounds`` (rows: ``b`` real
        observations, then their negatives when the method uses them): the one round of fixed N, or, with
        adaptive N, rounds until the pick has settled (:func:`~lerobot_sdn.selection.pick_settled`)."""
        sdn = self.policy_config.sdn
        missing = self._environments_without_masks(missing)
        positives = negatives = None
        selections: list[SelectionResult] = []
        for chunks in rounds:
            first = 0 if positives is None else positives.shape[1]
            check_candidates("real", chunks[:b], first)
            positives = _extended(positives, chunks[:b])
            if sdn.uses_negatives:
                check_candidates("negative", chunks[b:], first)
                negatives = _extended(negatives, chunks[b:])
            if sdn.adaptive and positives.shape[1] < sdn.fewest_candidates:
                continue  # too few candidates for the selection yet
            choice = method.choose(positives, negatives, sdn, horizons, self.generator)
            if missing is not None:
                choice = self._without_grounding(choice, missing.to(positives.device), positives, horizons)
            selections.append(choice.selection)
            if sdn.adaptive and pick_settled(selections, sdn.adaptive_patience):
                break
        return positives, negatives, choice

    def _sampler(self, method: Method) -> CandidateSampler:
        """``method``'s sampler; the policy's own runs compiled when ``compile_model`` asks for it."""
        sdn = self.policy_config.sdn
        sampler = method.sampler(self.sampler, sdn, self.generator)
        if sampler is self.sampler:
            return self._compiled
        if self._compiled is not self.sampler and sdn.method not in self._eager_logged:
            self._eager_logged.add(sdn.method)
            logger.warning("SDN: sdn.method=%r runs eager although compile_model=true: its guided sampler also "
                           "evaluates a perturbed branch (wng and acg through hooks on the action expert's "
                           "layers, which a compiled graph would not see)", sdn.method)
        return sampler

    @functools.cached_property
    def _compiled(self) -> CandidateSampler:
        """The policy's sampler as ``compile_model`` has it run (:mod:`lerobot_sdn.compile`), decided and logged
        at the first step."""
        sampler, description = for_compile_model(self.sampler, self.policy_config)
        if description is not None:
            logger.info(description)
        return sampler

    def _environments_without_masks(self, missing: Tensor | None) -> Tensor | None:
        """``missing`` (from :func:`~lerobot_sdn.masking.missing.missing_objects`) as the environments whose stage 1
        is skipped; an error for methods that cannot do without it."""
        if missing is None:
            return None
        envs = missing.nonzero()[:, 0].tolist()
        method = self.policy_config.sdn.method
        if method != "sdn":
            raise RuntimeError(f"object masks are missing for environments {envs} and sdn.method={method!r} "
                               "cannot run without them; set --policy.sdn.masking.on_missing_object=error to stop "
                               "at the masking step instead")
        logger.warning("SDN: no object mask for environments %s, stage 1 skipped for them", envs)
        return missing

    def _without_grounding(
        self, choice: Choice, missing: Tensor, positives: Tensor, horizons: tuple[int, int]
    ) -> Choice:
        """The ``missing`` environments have no object to hide (see :mod:`lerobot_sdn.masking.missing`: their
        negatives say nothing): those run stage 2 alone, as ``masking.on_missing_object='smoothness_only'`` allows."""
        sdn = self.policy_config.sdn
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
