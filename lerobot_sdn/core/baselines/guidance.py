"""Guided samplers: the paper's CFG, WNG and ACG baselines as a change of the velocity field.

Each one evaluates the policy's velocity twice per Euler step, once as is (``v``) and once on a perturbed
branch (``v_p``), and integrates ``v + w (v - v_p)``:

- CFG: the perturbed branch is the unconditional policy, the same observation with the instruction hidden.
- WNG: Gaussian noise is added to the hidden states entering chosen action-expert layers.
- ACG: in chosen action-expert layers every action token attends only to itself (the attention map is the
  identity), which takes the coherence between the chunk's time steps away.

A :class:`GuidedSampler` wraps an adapter and is itself a ``CandidateSampler``, so the batched candidate loop,
RTC included, runs it unchanged.
"""

from __future__ import annotations

import contextlib
from collections.abc import Iterator
from typing import Any, Protocol

import torch
from torch import Tensor, nn

from lerobot_sdn.adapters.base import CandidateSampler, Prefix, WrappedSampler, draw_noise
from lerobot_sdn.core.corruption import hide_instruction
from lerobot_sdn.plumbing.errors import SDNConfigError

_CONDITIONAL = "conditional/"
_PERTURBED = "perturbed/"


def guided_velocity(v: Tensor, v_perturbed: Tensor, weight: float) -> Tensor:
    """``v + weight * (v - v_perturbed)``: the velocity pushed away from the perturbed branch."""
    return v + weight * (v - v_perturbed)


class PerturbedBranch(Protocol):
    """How the perturbed branch of a guided sampler differs from the policy itself."""

    def observation(self, batch: dict[str, Any]) -> dict[str, Any] | None:
        """The branch's own observation (encoded once per step), or ``None`` to share the prefix."""

    def perturbation(self) -> contextlib.AbstractContextManager:
        """Active while the perturbed velocity is computed."""


class GuidedSampler(WrappedSampler):
    """A ``CandidateSampler`` whose velocity is :func:`guided_velocity` of ``base`` and a perturbed branch."""

    def __init__(self, base: CandidateSampler, branch: PerturbedBranch, weight: float) -> None:
        super().__init__(base)
        self.branch = branch
        self.weight = weight

    def encode(self, batch: dict[str, Any]) -> Prefix:
        prefix = self.base.encode(batch)
        tensors = {_CONDITIONAL + name: value for name, value in prefix.tensors.items()}
        perturbed_batch = self.branch.observation(batch)
        if perturbed_batch is not None:
            perturbed = self.base.encode(perturbed_batch)
            tensors.update({_PERTURBED + name: value for name, value in perturbed.tensors.items()})
        return Prefix(tensors, prefix.batch_size)

    def velocity(self, prefix: Prefix, x_t: Tensor, t: Tensor) -> Tensor:
        conditional = _sub_prefix(prefix, _CONDITIONAL)
        perturbed = _sub_prefix(prefix, _PERTURBED) or conditional
        v = self.base.velocity(conditional, x_t, t)
        with self.branch.perturbation():
            v_perturbed = self.base.velocity(perturbed, x_t, t)
        return guided_velocity(v, v_perturbed, self.weight)


def _sub_prefix(prefix: Prefix, tag: str) -> Prefix | None:
    tensors = {name[len(tag) :]: value for name, value in prefix.tensors.items() if name.startswith(tag)}
    return Prefix(tensors, prefix.batch_size) if tensors else None


def _chosen_layers(sampler: CandidateSampler, method: str, indices: list[int]) -> list[nn.Module]:
    # an adapter with Capability.EXPERT_LAYERS has expert_layers(); the method's requirements were checked
    layers = sampler.expert_layers()
    if max(indices) >= len(layers):
        raise SDNConfigError(
            f"sdn.{method}.layers", f"the action expert has {len(layers)} layers (0..{len(layers) - 1}), got "
            f"{indices}", f"choose layers in 0..{len(layers) - 1} with --policy.sdn.{method}.layers=[...]"
        )
    return [layers[i] for i in indices]


@contextlib.contextmanager
def _pre_hooks(modules: list[nn.Module], hook: Any) -> Iterator[None]:
    handles = [module.register_forward_pre_hook(hook, with_kwargs=True) for module in modules]
    try:
        yield
    finally:
        for handle in handles:
            handle.remove()


class UnconditionalBranch:
    """CFG: the same observation with the instruction tokens hidden from attention."""

    def observation(self, batch: dict[str, Any]) -> dict[str, Any]:
        return hide_instruction(batch)

    def perturbation(self) -> contextlib.AbstractContextManager:
        return contextlib.nullcontext()


class WhiteNoiseBranch:
    """WNG: ``noise_std``-scaled Gaussian noise added to the hidden states entering the chosen expert layers.

    The noise is drawn from ``generator`` (torch's global generator when ``None``), afresh at every call.
    """

    def __init__(
        self,
        sampler: CandidateSampler,
        layers: list[int],
        noise_std: float,
        generator: torch.Generator | None,
    ) -> None:
        self.layers = _chosen_layers(sampler, "wng", layers)
        self.noise_std = noise_std
        self.generator = generator

    def observation(self, batch: dict[str, Any]) -> None:
        return None

    def _add_noise(self, module: nn.Module, args: tuple, kwargs: dict) -> tuple[tuple, dict]:
        hidden = args[0]
        noise = draw_noise(tuple(hidden.shape), hidden.device, self.generator)
        return (hidden + self.noise_std * noise.to(hidden.dtype), *args[1:]), kwargs

    def perturbation(self) -> contextlib.AbstractContextManager:
        return _pre_hooks(self.layers, self._add_noise)


def identity_attention_mask(mask: Tensor, num_actions: int) -> Tensor:
    """``mask`` ``(B, 1, Q, K)`` (additive, 0 = attend) with its last ``num_actions`` query rows, the action
    tokens, allowed to attend only to their own key; the queries are the last ``Q`` of the ``K`` keys."""
    queries, keys = mask.shape[-2:]
    if num_actions > queries or queries > keys:
        raise ValueError(f"attention mask {tuple(mask.shape)} cannot hold {num_actions} action queries")
    rows = torch.arange(queries - num_actions, queries, device=mask.device)
    identity = torch.full_like(mask[..., rows, :], torch.finfo(mask.dtype).min)
    identity[..., torch.arange(num_actions, device=mask.device), keys - queries + rows] = 0
    return torch.cat([mask[..., : queries - num_actions, :], identity], dim=-2)


class IdentityAttentionBranch:
    """ACG: in the chosen expert layers each action token's attention map is the identity (it attends only to
    itself, so its attention output is its own value), which breaks the coherence of the chunk."""

    def __init__(self, sampler: CandidateSampler, layers: list[int]) -> None:
        self.attention = [layer.self_attn for layer in _chosen_layers(sampler, "acg", layers)]
        self.num_actions = sampler.chunk_size

    def observation(self, batch: dict[str, Any]) -> None:
        return None

    def _identity_map(self, module: nn.Module, args: tuple, kwargs: dict) -> tuple[tuple, dict]:
        return args, {
            **kwargs,
            "attention_mask": identity_attention_mask(kwargs["attention_mask"], self.num_actions),
        }

    def perturbation(self) -> contextlib.AbstractContextManager:
        return _pre_hooks(self.attention, self._identity_map)
