"""Object masks found by models: Grounding-DINO boxes on an episode's first frame, SAM2 tracking after."""

from __future__ import annotations

from collections.abc import Iterator
from contextlib import contextmanager
from dataclasses import dataclass

import torch
from torch import Tensor

from lerobot_sdn.masking.config import MaskingConfig
from lerobot_sdn.masking.detection.detector import GroundingDinoDetector, PhraseDetector
from lerobot_sdn.masking.detection.grounding import PhraseBoxes
from lerobot_sdn.masking.detection.phrases import parse_phrases
from lerobot_sdn.masking.detection.tracker import ObjectTracker, Sam2Tracker, Track
from lerobot_sdn.masking.geometry import masks_to_boxes, to_uint8_hwc
from lerobot_sdn.masking.keys import camera_name
from lerobot_sdn.masking.objects import CameraObjects, LocatedObjects
from lerobot_sdn.masking.sources import SourceCounters
from lerobot_sdn.plumbing.errors import SDNConfigError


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
