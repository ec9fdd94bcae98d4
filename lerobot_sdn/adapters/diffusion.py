"""Adapter for lerobot's Diffusion Policy: the observation encoder once, the 1-D UNet per scheduler step.

Diffusion Policy differs from the flow-matching policies in three ways that shape this adapter:

* It denoises with a diffusers scheduler (DDPM or DDIM) rather than lerobot's Euler integrator, so it brings
  its own loop (:class:`~lerobot_sdn.adapters.base.SelfIntegratingSampler`): the UNet runs on all rows at
  once per scheduler step, and the scheduler's own ``step`` does the update.
* DDPM adds fresh noise at every step but the last. That noise is part of a candidate's noise too: it is
  drawn from a generator seeded by the candidate's initial noise (:func:`step_noise_seed`), once per row,
  so a candidate sampled from the real and from the negative observation gets the same per-step noise (the
  contrast between the sets then measures the observation, not sampling noise), and replaying an initial
  noise replays the candidate. DDIM (``eta = 0``) is deterministic and draws nothing.
* It predicts ``horizon`` steps starting ``n_obs_steps - 1`` steps in the past and executes
  ``n_action_steps`` of them from the current step on. A candidate, as SDN scores it, starts at the current
  step (:meth:`DiffusionCandidateSampler.decode`), so grounding compares what is executed and smoothness
  the horizon past it.

The observation SDN works on keeps the history per camera (:func:`with_history`),
``observation.images.<camera>`` ``(B, n_obs_steps, 3, H, W)`` with one object mask per frame, so that the
negative observation masks every frame of the history.
"""

from __future__ import annotations

import hashlib
from typing import Any

import torch
from lerobot.utils.constants import OBS_ENV_STATE, OBS_IMAGES, OBS_STATE
from torch import Tensor

from lerobot_sdn.adapters.base import Prefix, refuse_rtc
from lerobot_sdn.core.capabilities import Capabilities, Capability


def step_noise_seed(initial_noise: Tensor) -> int:
    """Seed of the per-step noise of the candidate whose initial noise is ``initial_noise``: a hash of its
    float32 values, so the same initial noise always gets the same per-step noise."""
    data = initial_noise.detach().to("cpu", torch.float32).contiguous().numpy().tobytes()
    return int.from_bytes(hashlib.blake2b(data, digest_size=8).digest(), "little") & (2**63 - 1)


def step_noise_generators(noise: Tensor) -> list[torch.Generator]:
    """One generator per row of ``noise`` ``(rows, horizon, action_dim)``, seeded by :func:`step_noise_seed`;
    on the CPU, where diffusers draws for CPU generators before moving the noise to the model's device."""
    return [torch.Generator().manual_seed(step_noise_seed(row)) for row in noise]


def with_history(batch: dict[str, Any], frame_ndims: dict[str, int], n_obs_steps: int) -> dict[str, Any]:
    """``batch`` with each key of ``frame_ndims`` that it holds laid out as ``(B, n_obs_steps, ...)``.

    ``frame_ndims[key]`` is the number of dims of one batched frame (``(B, 3, H, W)``: 4). lerobot's
    ``select_action`` hands over stacked history queues; a direct call with single frames stands for a
    history of one frame, which lerobot's ``predict_action_chunk`` accepts only when ``n_obs_steps == 1``.
    """
    history = dict(batch)
    for key, frame_ndim in frame_ndims.items():
        if key not in batch:
            continue
        value = batch[key]
        if value.ndim == frame_ndim and n_obs_steps == 1:
            history[key] = value.unsqueeze(1)
        elif value.ndim != frame_ndim + 1 or value.shape[1] != n_obs_steps:
            raise ValueError(f"{key} has shape {tuple(value.shape)}: the policy reads a history of n_obs_steps="
                             f"{n_obs_steps} frames, (B, {n_obs_steps}, ...); select_action keeps that history "
                             "for you")
    return history


class DiffusionCandidateSampler:
    """lerobot's Diffusion Policy seen as ``noise -> chunk``; the noise covers the whole predicted horizon."""

    capabilities = Capabilities("diffusion", frozenset({Capability.IMAGES, Capability.STATE}), {
        Capability.INSTRUCTION: "Diffusion Policy reads no instruction",
        Capability.EULER_VELOCITY: "Diffusion Policy denoises with its own DDPM/DDIM loop over a 1-D UNet",
        Capability.EXPERT_LAYERS: "Diffusion Policy's 1-D UNet has no transformer action expert",
    })

    lerobot_compiled_denoiser = "DiffusionModel.unet"
    """With ``compile_model=true`` lerobot compiles the UNet when it builds the model, and :meth:`velocity`
    calls that module: SDN compiles nothing more (:mod:`lerobot_sdn.plumbing.compile`)."""

    def __init__(self, policy: Any) -> None:
        self.policy = policy

    @property
    def model(self) -> Any:
        return self.policy.diffusion

    @property
    def chunk_size(self) -> int:
        return self.policy.config.horizon

    @property
    def noise_dim(self) -> int:
        return self.policy.config.action_feature.shape[0]

    @property
    def num_steps(self) -> int:
        return self.model.num_inference_steps

    @property
    def first_executed_step(self) -> int:
        """Index, within the predicted horizon, of the action executed at the current step."""
        return self.policy.config.n_obs_steps - 1

    def encode(self, batch: dict[str, Any]) -> Prefix:
        """Global conditioning from the observation history (state, every camera's frames)."""
        inputs = {OBS_STATE: batch[OBS_STATE]}
        cameras = list(self.policy.config.image_features)
        if cameras:
            inputs[OBS_IMAGES] = torch.stack([batch[key] for key in cameras], dim=2)
        if self.policy.config.env_state_feature:
            inputs[OBS_ENV_STATE] = batch[OBS_ENV_STATE]
        global_cond = self.model._prepare_global_conditioning(inputs)  # noqa: SLF001
        return Prefix({"global_cond": global_cond}, global_cond.shape[0])

    def velocity(self, prefix: Prefix, x_t: Tensor, t: Tensor) -> Tensor:
        """The UNet's prediction (noise or sample, as the checkpoint was trained) for ``x_t`` at steps ``t``."""
        return self.model.unet(x_t, t, global_cond=prefix.tensors["global_cond"])

    def integrate(
        self,
        prefix: Prefix,
        noise: Tensor,
        *,
        inference_delay: int | None,
        prev_chunk_left_over: Tensor | None,
        execution_horizon: int | None,
    ) -> Tensor:
        refuse_rtc("Diffusion Policy", inference_delay, prev_chunk_left_over, execution_horizon)
        scheduler = self.model.noise_scheduler
        scheduler.set_timesteps(self.num_steps)
        sample = noise.to(device=prefix.tensors["global_cond"].device, dtype=prefix.tensors["global_cond"].dtype)
        generators = step_noise_generators(noise)
        for t in scheduler.timesteps:
            steps = torch.full(sample.shape[:1], t, dtype=torch.long, device=sample.device)
            sample = scheduler.step(self.velocity(prefix, sample, steps), t, sample, generator=generators).prev_sample
        return sample

    def decode(self, x: Tensor) -> Tensor:
        return x[:, self.first_executed_step :]
