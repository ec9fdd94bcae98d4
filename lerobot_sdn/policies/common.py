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
from typing import Any, ClassVar, Protocol

import draccus
import torch
from draccus.choice_types import CHOICE_TYPE_KEY
from draccus.parsers.encoding import encode_dataclass
from lerobot.utils.constants import ACTION
from torch import Tensor

from lerobot_sdn.core.capabilities import Capabilities
from lerobot_sdn.core.config import SDNConfig
from lerobot_sdn.core.runner import SelectedDiffusionNoise
from lerobot_sdn.core.step import SDNStep
from lerobot_sdn.masking.episode_starts import notify_episode_start
from lerobot_sdn.masking.pipeline import with_masking_step
from lerobot_sdn.plumbing import integration
from lerobot_sdn.plumbing.persistence import save_sdn_config


@dataclass
class SDNConfigFields:
    """Adds ``sdn`` to a lerobot policy config; mixed in before the lerobot class."""

    sdn: SDNConfig = field(default_factory=SDNConfig)
    """Selected Diffusion Noise settings (``--policy.sdn.*``); stored in ``sdn_config.json``, not config.json."""

    sdn_adapter: ClassVar[type]
    """The family's adapter (:mod:`lerobot_sdn.adapters`): the policy samples candidates through it, and its
    ``capabilities`` say which methods and corruptions this policy type can run."""

    def __post_init__(self) -> None:
        super().__post_init__()  # type: ignore[misc]
        self.check_sdn()

    def check_sdn(self) -> None:
        """The checks of ``sdn`` that need this policy (candidate length, executed steps, action size, type);
        run when the config is built, again when ``sdn`` is replaced (``sdn_config.json``) and when the policy
        is built (``--policy.type`` learns its action size from the dataset or env only then)."""
        action = self.output_features.get(ACTION)  # type: ignore[attr-defined]
        self.sdn.check_for_policy(self.sdn_candidate_length, self.n_action_steps,  # type: ignore[attr-defined]
                                  None if action is None else action.shape[0])
        self.sdn.check_fits(self.sdn_capabilities())

    def sdn_capabilities(self) -> Capabilities:
        """What this policy can do for SDN's methods and corruptions: its adapter's capabilities, narrowed
        where one of its settings takes one away."""
        return self.sdn_adapter.capabilities

    @property
    def resizes_images(self) -> bool:
        """Whether the policy brings every camera image to its model's own size (PI0's and SmolVLA's padded
        resize, X-VLA's and GR00T's processors), so that any camera size works; a policy that does not takes
        images of the size it was trained on only (see :mod:`lerobot_sdn.evaluation.run_inputs`)."""
        return True

    @property
    def sdn_candidate_length(self) -> int:
        """Steps of one candidate as SDN scores it, from the first step that is executed to the end of what the
        model predicts (the chunk, for policies whose chunks start at the current step)."""
        return self.chunk_size  # type: ignore[attr-defined]

    def sdn_horizons(self) -> tuple[int, int]:
        """``sdn``'s ``(grounding_horizon, smoothness_horizon)`` resolved against this policy's chunks."""
        return self.sdn.horizons(self.sdn_candidate_length, self.n_action_steps)  # type: ignore[attr-defined]

    def add_runtime_steps(self, preprocessor: Any) -> Any:
        """``preprocessor`` with the run-time steps these SDN settings need (see
        :mod:`lerobot_sdn.plumbing.runtime_steps`): the object-masking step; a policy type may add its own."""
        return with_masking_step(preprocessor, self)

    def _save_pretrained(self, save_directory: Path) -> None:
        super()._save_pretrained(save_directory)  # type: ignore[misc]
        save_sdn_config(self.sdn, Path(save_directory))


def keeping_displaced_names(get_choice_name: Callable) -> Callable:
    """lerobot's ``PreTrainedConfig.get_choice_name`` that also names lerobot's own config classes whose slot
    the plugin took (:func:`take_over_registry_slot`).

    lerobot itself builds some configs from its own classes (GR00T's base-model loading), and user code may
    too; without this such an instance would have no registry name (``.type``, JSON encoding).
    """

    def wrapper(cls: type, subcls: type) -> str:
        return integration.displaced_type(subcls) or get_choice_name(cls, subcls)

    return wrapper


