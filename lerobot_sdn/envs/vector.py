"""Vector envs whose workers import the env's package themselves and survive lerobot-eval's task probes.

lerobot builds each env of a vector env from a closure that calls ``gym.make(gym_id)``. In an async vector
env the closure runs in a forkserver worker, a fresh process that never imported the package registering
``gym_id`` (gym-aloha, gym-pusht): ``gym.make`` fails there with "Namespace ... not found". :func:`make_env`
is a module-level function that imports the package first; pickled by reference, it makes the worker import
this plugin too, so the plugin's own env ids exist there as well.

lerobot-eval then asks every env for ``task_description`` (falling back to ``task``, then ``""``). gym-aloha
has no ``task_description``: a sync vector env raises and lerobot falls back, but an async worker that raises
shuts itself down and the next step fails. :class:`TaskAttributes` answers the probe with lerobot's fallback.
"""

from __future__ import annotations

import functools
import importlib
from collections.abc import Callable
from functools import partial
from typing import Any

import gymnasium as gym
from gymnasium.vector import AutoresetMode


class TaskAttributes(gym.Wrapper):
    """``task_description`` and ``task`` for an env that lacks one of them, with the value lerobot-eval falls
    back to when it cannot read the attribute: the other one, else an empty instruction."""

    def _first(self, *names: str) -> Any:
        for name in names:
            try:
                return self.env.get_wrapper_attr(name)
            except AttributeError:
                continue
        return ""

    @property
    def task_description(self) -> Any:
        return self._first("task_description", "task")

    @property
    def task(self) -> Any:
        return self._first("task", "task_description")


def make_env(package: str, gym_id: str, gym_kwargs: dict, disable_env_checker: bool) -> gym.Env:
    """One env: import ``package`` (which registers ``gym_id``), ``gym.make``, and :class:`TaskAttributes`."""
    importlib.import_module(package)
    return TaskAttributes(gym.make(gym_id, disable_env_checker=disable_env_checker, **gym_kwargs))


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
