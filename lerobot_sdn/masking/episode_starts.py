"""Episode boundaries for masking steps that nobody resets.

lerobot-eval calls ``policy.reset()`` before every batch of episodes but never resets the preprocessor, so a
masking step cannot see that a new episode began (its tracks would carry over, and its replanning count
would drift out of phase with the policy's action queue). The SDN policy's ``reset()`` therefore calls
``notify_episode_start(self.config.sdn)``, which restarts every live masking step built for that SDN config.
lerobot-rollout resets the preprocessor itself, which restarts the step directly.
"""

from __future__ import annotations

import weakref
from typing import Any, Protocol


class EpisodeAware(Protocol):
    def reset(self) -> None: ...


_registry: dict[int, tuple[Any, weakref.WeakSet]] = {}
"""id(sdn config) -> (the config, kept alive so its id is not reused; the steps built for it)."""


def register_for_episodes(step: EpisodeAware, sdn_config: Any) -> None:
    """Let ``notify_episode_start(sdn_config)`` reset ``step``."""
    _, steps = _registry.setdefault(id(sdn_config), (sdn_config, weakref.WeakSet()))
    steps.add(step)


def notify_episode_start(sdn_config: Any) -> int:
    """Reset the masking steps built for ``sdn_config`` (the policy's ``config.sdn``); returns how many."""
    for key in [key for key, (_, steps) in _registry.items() if not steps]:
        del _registry[key]
    entry = _registry.get(id(sdn_config))
    if entry is None:
        return 0
    steps = list(entry[1])
    for step in steps:
        step.reset()
    return len(steps)
