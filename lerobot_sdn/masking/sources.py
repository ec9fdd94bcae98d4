"""Mask sources: where the task objects of a replanning step are found.

``GroundedSam2Source`` detects the instruction's objects with Grounding-DINO and tracks them with SAM2;
``SimulatorSource`` reads the label images a simulator env renders next to its camera images.
"""

from __future__ import annotations

from collections.abc import Iterator
from contextlib import contextmanager
from dataclasses import dataclass
from typing import Protocol

import torch
from torch import Tensor

from lerobot_sdn.errors import SDNConfigError
from lerobot_sdn.masking.config import MaskingConfig
from lerobot_sdn.masking.detector import GroundingDinoDetector, PhraseDetector
from lerobot_sdn.masking.geometry import masks_to_boxes, to_uint8_hwc
from lerobot_sdn.masking.grounding import PhraseBoxes
from lerobot_sdn.masking.keys import OBJECT_ROLES, ROBOT_LABEL, ROLES_KEY, camera_name, segmentation_key
from lerobot_sdn.masking.objects import CameraObjects, LocatedObjects
from lerobot_sdn.masking.phrases import parse_phrases
from lerobot_sdn.masking.tracker import ObjectTracker, Sam2Tracker, Track


@contextmanager
def _loading(field: str, model: str, checkpoint: str) -> Iterator[None]:
    """Turn a failure to load ``checkpoint`` (no such folder, no network, no weights) into one line that names
    it and what else the user can run."""
    try:
        yield
    except Exception as error:  # transformers and the hub raise many types; all mean "cannot load"
        reason = (str(error).strip().splitlines() or [type(error).__name__])[0][:200]
        raise SDNConfigError(
            f"sdn.masking.{field}",
            f"cannot load the {model} checkpoint {checkpoint!r} ({type(error).__name__}: {reason})",
            f"download it or name a local folder with --policy.sdn.masking.{field}, take object masks from "
            "elsewhere with --policy.sdn.masking.source=simulator|observation, or build the negative without "
            "masks with --policy.sdn.corruption=text|state",
        ) from error


@dataclass
class SourceCounters:
    """Work done by a source, for the step's diagnostics."""

    detector_images: int = 0
    """Images passed through the detector."""

    tracker_frames: int = 0
    """Frames passed through the tracker (prompt frames included)."""


class MaskSource(Protocol):
    """Locates the task objects in the cameras of a batch, once per replanning step."""

    counters: SourceCounters

    def prepare(self) -> None:
        """Load what locating needs (models), raising :class:`SDNConfigError` if it cannot be loaded."""
        ...

    def start_episode(self) -> None:
        """Forget everything about the previous episode."""
        ...

    def locate(self, images: dict[str, Tensor], tasks: list[str] | None, observation: dict) -> LocatedObjects:
        """``images``: ``observation.images.<camera>`` float (B, 3, H, W); ``tasks``: one per env."""
        ...


@dataclass
class _Stream:
    """Detection and tracking state of one camera of one env."""

    phrases: tuple[str, ...]
    track: Track | None
    tracked: list[int]
    """Phrase indices that ``track`` follows, in its object order."""
    age: int = 0
    """Replanning steps since this stream's detection."""


