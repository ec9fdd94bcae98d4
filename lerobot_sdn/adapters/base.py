"""The interface every adapter implements, and the batched candidate loop written once above them.

An adapter splits a flow-matching policy's sampler in two: ``encode`` runs the expensive prefix (vision and
language backbone) once per observation; ``velocity`` runs the action expert for a batch of noisy chunks. The
loop here encodes ``B'`` observations once, repeats the prefix to ``N`` candidates each, and integrates all
``B'·N`` noises in a single batched Euler loop, with lerobot's own integrator (RTC included), or in equal rounds
of noises over the same prefix (adaptive N). A model whose flow runs another way (GR00T integrates t from 0 to
1 with its own step schedule and guidance) brings its own loop: see :class:`SelfIntegratingSampler`.
"""

from __future__ import annotations

from collections.abc import Iterator
from dataclasses import dataclass, field
from typing import Any, Protocol, runtime_checkable

import torch
from lerobot.policies.common.flow_matching import euler_integrate
from torch import Tensor
from transformers.cache_utils import Cache


@dataclass
class Prefix:
    """What the action expert reads back at every denoising step, batch-first.

    Attributes:
        tensors: keyword arguments of the adapter's velocity function (tensors, KV caches, or ``None``).
        batch_size: number of rows (observations times candidates).
    """

    tensors: dict[str, Any] = field(default_factory=dict)
    batch_size: int = 0

    def repeat(self, n: int) -> Prefix:
        """Each row repeated ``n`` times in place of one (row ``i`` becomes rows ``i*n .. i*n+n-1``)."""
        repeated = {}
        for name, value in self.tensors.items():
            if isinstance(value, Tensor):
                repeated[name] = value.repeat_interleave(n, dim=0)
            elif isinstance(value, Cache):
                value.batch_repeat_interleave(n)
                repeated[name] = value
            elif value is None:
                repeated[name] = None
            else:
                raise TypeError(f"cannot repeat prefix entry {name!r} of type {type(value).__name__}")
        return Prefix(repeated, self.batch_size * n)


class CandidateSampler(Protocol):
    """A flow-matching policy seen as ``noise -> chunk`` for a batch of observations."""

    chunk_size: int
    """Time steps per chunk."""
    noise_dim: int
    """Action width the model denoises in (lerobot pads actions to ``max_action_dim``)."""
    num_steps: int
    """Euler steps per chunk."""

    def encode(self, batch: dict[str, Any]) -> Prefix:
        """Run the prefix for the observations in ``batch``."""

    def velocity(self, prefix: Prefix, x_t: Tensor, t: Tensor) -> Tensor:
        """Velocity of noisy chunks ``x_t`` ``(rows, chunk_size, noise_dim)`` at times ``t`` ``(rows,)``."""

    def decode(self, x: Tensor) -> Tensor:
        """Chunks in the policy's output space (real action dims, policy-specific transforms)."""

    def rtc(self) -> dict[str, Any]:
        """``rtc_processor`` and ``rtc_enabled`` of the wrapped policy, as ``euler_integrate`` takes them."""


@runtime_checkable
class SelfIntegratingSampler(Protocol):
    """A sampler whose model integrates its flow with its own loop, in place of lerobot's ``euler_integrate``.

    For models whose time convention, step schedule or guidance differ from lerobot's shared integrator; such
    a sampler's ``velocity`` and ``rtc`` are its own business.
    """

    def integrate(
        self,
        prefix: Prefix,
        noise: Tensor,
        *,
        inference_delay: int | None,
        prev_chunk_left_over: Tensor | None,
        execution_horizon: int | None,
    ) -> Tensor:
        """Denoised chunks ``(rows, chunk_size, noise_dim)`` from noise of that shape, one per prefix row."""


def refuse_rtc(family: str, *rtc_arguments: object) -> None:
    """Raise when real-time chunking reached a :class:`SelfIntegratingSampler` whose ``family`` has no RTC."""
    if any(argument is not None for argument in rtc_arguments):
        raise ValueError(f"real-time chunking: lerobot's {family} has no RTC; run it with --inference.type=sync")


