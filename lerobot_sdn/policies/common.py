"""What every SDN-enabled lerobot policy type shares: the ``sdn`` config field and the SDN routing.

Each supported type gets a config subclass that takes over lerobot's registry slot (so ``--policy.type=pi0`` and
``--policy.path`` checkpoints of type ``pi0`` resolve to it) and a policy subclass found by lerobot's naming
convention next to it. With ``sdn.enable=False`` both behave exactly like lerobot's classes.
"""

from __future__ import annotations

import time
from collections.abc import Callable
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, ClassVar

import draccus
import torch
from draccus.choice_types import CHOICE_TYPE_KEY
from draccus.parsers.encoding import encode_dataclass
from lerobot.configs.policies import PreTrainedConfig
from lerobot.utils.constants import ACTION
from torch import Tensor

from lerobot_sdn.config import SDNConfig
from lerobot_sdn.masking.episodes import notify_episode_start
from lerobot_sdn.persistence import save_sdn_config
from lerobot_sdn.sdn import SDNStep, SelectedDiffusionNoise


@dataclass
class SDNConfigFields:
    """Adds ``sdn`` to a lerobot policy config; mixed in before the lerobot class."""

    sdn: SDNConfig = field(default_factory=SDNConfig)
    """Selected Diffusion Noise settings (``--policy.sdn.*``); stored in ``sdn_config.json``, not config.json."""

    unsupported_corruptions: ClassVar[dict[str, str]] = {}
    """Corruptions this policy type cannot build, with the reason given to the user."""

    unsupported_methods: ClassVar[dict[str, str]] = {}
    """Values of ``sdn.method`` this policy type cannot run, with the reason given to the user."""

    def __post_init__(self) -> None:
        super().__post_init__()  # type: ignore[misc]
        self.sdn_horizons()
        for name, unsupported in (("corruption", self.unsupported_corruptions), ("method", self.unsupported_methods)):
            value = getattr(self.sdn, name)
            if value in unsupported:
                raise ValueError(f"sdn.{name}: {value!r} is not available for {self.type}: "  # type: ignore[attr-defined]
                                 f"{unsupported[value]}")

    @property
    def sdn_candidate_length(self) -> int:
        """Steps of one candidate as SDN scores it, from the first step that is executed to the end of what the
        model predicts (the chunk, for policies whose chunks start at the current step)."""
        return self.chunk_size  # type: ignore[attr-defined]

    def sdn_horizons(self) -> tuple[int, int]:
        """``sdn``'s ``(grounding_horizon, smoothness_horizon)`` resolved against this policy's chunks."""
        return self.sdn.horizons(self.sdn_candidate_length, self.n_action_steps)  # type: ignore[attr-defined]

    def _save_pretrained(self, save_directory: Path) -> None:
        super()._save_pretrained(save_directory)  # type: ignore[misc]
        save_sdn_config(self.sdn, Path(save_directory))


_DISPLACED: dict[type, str] = {}
"""lerobot's own config classes whose registry slot the plugin took, with their type names."""


def _install_displaced_names() -> None:
    """Let instances of lerobot's displaced classes keep their type name (``.type``, JSON encoding).

    lerobot itself builds some configs from its own classes (GR00T's base-model loading), and user code may
    too; without this such an instance would have no registry name once the plugin took the slot.
    """
    original = PreTrainedConfig.get_choice_name.__func__
    if getattr(original, "_sdn_displaced", False):
        return

    def get_choice_name(cls: type, subcls: type) -> str:
        return _DISPLACED[subcls] if subcls in _DISPLACED else original(cls, subcls)

    get_choice_name._sdn_displaced = True  # type: ignore[attr-defined]
    PreTrainedConfig.get_choice_name = classmethod(get_choice_name)


def take_over_registry_slot(config_cls: type, policy_type: str) -> None:
    """Register ``config_cls`` under lerobot's own ``policy_type`` and keep ``sdn`` out of its JSON encoding.

    ``register_subclass`` refuses a taken name, so the registry entry is replaced directly. The encoder drops
    ``sdn`` wherever lerobot serialises the config (``config.json``, ``train_config.json``), which keeps both
    loadable by vanilla lerobot.
    """
    _DISPLACED[PreTrainedConfig.get_choice_class(policy_type)] = policy_type
    _install_displaced_names()
    PreTrainedConfig._choice_registry[policy_type] = config_cls  # noqa: SLF001

    def encode_without_sdn(config: Any, declared_type: Any = None) -> dict[str, Any]:
        encoded = encode_dataclass(config, declared_type)
        encoded.pop("sdn")
        return {CHOICE_TYPE_KEY: policy_type, **encoded}

    draccus.encode.register(config_cls, encode_without_sdn)