class GroundedSam2Source:
    """Grounding-DINO boxes on the first frame of an episode (and after a miss, or every ``redetect_every``
    replanning steps), SAM2 tracking in between.

    ``detector`` and ``tracker`` default to the checkpoints named in ``config`` and are loaded on first use;
    passing them is the seam for other models and for tests.
    """

    def __init__(
        self,
        config: MaskingConfig,
        device: str,
        detector: PhraseDetector | None = None,
        tracker: ObjectTracker | None = None,
    ) -> None:
        self.config = config
        self.device = device
        self._detector = detector
        self._tracker = tracker
        self._streams: dict[tuple[int, str], _Stream] = {}
        self._retry: set[int] = set()
        self.counters = SourceCounters()

    @property
    def detector(self) -> PhraseDetector:
        if self._detector is None:
            with _loading("detector", "Grounding-DINO", self.config.detector):
                self._detector = GroundingDinoDetector(
                    self.config.detector,
                    self.device,
                    self.config.box_threshold,
                    self.config.text_threshold,
                    self.config.bf16_autocast,
                )
        return self._detector

    @property
    def tracker(self) -> ObjectTracker:
        if self._tracker is None:
            with _loading("tracker", "SAM2", self.config.tracker):
                self._tracker = Sam2Tracker(self.config.tracker, self.device, self.config.bf16_autocast)
        return self._tracker

    def prepare(self) -> None:
        self.detector, self.tracker  # noqa: B018 - loads both

    def start_episode(self) -> None:
        self._streams.clear()
        self._retry.clear()

    def _phrases(self, tasks: list[str] | None, batch: int) -> list[tuple[str, ...]]:
        if self.config.phrases:
            return [tuple(self.config.phrases)] * batch
        if tasks is None:
            raise ValueError(
                "sdn.masking: no task instruction in the batch (complementary_data['task']) to parse "
                "object phrases from; name them with --policy.sdn.masking.phrases"
            )
        return [tuple(parse_phrases(task)) for task in tasks]

    def _needs_detection(self, env: int, camera: str, phrases: tuple[str, ...]) -> bool:
        stream = self._streams.get((env, camera))
        if stream is None or stream.phrases != phrases or env in self._retry:
            return True
        return self.config.redetect_every is not None and stream.age >= self.config.redetect_every

    def locate(self, images: dict[str, Tensor], tasks: list[str] | None, observation: dict) -> LocatedObjects:
        frames = {camera_name(key): to_uint8_hwc(value) for key, value in images.items()}
        batch = next(iter(frames.values())).shape[0]
        phrases = self._phrases(tasks, batch)
        for stream in self._streams.values():
            stream.age += 1
        detected = self._detect(frames, phrases)
        num_objects = max(len(p) for p in phrases)
        cameras = {}
        for camera, frame in frames.items():
            height, width = frame.shape[1:3]
            objects = CameraObjects(
                boxes=torch.zeros(batch, num_objects, 4),
                masks=torch.zeros(batch, num_objects, height, width, dtype=torch.bool),
                present=torch.zeros(batch, num_objects, dtype=torch.bool),
            )
            for env in range(batch):
                if (env, camera) in detected:
                    self._start_stream(env, camera, frame[env], phrases[env], detected[env, camera], objects)
                else:
                    self._follow_stream(env, camera, frame[env], objects)
            cameras[camera] = objects

        seen = torch.stack([objects.present for objects in cameras.values()]).any(dim=0)  # (B, K)
        missing = [
            [phrase for k, phrase in enumerate(phrases[env]) if not seen[env, k]] for env in range(batch)
        ]
        self._retry = {env for env in range(batch) if missing[env]}
        return LocatedObjects(cameras=cameras, missing=missing)

    def _detect(
        self, frames: dict[str, Tensor], phrases: list[tuple[str, ...]]
    ) -> dict[tuple[int, str], PhraseBoxes]:
        """One batched detector call over every (env, camera) that needs a detection."""
        jobs = [
            (env, camera)
            for camera, frame in frames.items()
            for env in range(frame.shape[0])
            if self._needs_detection(env, camera, phrases[env])
        ]
        if not jobs:
            return {}
        detections = self.detector.detect(
            [frames[camera][env] for env, camera in jobs], [phrases[env] for env, _ in jobs]
        )
        self.counters.detector_images += len(jobs)
        return dict(zip(jobs, detections, strict=True))

    def _start_stream(
        self,
        env: int,
        camera: str,
        frame: Tensor,
        phrases: tuple[str, ...],
        found: PhraseBoxes,
        objects: CameraObjects,
    ) -> None:
        """A new track from the detected boxes; on this frame the boxes are the detector's."""
        tracked = torch.nonzero(found.found).flatten().tolist()
        track = None
        if tracked:
            track, masks = self.tracker.start(frame, found.boxes[tracked])
            self.counters.tracker_frames += 1
            objects.masks[env, tracked] = masks
            objects.boxes[env, tracked] = found.boxes[tracked]
            objects.present[env, tracked] = True
        self._streams[env, camera] = _Stream(phrases, track, tracked)

    def _follow_stream(self, env: int, camera: str, frame: Tensor, objects: CameraObjects) -> None:
        """The tracked objects in the next frame; boxes are their masks' bounding boxes."""
        stream = self._streams[env, camera]
        if stream.track is None:
            return
        masks = stream.track.update(frame)
        self.counters.tracker_frames += 1
        # An object the tracker lost (empty mask) counts as not located, so a miss triggers re-detection.
        boxes, nonempty = masks_to_boxes(masks)
        objects.masks[env, stream.tracked] = masks
        objects.boxes[env, stream.tracked] = boxes
        objects.present[env, stream.tracked] = nonempty


