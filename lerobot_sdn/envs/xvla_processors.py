"""X-VLA gets its environment's own processors outside LIBERO, where lerobot 0.6.1 gives it LIBERO's.

lerobot's ``make_env_pre_post_processors`` (``lerobot/envs/factory.py``, its ``XVLAConfig`` branch) returns
``make_xvla_libero_pre_post_processors()`` for every X-VLA policy, whatever the env: an env preprocessor that
ImageNet-normalises the cameras (X-VLA's own policy preprocessor does it again, and its
``XVLAImageToFloatProcessorStep`` refuses the normalised values), and an env postprocessor that reads LIBERO's
10-dim 6D-rotation end-effector actions and returns 7 dims. Only LIBERO (and LIBERO-plus) fits that: on ALOHA,
``lerobot-eval`` and lerobot-train's evaluation stop at the first step, with or without SDN.

The wrapper keeps lerobot's choice on LIBERO envs and gives X-VLA the env's own processors elsewhere, as every
other policy gets. The policy and its processors are untouched, SDN on or off.
"""

from __future__ import annotations

import functools
import sys
from collections.abc import Callable
from typing import Any

from lerobot.envs.configs import LiberoEnv
from lerobot.policies.xvla.configuration_xvla import XVLAConfig

CALL_SITES = ("lerobot.envs.factory", "lerobot.envs", "lerobot.scripts.lerobot_eval",
              "lerobot.scripts.lerobot_train")
"""Modules whose ``make_env_pre_post_processors`` name is rebound (those already imported; the two
``lerobot.envs`` modules always are, and the scripts import the name from them)."""

_ATTRIBUTE = "make_env_pre_post_processors"


def _with_env_processors_for_xvla(original: Callable) -> Callable:
    @functools.wraps(original)
    def make_env_pre_post_processors(env_cfg: Any, policy_cfg: Any) -> tuple[Any, Any]:
        if isinstance(policy_cfg, XVLAConfig) and not isinstance(env_cfg, LiberoEnv):
            return env_cfg.get_env_processors()
        return original(env_cfg=env_cfg, policy_cfg=policy_cfg)

    make_env_pre_post_processors.__sdn_xvla_original__ = original
    return make_env_pre_post_processors


def install_xvla_env_processors() -> None:
    """Rebind ``make_env_pre_post_processors`` in the imported ``CALL_SITES``; idempotent."""
    import lerobot.envs.factory as factory

    current = getattr(factory, _ATTRIBUTE)
    original = getattr(current, "__sdn_xvla_original__", current)
    wrapper = current if original is not current else _with_env_processors_for_xvla(original)
    for name in CALL_SITES:
        module = sys.modules.get(name)
        if module is not None and getattr(module, _ATTRIBUTE) in (original, wrapper):
            setattr(module, _ATTRIBUTE, wrapper)