class LeRobotFlowMatchingSampler:
    """What lerobot's PI0, PI05 and SmolVLA samplers share: chunk geometry, ``denoise_step``, RTC hooks.

    Subclasses provide ``num_steps``, ``encode`` and ``decode``; ``encode`` must put exactly the keyword arguments
    of the model's ``denoise_step`` (besides ``x_t`` and ``timestep``) into the prefix.
    """

    def __init__(self, policy: Any) -> None:
        self.policy = policy

    @property
    def chunk_size(self) -> int:
        return self.policy.config.chunk_size

    @property
    def noise_dim(self) -> int:
        return self.policy.config.max_action_dim

    def velocity(self, prefix: Prefix, x_t: Tensor, t: Tensor) -> Tensor:
        return self.policy.model.denoise_step(x_t=x_t, timestep=t, **prefix.tensors)

    def rtc(self) -> dict[str, Any]:
        return {"rtc_processor": self.policy.model.rtc_processor, "rtc_enabled": self.policy._rtc_enabled()}  # noqa: SLF001


class WrappedSampler:
    """A sampler built on another one, ``base``: its geometry, decoding and RTC hooks, and by default its prefix
    and velocity, which subclasses change (a guided velocity, compiled functions)."""

    def __init__(self, base: CandidateSampler) -> None:
        self.base = base

    @property
    def chunk_size(self) -> int:
        return self.base.chunk_size

    @property
    def noise_dim(self) -> int:
        return self.base.noise_dim

    @property
    def num_steps(self) -> int:
        return self.base.num_steps

    def encode(self, batch: dict[str, Any]) -> Prefix:
        return self.base.encode(batch)

    def velocity(self, prefix: Prefix, x_t: Tensor, t: Tensor) -> Tensor:
        return self.base.velocity(prefix, x_t, t)

    def decode(self, x: Tensor) -> Tensor:
        return self.base.decode(x)

    def rtc(self) -> dict[str, Any]:
        return self.base.rtc()


def candidate_rounds(
    sampler: CandidateSampler,
    batch: dict[str, Any],
    noise: Tensor,
    round_size: int,
    *,
    inference_delay: int | None = None,
    prev_chunk_left_over: Tensor | None = None,
    execution_horizon: int | None = None,
) -> Iterator[Tensor]:
    """Chunks ``(B', round_size, L, D)`` for every observation of ``batch``, one round of noises at a time.

    ``noise`` is ``(B', N, chunk_size, noise_dim)``; round ``j`` integrates ``noise[:, j*r : (j+1)*r]``, so
    the rounds so far always hold a prefix of the ``N`` noises. The prefix is encoded once, when the first round
    is asked for, and repeated to ``round_size`` once: every round has the same shape, which a compiled velocity
    needs to run one graph. ``round_size`` must divide ``N``. RTC guidance, when the policy has it enabled,
    applies to every candidate: ``prev_chunk_left_over`` ``(B', T, A)`` is repeated to each observation's
    candidates.
    """
    rows, n = noise.shape[:2]
    if not 0 < round_size <= n or n % round_size:
        raise ValueError(f"round_size={round_size} must divide the {n} noises per observation")
    prefix = sampler.encode(batch).repeat(round_size)
    if prefix.batch_size != rows * round_size:
        raise ValueError(f"noise covers {rows} observations, the batch {prefix.batch_size // round_size}")
    if prev_chunk_left_over is not None:
        prev_chunk_left_over = prev_chunk_left_over.repeat_interleave(round_size, dim=0)
    guidance = {"inference_delay": inference_delay, "prev_chunk_left_over": prev_chunk_left_over,
                "execution_horizon": execution_horizon}
    for start in range(0, n, round_size):
        x_1 = noise[:, start : start + round_size].flatten(0, 1)
        if isinstance(sampler, SelfIntegratingSampler):
            x = sampler.integrate(prefix, x_1, **guidance)
        else:
            x = euler_integrate(lambda x_t, t: sampler.velocity(prefix, x_t, t), x_1, sampler.num_steps,
                                **guidance, **sampler.rtc())
        yield sampler.decode(x).unflatten(0, (rows, round_size))


def sample_candidates(
    sampler: CandidateSampler, batch: dict[str, Any], noise: Tensor, **kwargs: Any
) -> Tensor:
    """Chunks ``(B', N, L, D)`` for every observation of ``batch`` and every one of its ``N`` noises: one round
    of :func:`candidate_rounds` (same keyword arguments)."""
    (chunks,) = candidate_rounds(sampler, batch, noise, noise.shape[1], **kwargs)
    return chunks


def draw_noise(shape: tuple[int, ...], device: torch.device, generator: torch.Generator | None) -> Tensor:
    """Standard-normal float32 noise, from ``generator`` when given (lerobot's sampler uses the global one)."""
    if generator is None:
        return torch.randn(shape, dtype=torch.float32, device=device)
    return torch.randn(shape, dtype=torch.float32, generator=generator, device=generator.device).to(device)