class SimulatorSource:
    """Ground-truth masks from label images rendered by the env (see ``lerobot_sdn.masking.simulator``):
    0 = background, 1..254 = task objects, 255 = robot. A task object that no camera sees is hidden already,
    so nothing is ever missing.

    ``objects`` are the roles (:data:`~lerobot_sdn.masking.keys.OBJECT_ROLES`) whose objects are kept; an env
    publishes each object's role in ``observation.sdn_object_roles`` (the two-cube tasks' target and
    distractor); where it publishes none, every labelled object is a target.
    """

    def __init__(self, objects: tuple[str, ...] | list[str] = ("target",)) -> None:
        self.counters = SourceCounters()
        self.objects = tuple(objects)

    def prepare(self) -> None:
        return None

    def start_episode(self) -> None:
        return None

    def locate(self, images: dict[str, Tensor], tasks: list[str] | None, observation: dict) -> LocatedObjects:
        cameras = {}
        batch = None
        for key, image in images.items():
            camera = camera_name(key)
            label_key = segmentation_key(camera)
            if label_key not in observation:
                raise KeyError(
                    f"sdn.masking.source='simulator' needs {label_key!r}, the segmentation render of camera "
                    f"{camera!r}, in the observation; use an env that publishes it, e.g. --env.type=aloha_sdn"
                )
            labels = observation[label_key]
            if (
                labels.ndim != 4
                or labels.shape[1] != 1
                or labels.shape[0] != image.shape[0]
                or labels.shape[2:] != image.shape[2:]
            ):
                raise ValueError(
                    f"{label_key} has shape {tuple(labels.shape)}; expected (B, 1, H, W) = "
                    f"({image.shape[0]}, 1, {image.shape[2]}, {image.shape[3]}) to match {key}"
                )
            labels = labels[:, 0].round().long().cpu()
            kept = self._kept_objects(observation, labels)
            object_ids = torch.arange(1, kept.shape[1] + 1)
            masks = (labels[:, None] == object_ids[None, :, None, None]) & kept[:, :, None, None]
            boxes, present = masks_to_boxes(masks)
            cameras[camera] = CameraObjects(
                boxes=boxes, masks=masks, present=present, robot=labels == ROBOT_LABEL
            )
            batch = labels.shape[0]
        if batch is None:
            raise ValueError("sdn.masking: the batch has no camera images")
        return LocatedObjects(cameras=cameras, missing=[[] for _ in range(batch)])

    def _kept_objects(self, observation: dict, labels: Tensor) -> Tensor:
        """(B, K) bool: which object labels ``1..K`` of ``labels`` (B, H, W) have a role in ``objects``."""
        objects = labels.masked_fill(labels == ROBOT_LABEL, 0)
        if ROLES_KEY not in observation:
            if self.objects != ("target",):
                raise SDNConfigError(
                    "sdn.masking.objects", f"{list(self.objects)} needs the env's object roles "
                    f"({ROLES_KEY}), and this env publishes none: all its objects are targets",
                    "leave --policy.sdn.masking.objects out, or use an env that publishes roles "
                    "(--env.type=aloha_fast_sdn)",
                )
            num_objects = int(objects.max()) if objects.numel() else 0
            return torch.ones(labels.shape[0], num_objects, dtype=torch.bool)
        roles = observation[ROLES_KEY].round().long().cpu()
        if roles.ndim != 2 or roles.shape[0] != labels.shape[0]:
            raise ValueError(f"{ROLES_KEY} has shape {tuple(roles.shape)}; expected (B, K) with B = "
                             f"{labels.shape[0]}")
        if objects.numel() and int(objects.max()) > roles.shape[1]:
            raise ValueError(f"label image has object label {int(objects.max())}, but {ROLES_KEY} names "
                             f"{roles.shape[1]} objects")
        if not ((roles >= 1) & (roles <= len(OBJECT_ROLES))).all():
            raise ValueError(f"{ROLES_KEY} holds {sorted(set(roles.flatten().tolist()))}; role codes are 1.."
                             f"{len(OBJECT_ROLES)} ({OBJECT_ROLES})")
        codes = {name: OBJECT_ROLES.index(name) + 1 for name in self.objects}
        for env, env_roles in enumerate(roles.tolist()):
            absent = [name for name, code in codes.items() if code not in env_roles]
            if absent:
                present = [OBJECT_ROLES[code - 1] for code in env_roles]
                raise SDNConfigError(
                    "sdn.masking.objects", f"this task has no {absent} object (env {env}); its objects: "
                    f"{present}", "choose among them with --policy.sdn.masking.objects=[...]",
                )
        return torch.isin(roles, torch.tensor(list(codes.values())))


def make_source(config: MaskingConfig, device: str) -> MaskSource:
    """The source ``config.source`` names."""
    if config.source == "grounded_sam2":
        return GroundedSam2Source(config, device)
    if config.source == "simulator":
        return SimulatorSource(config.objects)
    raise ValueError(
        f"sdn.masking.source: {config.source!r} has no masking step (the caller provides the masks)"
    )