def take_over_registry_slot(config_cls: type, policy_type: str) -> None:
    """Register ``config_cls`` under lerobot's own ``policy_type`` and keep ``sdn`` out of its JSON encoding.

    ``register_subclass`` refuses a taken name, so the registry entry is replaced (see
    :data:`lerobot_sdn.plumbing.integration.REGISTRY_SLOTS`). The encoder drops ``sdn`` wherever lerobot serialises the
    config (``config.json``, ``train_config.json``), which keeps both loadable by vanilla lerobot.
    """
    integration.take_registry_slot(config_cls, policy_type)

    def encode_without_sdn(config: Any, declared_type: Any = None) -> dict[str, Any]:
        encoded = encode_dataclass(config, declared_type)
        encoded.pop("sdn")
        return {CHOICE_TYPE_KEY: policy_type, **encoded}

    draccus.encode.register(config_cls, encode_without_sdn)


class SDNStepListener(Protocol):
    """Observes an SDN policy (``policy.sdn_step_listeners``): called with the result of every SDN step, in
    the thread that ran it (RTC runs steps in a background thread). A listener that also has
    ``after_select_action(policy, replanned, seconds)`` is told of every ``select_action`` call, SDN on or
    off: whether it computed a new chunk, and its wall time."""

    def __call__(self, step: SDNStep) -> None: ...


class SDNPolicyMixin:
    """Gives a lerobot flow-matching policy an SDN runner; mixed in before the lerobot class.

    Subclasses send their chunk-producing method through :meth:`sdn_step` when ``config.sdn.enable`` is set;
    the adapter is the one their config names (``sdn_adapter``).
    """

    @property
    def sdn_enabled(self) -> bool:
        """Whether SDN runs; a config of lerobot's own class (no ``sdn`` field) runs lerobot's sampler."""
        sdn = getattr(self.config, "sdn", None)  # type: ignore[attr-defined]
        return sdn is not None and sdn.enable

    def __init__(self, config: Any, *args: Any, **kwargs: Any) -> None:
        if isinstance(config, SDNConfigFields):
            config.check_sdn()  # the features are final now
        super().__init__(config, *args, **kwargs)  # type: ignore[call-arg]
        self.sdn_runner = SelectedDiffusionNoise(config.sdn_adapter(self), config)
        self.last_sdn_step: SDNStep | None = None
        self.sdn_step_listeners: list[SDNStepListener] = []
        """Observers of this policy (see :class:`SDNStepListener`): lerobot-eval's metrics recorder, the
        rollout step recorder, your own."""

    def reset(self) -> None:
        super().reset()  # type: ignore[misc]
        if self.sdn_enabled:
            # lerobot-eval resets the policy, never the preprocessor: the masking steps learn of the episode here
            notify_episode_start(self.config.sdn)  # type: ignore[attr-defined]

    def _queued_action_count(self) -> int:
        """Actions left in lerobot's queue; ``select_action`` computes a new chunk when it is empty."""
        return len(self._queues[ACTION])  # type: ignore[attr-defined]  (SmolVLA's queue)

    def select_action(self, batch: dict[str, Tensor], *args: Any, **kwargs: Any) -> Tensor:
        timers = [each for each in self.sdn_step_listeners if hasattr(each, "after_select_action")]
        if not timers:
            return super().select_action(batch, *args, **kwargs)  # type: ignore[misc]
        replanning = self._queued_action_count() == 0
        start = time.perf_counter()
        action = super().select_action(batch, *args, **kwargs)  # type: ignore[misc]
        if action.is_cuda:  # the chunk is computed asynchronously: time it to the end
            torch.cuda.synchronize(action.device)
        seconds = time.perf_counter() - start
        for listener in timers:
            listener.after_select_action(self, replanning, seconds)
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
