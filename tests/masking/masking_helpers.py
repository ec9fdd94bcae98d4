"""Test doubles and builders shared by the masking tests (scripted detections and tracks, SDN configs)."""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass, field, fields

import torch

from lerobot_sdn.core.config import SDNConfig
from lerobot_sdn.masking.config import MaskingConfig
from lerobot_sdn.masking.detection.grounding import PhraseBoxes
from lerobot_sdn.masking.geometry import boxes_to_mask


@dataclass
class ScriptedDetector:
    """A detector returning given boxes (what a real detector would find), and logging its calls."""

    boxes: dict[str, tuple[float, float, float, float]]
    """Phrase -> xyxy box, found in every image; phrases not listed are not found."""

    calls: list[list[tuple[str, ...]]] = field(default_factory=list)
    """Per call, the phrases of each image."""

    def detect(self, images: Sequence[torch.Tensor], phrases: Sequence[Sequence[str]]) -> list[PhraseBoxes]:
        self.calls.append([tuple(p) for p in phrases])
        results = []
        for image_phrases in phrases:
            found = torch.tensor([p in self.boxes for p in image_phrases])
            boxes = torch.tensor([self.boxes.get(p, (0.0, 0.0, 0.0, 0.0)) for p in image_phrases])
            results.append(PhraseBoxes(boxes=boxes, scores=found.float(), found=found))
        return results


@dataclass
class ScriptedTrack:
    tracker: ScriptedTracker
    masks: torch.Tensor

    def update(self, frame: torch.Tensor) -> torch.Tensor:
        self.tracker.updates += 1
        return self.tracker.next_masks if self.tracker.next_masks is not None else self.masks


@dataclass
class ScriptedTracker:
    """Tracks by repeating the prompt boxes as masks, or returns ``next_masks`` when set."""

    next_masks: torch.Tensor | None = None
    starts: int = 0
    updates: int = 0

    def start(self, frame: torch.Tensor, boxes: torch.Tensor) -> tuple[ScriptedTrack, torch.Tensor]:
        self.starts += 1
        height, width = frame.shape[:2]
        masks = torch.stack([boxes_to_mask(box[None], torch.tensor([True]), height, width) for box in boxes])
        return ScriptedTrack(self, masks), masks


def sdn_with_masking(masking: MaskingConfig | None = None, **sdn_kwargs) -> SDNConfig:
    """An enabled SDNConfig carrying ``masking`` (set as an attribute while SDNConfig lacks the field)."""
    masking = masking or MaskingConfig()
    if "masking" in {f.name for f in fields(SDNConfig)}:
        return SDNConfig(enable=True, masking=masking, **sdn_kwargs)
    sdn = SDNConfig(enable=True, **sdn_kwargs)
    sdn.masking = masking
    return sdn