class SDNPolicyMixin:
    """Gives a lerobot flow-matching policy an SDN runner; mixed in before the lerobot class.

    Subclasses name their adapter in ``candidate_sampler_class`` and send their chunk-producing method through
    :meth:`sdn_step` when ``config.sdn.enable`` is set.
    """

    candidate_sampler_class: ClassVar[type]

    @property
    def sdn_enabled(self) -> bool:
        """Whether SDN runs; a config of lerobot's own class (no ``sdn`` field) runs lerobot's sampler."""
        sdn = getattr(self.config, "sdn", None)  # type: ignore[attr-defined]
        return sdn is not None and sdn.enable

    def __init__(self, config: Any, *args: Any, **kwargs: Any) -> None:
        super().__init__(config, *args, **kwargs)  # type: ignore[call-arg]
        self.sdn_runner = SelectedDiffusionNoise(self.candidate_sampler_class(self), config)
        self.last_sdn_step: SDNStep | None = None
        self.sdn_step_listeners: list[Callable[[SDNStep], None]] = []
        """Called with every step's result, in the thread that ran it (RTC runs steps in a background thread)."""
        self.sdn_recorder: Any = None
        """When set (lerobot-eval's metrics hook sets a ``ReplanRecorder``), every ``select_action`` is timed and
        reported to its ``after_select_action(policy, replanned, seconds)``."""

    def reset(self) -> None:
        super().reset()  # type: ignore[misc]
        if self.sdn_enabled:
            # lerobot-eval resets the policy, never the preprocessor: the masking steps learn of the episode here
            notify_episode_start(self.config.sdn)  # type: ignore[attr-defined]

    def _queued_action_count(self) -> int:
        """Actions left in lerobot's queue; ``select_action`` computes a new chunk when it is empty."""
        return len(self._queues[ACTION])  # type: ignore[attr-defined]  (SmolVLA's queue)

    def select_action(self, batch: dict[str, Tensor], *args: Any, **kwargs: Any) -> Tensor:
        if self.sdn_recorder is None:
            return super().select_action(batch, *args, **kwargs)  # type: ignore[misc]
        replanning = self._queued_action_count() == 0
        start = time.perf_counter()
        action = super().select_action(batch, *args, **kwargs)  # type: ignore[misc]
        if action.is_cuda:  # the chunk is computed asynchronously: time it to the end
            torch.cuda.synchronize(action.device)
        self.sdn_recorder.after_select_action(self, replanning, time.perf_counter() - start)
        return action

    def sdn_step(self, batch: dict[str, Any], noise: Any = None, **rtc_kwargs: Any) -> SDNStep:
        """Run one SDN replanning step on the preprocessed ``batch``; the result is kept as ``last_sdn_step``."""
        image_keys = [key for key in self.config.image_features if key in batch]  # type: ignore[attr-defined]
        prev = rtc_kwargs.get("prev_chunk_left_over")
        if prev is not None and prev.ndim == 2:
            # lerobot's RTC engine hands over its one robot's leftover as (T, A); SDN takes one per environment
            rtc_kwargs = {**rtc_kwargs, "prev_chunk_left_over": prev.unsqueeze(0)}
        self.last_sdn_step = self.sdn_runner.step(batch, image_keys, noise, **rtc_kwargs)
        for listener in self.sdn_step_listeners:
            listener(self.last_sdn_step)
        return self.last_sdn_step


class SDNChunkPolicyMixin(SDNPolicyMixin):
    """For policies whose ``select_action`` fills its queue from ``predict_action_chunk`` (PI0, PI05)."""

    def _queued_action_count(self) -> int:
        return len(self._action_queue)  # type: ignore[attr-defined]

    @torch.no_grad()
    def predict_action_chunk(self, batch: dict[str, Tensor], **kwargs: Any) -> Tensor:
        if not self.sdn_enabled:
            return super().predict_action_chunk(batch, **kwargs)  # type: ignore[misc]
        self.eval()  # type: ignore[attr-defined]
        return self.sdn_step(batch, **kwargs).chunk
