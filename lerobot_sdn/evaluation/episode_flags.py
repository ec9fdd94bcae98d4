"""Per-episode outcomes that an env reports in its step ``info`` besides success (``wrong_object`` and which
cube was lifted first, of the two-cube tasks), recorded during lerobot-eval's rollouts.

lerobot's ``rollout`` returns actions, rewards, successes and dones, never the envs' ``info``.
:func:`recording_flags` wraps a vector env's ``step`` for one rollout and keeps, per step and env, each flag
of :data:`EPISODE_FLAGS`. A vector env that resets an env in the step that ended its episode (lerobot's
same-step autoreset) reports that step's info under ``final_info`` and the reset's at the top level, so a flag
is set where either says so. An episode's flag is whether any of its executed steps set it; ``None`` where the
env never reports the flag.
"""

from __future__ import annotations

from collections.abc import Iterator, Sequence
from contextlib import contextmanager
from typing import Any

import numpy as np

EPISODE_FLAGS = ("wrong_object", "target_lifted_first", "other_lifted_first")
"""Boolean ``info`` entries recorded per episode (each is also a field of ``EpisodeMetrics``)."""


def _flag(info: dict[str, Any], name: str, num_envs: int) -> np.ndarray | None:
    """(B,) bool of ``name`` in a vector env's ``info`` (gymnasium's ``_name`` mask marks the envs reporting
    it), ``None`` if no env reports it."""
    if name not in info:
        return None
    mask = np.asarray(info.get(f"_{name}", np.ones(num_envs, dtype=bool)), dtype=bool)
    return np.asarray(info[name], dtype=bool) & mask


def step_flags(info: dict[str, Any], num_envs: int) -> dict[str, np.ndarray]:
    """The flags of :data:`EPISODE_FLAGS` that one vector step's ``info`` reports, read from it and from its
    ``final_info`` (see the module docstring)."""
    flags = {}
    for name in EPISODE_FLAGS:
        found = [_flag(part, name, num_envs) for part in (info, info.get("final_info", {}))]
        found = [values for values in found if values is not None]
        if found:
            flags[name] = np.logical_or.reduce(found)
    return flags


class RolloutFlags:
    """The flags of every step of one rollout."""

    def __init__(self) -> None:
        self.steps: list[dict[str, np.ndarray]] = []

    def add(self, info: dict[str, Any], num_envs: int) -> None:
        self.steps.append(step_flags(info, num_envs))

    def per_episode(self, lengths: Sequence[int]) -> dict[str, list[bool]]:
        """Per reported flag, whether each env's episode (its first ``lengths[b]`` steps) set it."""
        reported = {name for step in self.steps for name in step}
        return {
            name: [
                any(bool(step[name][env]) for step in self.steps[:length] if name in step)
                for env, length in enumerate(lengths)
            ]
            for name in EPISODE_FLAGS
            if name in reported
        }


@contextmanager
def recording_flags(env: Any) -> Iterator[RolloutFlags]:
    """Record the flags of ``env.step`` (a vector env) while the block runs; ``env.step`` is itself again
    after."""
    flags = RolloutFlags()
    step = env.step
    patched_before = "step" in vars(env)

    def recording_step(actions: Any) -> tuple:
        result = step(actions)
        flags.add(result[-1], env.num_envs)
        return result

    env.step = recording_step
    try:
        yield flags
    finally:
        if patched_before:
            env.step = step
        else:
            del env.step
