"""One SDN replanning step: sample from real and negative observations with shared noises, then select.

This is the only place where the method's steps are put together; adapters know their model, the selection
module knows the math, and the policy classes only route ``predict_action_chunk`` here when SDN is on.
"""

from __future__ import annotations

import functools
import logging
import time
from collections.abc import Iterator
from typing import Any

import torch
from torch import Tensor

from lerobot_sdn.adapters.base import CandidateSampler, candidate_rounds, draw_noise
from lerobot_sdn.core.corruption import hides_objects, negative_observation, stack_observations
from lerobot_sdn.core.finite import check_candidates, check_observation
from lerobot_sdn.core.methods import Choice, Method, Observations
from lerobot_sdn.core.selection import SelectionResult, pick_settled
from lerobot_sdn.core.step import SDNStep
from lerobot_sdn.masking.missing import missing_objects
from lerobot_sdn.plumbing.compile import for_compile_model

logger = logging.getLogger("lerobot_sdn")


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
            sdn.registered_method.sampler(sampler, sdn, self.generator)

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
        masked = sdn.uses_negatives and hides_objects(sdn.corruption)
        missing = missing_objects(batch, image_keys, sdn.masking) if masked else None

        method = sdn.registered_method
        sampler = self._sampler(method)
        observations = method.observations(sdn)
        observation, noises = batch, noise
        if observations is Observations.NEGATIVE:
            observation = negative_observation(batch, sdn.corruption, image_keys)
        elif observations is Observations.REAL_AND_NEGATIVE:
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
        adaptive N, rounds until the pick has settled (:func:`~lerobot_sdn.core.selection.pick_settled`)."""
        sdn = self.policy_config.sdn
        positives = negatives = None
        selections: list[SelectionResult] = []
        for chunks in rounds:
            first = 0 if positives is None else positives.shape[1]
            check_candidates("real", chunks[:b], first)
            positives = _extended(positives, chunks[:b])
            if method.observations(sdn) is Observations.REAL_AND_NEGATIVE:
                check_candidates("negative", chunks[b:], first)
                negatives = _extended(negatives, chunks[b:])
            if sdn.adaptive and positives.shape[1] < sdn.fewest_candidates:
                continue  # too few candidates for the selection yet
            choice = method.choose(positives, negatives, sdn, horizons, self.generator)
            if missing is not None:
                choice = method.without_grounding(choice, missing.to(positives.device), positives, sdn, horizons)
            selections.append(choice.selection)
            if sdn.adaptive and pick_settled(selections, sdn.adaptive_patience):
                break
        if missing is not None:
            logger.warning("SDN: no object mask for environments %s, stage 1 skipped for them",
                           missing.nonzero()[:, 0].tolist())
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
        """The policy's sampler as ``compile_model`` has it run (:mod:`lerobot_sdn.plumbing.compile`), decided and logged
        at the first step."""
        sampler, description = for_compile_model(self.sampler, self.policy_config)
        if description is not None:
            logger.info(description)
        return sampler
