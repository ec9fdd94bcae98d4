"""The preprocessor step that writes SDN's object masks: ``observation.sdn_masks.<camera>``.

It runs in the policy preprocessor right after the batch dimension is added, where the camera images are
still lerobot's float [0, 1] ``(B, 3, H, W)`` on the CPU, and before tokenisation, normalisation, device moves
and GR00T's packing (which drops the raw images).

Replanning: masks are only needed when the policy computes a new chunk. ``select_action`` does that on its
first call after a reset and then whenever its action queue runs dry, i.e. every ``n_action_steps`` calls.
The step mirrors this: it computes fresh masks on the calls ``0, R, 2R, ...`` of an episode
(``R = replan_every``) and hands the last masks on in between, so the detector and tracker run once per
chunk, not once per env step. A policy that reads the ``H`` last frames (``history``, Diffusion Policy's
``n_obs_steps``) gets fresh masks on the ``H - 1`` calls before each replanning call too, so every frame it
reads has its own mask. An episode starts at ``reset()``, which lerobot-rollout calls through the
pipeline and the SDN policy's ``reset()`` calls through ``lerobot_sdn.masking.episode_starts``.
"""

from __future__ import annotations

import atexit
import logging
import time
from collections.abc import Callable
from dataclasses import asdict, dataclass, field
from pathlib import Path
from typing import Any

import torch
from lerobot.configs.types import PipelineFeatureType, PolicyFeature
from lerobot.processor import ProcessorStep, ProcessorStepRegistry, TransitionKey
from torch import Tensor

from lerobot_sdn.masking.config import MaskingConfig
from lerobot_sdn.masking.detection.source import GroundedSam2Source
from lerobot_sdn.masking.keys import (
    IMAGE_PREFIX,
    MASKS_MISSING_KEY,
    ROLES_KEY,
    SEGMENTATION_PREFIX,
    camera_name,
    mask_key,
)
from lerobot_sdn.masking.simulator.source import ShamSource, SimulatorSource
from lerobot_sdn.masking.sources import MaskSource
from lerobot_sdn.masking.visualize import MaskRecorder
from lerobot_sdn.plumbing.runtime_steps import RuntimeStep

logger = logging.getLogger(__name__)

STEP_NAME = "sdn_object_masking"


def make_source(config: MaskingConfig, device: str) -> MaskSource:
    """The source ``config.source`` names."""
    if config.source == "grounded_sam2":
        return GroundedSam2Source(config, device)
    if config.source == "simulator":
        return SimulatorSource(config.objects)
    if config.source == "sham":
        return ShamSource(config.objects)
    raise ValueError(
        f"sdn.masking.source: {config.source!r} has no masking step (the caller provides the masks)"
    )


@dataclass
class MaskingDiagnostics:
    """What the masking step did, for logs and tests."""

    episodes: int = 0
    """Episodes that started (the first one included) and got at least one call."""

    fresh_masks: int = 0
    """Replanning steps with freshly computed masks."""

    reused_masks: int = 0
    """Calls between replanning steps that handed on the last masks."""

    missing: dict[str, int] = field(default_factory=dict)
    """Phrase -> replanning steps (summed over envs) in which it was found in no camera."""

    envs_without_masks: int = 0
    """Replanning steps (summed over envs) that got all-zero masks because an object was missing."""


