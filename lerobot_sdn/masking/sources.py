"""What every mask source provides: where the task objects of a replanning step are, and the work it did.

The sources: :class:`~lerobot_sdn.masking.detection.source.GroundedSam2Source` (Grounding-DINO detects the
instruction's objects, SAM2 tracks them) and :class:`~lerobot_sdn.masking.simulator.source.SimulatorSource`
(the label images a simulator env renders next to its cameras; its sham variant moves each mask off the objects).
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Protocol

from torch import Tensor

from lerobot_sdn.masking.objects import LocatedObjects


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
