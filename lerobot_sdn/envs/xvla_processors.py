"""X-VLA gets its environment's own processors outside LIBERO, where lerobot 0.6.1 gives it LIBERO's.

lerobot's ``make_env_pre_post_processors`` (``lerobot/envs/factory.py``, its ``XVLAConfig`` branch) returns
``make_xvla_libero_pre_post_processors()`` for every X-VLA policy, whatever the env: an env preprocessor that
ImageNet-normalises the cameras (X-VLA's own policy preprocessor does it again, and its
``XVLAImageToFloatProcessorStep`` refuses the normalised values), and an env postprocessor that reads LIBERO's
10-dim 6D-rotation end-effector actions and returns 7 dims. Only LIBERO (and LIBERO-plus) fits that: on ALOHA,
``lerobot-eval`` and lerobot-train's evaluation stop at the first step, with or without SDN.

The wrapper keeps lerobot's choice on LIBERO envs and gives X-VLA the env's own processors elsewhere, as every
other policy gets. The policy and its processors are untouched, SDN on or off. It is a row of
:data:`lerobot_sdn.plumbing.integration.PATCHES`.
"""

from __future__ import annotations

import functools
from collections.abc import Callable
from typing import Any


def with_env_processors_for_xvla(make_env_pre_post_processors: Callable) -> Callable:
    """lerobot's ``make_env_pre_post_processors`` that gives X-VLA outside LIBERO its env's own processors."""
    from lerobot.envs.configs import LiberoEnv
    from lerobot.policies.xvla.configuration_xvla import XVLAConfig

    @functools.wraps(make_env_pre_post_processors)
    def wrapper(env_cfg: Any, policy_cfg: Any) -> tuple[Any, Any]:
        if isinstance(policy_cfg, XVLAConfig) and not isinstance(env_cfg, LiberoEnv):
            return env_cfg.get_env_processors()
        return make_env_pre_post_processors(env_cfg=env_cfg, policy_cfg=policy_cfg)

    return wrapper
