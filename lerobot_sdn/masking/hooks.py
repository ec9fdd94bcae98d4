"""Reaching every CLI that builds a policy preprocessor: lerobot-eval, lerobot-rollout, the policy server.

All three build their processors with ``lerobot.policies.make_pre_post_processors`` and, except the server,
import it by name at module import, before lerobot loads plugins. Rebinding that one function in the modules
that hold it is the narrowest hook: the wrapper calls lerobot's original and, when the policy config has SDN
enabled with ``corruption='mask'``, inserts the masking step at run time (never into saved files, see
``pipeline.MaskingPipeline``). Modules imported later pick the wrapper up from ``lerobot.policies``.

``lerobot-train`` is deliberately left alone: masks are an inference input, and training would save its
preprocessor into every checkpoint.
"""

from __future__ import annotations

import functools
import sys
from collections.abc import Callable
from typing import Any

from lerobot_sdn.masking.pipeline import insert_masking_step

CALL_SITES = (
    "lerobot.policies.factory",
    "lerobot.policies",
    "lerobot.scripts.lerobot_eval",
    "lerobot.rollout.context",
    "lerobot.async_inference.policy_server",
)
"""Modules whose ``make_pre_post_processors`` name is rebound (those already imported)."""

_ATTRIBUTE = "make_pre_post_processors"


def policy_replan_every(policy_config: Any) -> int:
    """Preprocessor calls per chunk: ``n_action_steps`` for ``select_action``, 1 when RTC asks for a chunk on
    every call."""
    rtc = getattr(policy_config, "rtc_config", None)
    if rtc is not None and getattr(rtc, "enabled", False):
        return 1
    n_action_steps = getattr(policy_config, "n_action_steps", None)
    if not isinstance(n_action_steps, int) or n_action_steps < 1:
        raise ValueError(
            f"{type(policy_config).__name__} has no positive n_action_steps; set "
            "--policy.sdn.masking.replan_every"
        )
    return n_action_steps


def _with_masking(original: Callable) -> Callable:
    @functools.wraps(original)
    def make_pre_post_processors(policy_cfg, *args, **kwargs):
        preprocessor, postprocessor = original(policy_cfg, *args, **kwargs)
        sdn = getattr(policy_cfg, "sdn", None)
        if sdn is None or not sdn.enable or sdn.corruption != "mask" or not sdn.uses_negatives:
            return preprocessor, postprocessor
        if getattr(sdn, "masking", None) is not None and sdn.masking.source == "observation":
            return preprocessor, postprocessor
        preprocessor = insert_masking_step(
            preprocessor,
            sdn,
            replan_every=policy_replan_every(policy_cfg),
            device=str(policy_cfg.device or "cpu"),
            history=getattr(policy_cfg, "n_obs_steps", 1),
        )
        return preprocessor, postprocessor

    make_pre_post_processors.__sdn_masking_original__ = original
    return make_pre_post_processors


def _original() -> Callable:
    import lerobot.policies.factory as factory

    current = getattr(factory, _ATTRIBUTE)
    return getattr(current, "__sdn_masking_original__", current)


@functools.cache
def _wrapper(original: Callable) -> Callable:
    return _with_masking(original)


def install_masking_hooks() -> list[str]:
    """Rebind ``make_pre_post_processors`` in the imported ``CALL_SITES``; idempotent. Returns the modules
    that now hold the wrapper."""
    original = _original()
    wrapper = _wrapper(original)
    installed = []
    for name in CALL_SITES:
        module = sys.modules.get(name)
        if module is None:
            continue
        current = getattr(module, _ATTRIBUTE)
        if current is not original and current is not wrapper:
            raise RuntimeError(
                f"{name}.{_ATTRIBUTE} is neither lerobot's nor SDN's ({current!r}); another "
                "plugin rebinds it too, and SDN masking would silently not be inserted"
            )
        setattr(module, _ATTRIBUTE, wrapper)
        installed.append(name)
    return installed


def uninstall_masking_hooks() -> None:
    """Give the imported ``CALL_SITES`` lerobot's function back."""
    original = _original()
    for name in CALL_SITES:
        module = sys.modules.get(name)
        if module is not None and getattr(module, _ATTRIBUTE) is _wrapper(original):
            setattr(module, _ATTRIBUTE, original)
