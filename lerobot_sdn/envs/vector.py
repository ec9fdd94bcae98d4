"""Vector envs whose workers import the env's package themselves.

lerobot builds each env of a vector env from a closure that calls ``gym.make(gym_id)``. In an async vector
env the closure runs in a forkserver worker, a fresh process that never imported the package registering
``gym_id`` (gym-aloha, gym-pusht): ``gym.make`` fails there with "Namespace ... not found". :func:`make_env`
is a module-level function that imports the package first; pickled by reference, it makes the worker import
this plugin too, so the plugin's own env ids exist there as well.
"""

from __future__ import annotations

import functools
import importlib
from collections.abc import Callable
from functools import partial
from typing import Any

import gymnasium as gym
from gymnasium.vector import AutoresetMode


def make_env(package: str, gym_id: str, gym_kwargs: dict, disable_env_checker: bool) -> gym.Env:
    """One env: import ``package`` (which registers ``gym_id``), then ``gym.make``."""
    importlib.import_module(package)
    return gym.make(gym_id, disable_env_checker=disable_env_checker, **gym_kwargs)


def vector_env(make_one: Callable[[], gym.Env], n_envs: int, use_async_envs: bool) -> gym.vector.VectorEnv:
    """``n_envs`` envs from ``make_one``, in worker processes when ``use_async_envs`` (as lerobot builds them:
    forkserver workers, same-step autoreset)."""
    if use_async_envs and n_envs > 1:
        return gym.vector.AsyncVectorEnv(
            [make_one] * n_envs, autoreset_mode=AutoresetMode.SAME_STEP, context="forkserver"
        )
    return gym.vector.SyncVectorEnv([make_one] * n_envs, autoreset_mode=AutoresetMode.SAME_STEP)


def importing_env_package(create_envs: Callable) -> Callable:
    """lerobot's ``EnvConfig.create_envs`` whose async workers import the env's package (see the module)."""

    @functools.wraps(create_envs)
    def wrapper(self: Any, n_envs: int, use_async_envs: bool = False) -> dict[str, dict[int, Any]]:
        if not (use_async_envs and n_envs > 1):
            return create_envs(self, n_envs, use_async_envs)
        importlib.import_module(self.package_name)  # a missing package fails here, as in lerobot's own check
        make_one = partial(make_env, self.package_name, self.gym_id, self.gym_kwargs,
                           self.disable_env_checker)
        return {self.type: {0: vector_env(make_one, n_envs, use_async_envs)}}

    return wrapper