@ProcessorStepRegistry.register(name=STEP_NAME)
@dataclass(eq=False)
class ObjectMaskingStep(RuntimeStep, ProcessorStep):
    """Writes ``observation.sdn_masks.<camera>`` (B, 1, H, W) float in {0, 1} for every
    ``observation.images.<camera>``, and ``observation.sdn_masks_missing`` (B,) bool.

    Masks are final: grown by ``mask_pad_px`` and without robot pixels where the source knows them.
    """

    masking: MaskingConfig = field(default_factory=MaskingConfig)
    """Where masks come from and how they are drawn (a dict is accepted, as loaded from JSON)."""

    mask_pad_px: int = 3
    """Pixels by which masks are grown (``sdn.mask_pad_px``)."""

    replan_every: int = 1
    """Calls between fresh masks: the policy's replanning period."""

    history: int = 1
    """Frames the policy reads per chunk (the current one and ``history - 1`` before it)."""

    device: str = "cpu"
    """Device of the detector and tracker."""

    source: MaskSource | None = field(default=None, repr=False)
    """Where objects are found; ``None`` builds the one ``masking.source`` names (a seam for tests)."""

    def __post_init__(self) -> None:
        if isinstance(self.masking, dict):
            self.masking = MaskingConfig(**self.masking)
        if self.mask_pad_px < 0:
            raise ValueError(f"sdn.mask_pad_px: must be >= 0, got {self.mask_pad_px}")
        if self.replan_every < 1:
            raise ValueError(f"sdn.masking.replan_every: must be >= 1, got {self.replan_every}")
        if self.history < 1:
            raise ValueError(f"the policy's n_obs_steps: must be >= 1, got {self.history}")
        if self.source is None:
            self.source = make_source(self.masking, self.device)
        self.diagnostics = MaskingDiagnostics()
        self._calls = 0
        self._last: tuple[dict[str, Tensor], Tensor] | None = None
        self._logged_missing: set[str] = set()
        self.timers: list[Callable[[float], None]] = []
        """Told the wall seconds of every call (lerobot-eval's metrics: the masking time a step pays)."""
        self.first_episode: int | None = None
        """The number of the batch's first environment's episode, as lerobot-eval's files number it
        (``episode_ix`` in ``eval_info.json``), set by whoever knows it before each rollout (lerobot-eval's
        metrics hook); ``None``: counted from the episodes this step saw."""
        self._batch = 1
        self._recorder: MaskRecorder | None = None
        if self.masking.debug_dir is not None:
            self._recorder = MaskRecorder(Path(self.masking.debug_dir))
            # The last episode has no successor to flush it.
            atexit.register(self._recorder.flush)

    def get_config(self) -> dict[str, Any]:
        return {
            "masking": asdict(self.masking),
            "mask_pad_px": self.mask_pad_px,
            "replan_every": self.replan_every,
            "history": self.history,
            "device": self.device,
        }

    def reset(self) -> None:
        """Start a new episode: forget tracks and masks, restart the replanning count.

        Before the first episode this loads the source's models, so a detector or tracker that cannot be
        loaded stops the run before its first step (lerobot-eval resets the policy, lerobot-rollout the
        preprocessor, before anything else).
        """
        self.source.prepare()
        if self._calls == 0:
            return
        self._calls = 0
        self._last = None
        self._logged_missing.clear()
        self.source.start_episode()
        if self._recorder is not None:
            self._recorder.start_episode()

    def transform_features(
        self, features: dict[PipelineFeatureType, dict[str, PolicyFeature]]
    ) -> dict[PipelineFeatureType, dict[str, PolicyFeature]]:
        # Masks are an input of SDN's sampler, not of the model: they are not declared as policy features.
        return features

    def __call__(self, transition: dict) -> dict:
        if not self.timers:
            return self._masked(transition)
        start = time.perf_counter()
        masked = self._masked(transition)
        if str(self.device).startswith("cuda") and torch.cuda.is_available():  # the detector runs asynchronously
            torch.cuda.synchronize()
        seconds = time.perf_counter() - start
        for timer in self.timers:
            timer(seconds)
        return masked

    def _masked(self, transition: dict) -> dict:
        observation = transition.get(TransitionKey.OBSERVATION)
        if not isinstance(observation, dict):
            raise ValueError("sdn masking step: the transition has no observation")
        images = {key: value for key, value in sorted(observation.items()) if key.startswith(IMAGE_PREFIX)}
        batch = self._check_images(images)
        if self._calls == 0:
            self.diagnostics.episodes += 1
            self._batch = batch
        if self._reads_fresh_frame():
            tasks = self._tasks(transition.get(TransitionKey.COMPLEMENTARY_DATA), batch)
            located = self.source.locate(images, tasks, observation)
            masks, missing = located.final_masks(self.masking.mask_type, self.mask_pad_px)
            self._handle_missing(located.missing)
            self._last = (masks, missing)
            self.diagnostics.fresh_masks += 1
            if self._recorder is not None:
                self._recorder.add({camera_name(k): v for k, v in images.items()}, masks)
        else:
            masks, missing = self._last
            self._check_reused(masks, images)
            self.diagnostics.reused_masks += 1
        self._calls += 1

        # Label images and object roles are an input of the masking step only.
        new_observation = {
            key: value
            for key, value in observation.items()
            if not key.startswith(f"{SEGMENTATION_PREFIX}.") and key != ROLES_KEY
        }
        for key in images:
            new_observation[mask_key(key)] = masks[camera_name(key)]
        new_observation[MASKS_MISSING_KEY] = missing
        new_transition = dict(transition)
        new_transition[TransitionKey.OBSERVATION] = new_observation
        return new_transition

    def _reads_fresh_frame(self) -> bool:
        """Whether this call's frame is one that the next chunk reads (the replanning call or the ``history - 1``
        calls before it)."""
        phase = self._calls % self.replan_every
        return phase == 0 or phase > self.replan_every - self.history

    @staticmethod
    def _check_images(images: dict[str, Any]) -> int:
        if not images:
            raise ValueError(f"sdn masking step: the observation has no camera images ({IMAGE_PREFIX}*)")
        batches = set()
        for key, image in images.items():
            if (
                not isinstance(image, Tensor)
                or image.ndim != 4
                or image.shape[1] != 3
                or not image.is_floating_point()
            ):
                raise ValueError(
                    f"sdn masking step: {key} must be float (B, 3, H, W) in [0, 1] after the batch "
                    f"step, got {getattr(image, 'dtype', type(image))} "
                    f"{tuple(getattr(image, 'shape', ()))}"
                )
            batches.add(image.shape[0])
        if len(batches) != 1:
            raise ValueError(f"sdn masking step: cameras disagree on the batch size: {sorted(batches)}")
        return batches.pop()

    @staticmethod
    def _tasks(complementary: dict | None, batch: int) -> list[str] | None:
        task = (complementary or {}).get("task")
        if task is None:
            return None
        tasks = [task] * batch if isinstance(task, str) else list(task)
        if len(tasks) != batch:
            raise ValueError(f"sdn masking step: {len(tasks)} task strings for a batch of {batch}")
        return tasks

    def _check_reused(self, masks: dict[str, Tensor], images: dict[str, Tensor]) -> None:
        for key, image in images.items():
            mask = masks.get(camera_name(key))
            if mask is None or mask.shape[0] != image.shape[0] or mask.shape[2:] != image.shape[2:]:
                raise ValueError(
                    f"sdn masking step: {key} changed shape or appeared within a replanning period "
                    f"({tuple(image.shape)}); masks are computed every {self.replan_every} calls"
                )

    def _episode_of(self, env: int) -> int:
        """Environment ``env``'s episode, numbered from 0 as lerobot-eval's files number them."""
        first = self.first_episode
        if first is None:  # the same numbering where the episodes of every rollout are counted here
            first = (self.diagnostics.episodes - 1) * self._batch
        return first + env

    def _handle_missing(self, missing: list[list[str]]) -> None:
        for env, names in enumerate(missing):
            for name in names:
                self.diagnostics.missing[name] = self.diagnostics.missing.get(name, 0) + 1
                if name not in self._logged_missing:
                    self._logged_missing.add(name)
                    logger.warning(
                        "sdn masking: %r not found in any camera (episode_ix %d, as eval_info.json numbers "
                        "episodes); retrying at the next replanning step",
                        name,
                        self._episode_of(env),
                    )
        lacking = {env: names for env, names in enumerate(missing) if names}
        if not lacking:
            return
        if self.masking.on_missing_object == "error":
            raise RuntimeError(
                f"sdn masking: objects not found in any camera: {lacking} (env: phrases). Lower "
                "--policy.sdn.masking.box_threshold / text_threshold, name the objects with "
                "--policy.sdn.masking.phrases, or set --policy.sdn.masking.on_missing_object=smoothness_only"
            )
        self.diagnostics.envs_without_masks += len(lacking)
