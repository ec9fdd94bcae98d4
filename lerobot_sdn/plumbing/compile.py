"""``--policy.compile_model=true`` under SDN: what runs compiled in SDN's sampling, per family.

lerobot compiles, per policy type, functions of its own single-noise sampler; SDN runs its own batched loop,
which never calls some of them:

================== =============================================== ===========================================
policy type        lerobot compiles (``compile_model=true``)        under SDN
================== =============================================== ===========================================
pi0, pi05, smolvla ``model.sample_actions`` (prefix + Euler loop)   SDN compiles the same two parts of its own
                   and ``model.forward``; SDN calls neither         sampling: the adapter's ``encode`` (prefix
                                                                    over [real, negative]) and ``velocity``
                                                                    (``model.denoise_step``, the function the
                                                                    Euler loop calls at every step)
diffusion          ``DiffusionModel.unet``, at construction         SDN compiles nothing more: its scheduler
                                                                    loop calls lerobot's compiled UNet
groot, xvla        nothing (no ``compile_model`` in lerobot 0.6.1)  nothing
================== =============================================== ===========================================

SDN compiles with the policy's ``compile_mode`` and ``dynamic=False``: a graph is specialised to its shapes.
The prefix has ``2·B`` rows and the velocity ``2·B·N`` (``2·B·adaptive_round`` with adaptive N, every round
the same shape), so each compiles once per (B, N) and then reruns its graph; a new shape compiles again (torch
does so up to ``torch._dynamo.config.recompile_limit`` times per function, then warns and runs eager). The
guided baselines (``sdn.method=cfg|wng|acg``) run eager: WNG and ACG act through hooks on the action expert's
layers, which a compiled graph would not see.
"""

from __future__ import annotations

from typing import Any

import torch
from torch import Tensor

from lerobot_sdn.adapters.base import CandidateSampler, Prefix, SelfIntegratingSampler, WrappedSampler


class CompiledSampler(WrappedSampler):
    """``base`` with its ``encode`` and ``velocity`` compiled (``dynamic=False``); torch compiles at the first
    call of each."""

    def __init__(self, base: CandidateSampler, mode: str) -> None:
        super().__init__(base)
        self._encode = torch.compile(base.encode, mode=mode, dynamic=False)
        self._velocity = torch.compile(base.velocity, mode=mode, dynamic=False)

    def encode(self, batch: dict[str, Any]) -> Prefix:
        return self._encode(batch)

    def velocity(self, prefix: Prefix, x_t: Tensor, t: Tensor) -> Tensor:
        return self._velocity(prefix, x_t, t)


def for_compile_model(sampler: CandidateSampler, policy_config: Any) -> tuple[CandidateSampler, str | None]:
    """The sampler SDN samples with under ``policy_config``'s ``compile_model`` and ``compile_mode`` (``sampler``,
    the policy's adapter, or a :class:`CompiledSampler` of it), and one log line saying what runs compiled and
    who compiled it (``None`` when ``compile_model`` is off or not a setting of the policy type)."""
    if not getattr(policy_config, "compile_model", False):
        return sampler, None
    name, mode = policy_config.type, policy_config.compile_mode
    lerobot_compiled = getattr(sampler, "lerobot_compiled_denoiser", None)
    if lerobot_compiled is not None:
        return sampler, (f"SDN on {name}, compile_model=true: lerobot compiled {lerobot_compiled} "
                         f"(compile_mode={mode!r}), which SDN's denoising loop calls; SDN compiles nothing more")
    if isinstance(sampler, SelfIntegratingSampler):
        return sampler, (f"SDN on {name}, compile_model=true: {type(sampler).__name__} integrates with its own "
                         "loop, which SDN does not compile; it runs eager")
    return CompiledSampler(sampler, mode), (
        f"SDN on {name}, compile_model=true: lerobot compiled sample_actions and forward, which SDN does not "
        f"call; SDN compiles its own prefix ({type(sampler).__name__}.encode) and denoising step (.velocity) "
        f"with compile_mode={mode!r} and static shapes, once per (B, N)")
