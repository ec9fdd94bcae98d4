"""Settings of the object-masking preprocessor step, reachable as ``--policy.sdn.masking.*``."""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Literal

from lerobot_sdn.core.setting_checks import check_field_values, refuse_unused
from lerobot_sdn.masking.keys import OBJECT_ROLES
from lerobot_sdn.plumbing.errors import SDNConfigError

MaskSourceName = Literal["grounded_sam2", "simulator", "sham", "observation"]
MaskType = Literal["box", "segmentation"]
OnMissingObject = Literal["error", "smoothness_only"]

SOURCES = ("grounded_sam2", "simulator", "sham", "observation")
SIMULATOR_SOURCES = ("simulator", "sham")
"""The sources that read the label images a simulator env renders."""
MASK_TYPES = ("box", "segmentation")
ON_MISSING_OBJECT = ("error", "smoothness_only")
GROUNDED_SAM2_SETTINGS = ("detector", "tracker", "phrases", "box_threshold", "text_threshold",
                          "on_missing_object", "redetect_every", "device", "bf16_autocast")
"""Settings read only by ``source='grounded_sam2'`` (the simulator's masks find every object)."""
MASKING_STEP_SETTINGS = ("mask_type", "replan_every", "debug_dir")
"""Settings of the masking step, which ``source='observation'`` does not insert."""


@dataclass
class MaskingConfig:
    """Where SDN's object masks come from and how they are drawn.

    The masks are computed once per replanning step (see ``replan_every``), grown by ``sdn.mask_pad_px`` and
    written under ``observation.sdn_masks.<camera>`` for the policy.
    """

    source: MaskSourceName = "grounded_sam2"
    """``grounded_sam2``: Grounding-DINO finds the task objects on an episode's first frame, SAM2 tracks them
    after; ``simulator``: the simulator's segmentation render (needs an env that publishes it, e.g.
    ``--env.type=aloha_sdn``); ``sham``: the simulator's masks, each moved by the shortest translation that
    takes it off every object and the robot (a control: it hides as much, but no object); ``observation``:
    the caller already puts final masks in the observation, no masking step is inserted."""

    detector: str = "IDEA-Research/grounding-dino-base"
    """Grounding-DINO checkpoint: a hub id or a local folder (``grounded_sam2`` only)."""

    tracker: str = "facebook/sam2.1-hiera-large"
    """SAM2 video checkpoint: a hub id or a local folder (``grounded_sam2`` only)."""

    phrases: list[str] = field(default_factory=list)
    """Object phrases to detect, e.g. ``["carrot", "plate"]``; empty means parse them from each env's task
    instruction."""

    objects: list[str] = field(default_factory=lambda: ["target"])
    """Which of the simulator task's objects the masks cover, by role (``source='simulator'`` or ``'sham'``):
    ``[target]`` (default: the objects the task is about, e.g. TransferCube's cube, Insertion's peg and
    socket), ``[distractor]`` (the two-cube tasks' other cube), or ``[target, distractor]``."""

    box_threshold: float = 0.35
    """Grounding-DINO box confidence (its highest token probability) below which a box is discarded."""

    text_threshold: float = 0.25
    """Token probability a phrase needs in a box for the box to be named by that phrase."""

    mask_type: MaskType = "box"
    """``box``: each object's filled bounding box (the paper's choice); ``segmentation``: the object's pixel
    mask. Both are grown by ``sdn.mask_pad_px``."""

    on_missing_object: OnMissingObject = "smoothness_only"
    """What to do when a phrase is found in none of an env's cameras (logged once per episode, counted in
    the step's diagnostics, detection retried at the next replanning step): ``smoothness_only`` (default, so
    one missed detection does not abort a long evaluation) writes all-zero masks for that env and sets its
    entry of ``observation.sdn_masks_missing`` so the policy skips SDN's grounding stage for that step;
    ``error`` raises."""

    redetect_every: int | None = None
    """Run the detector again every this many replanning steps and restart tracking from its boxes;
    ``None`` detects once per episode (and again only after a miss)."""

    replan_every: int | None = None
    """Preprocessor calls between two fresh masks. ``None``: the policy's ``n_action_steps``, because
    ``select_action`` (lerobot-eval, sync lerobot-rollout) replans when its action queue runs dry, every
    ``n_action_steps`` calls after a reset; 1 when the policy has RTC enabled, because RTC asks for a chunk on
    every call. Calls in between reuse the last masks. Set 1 where every observation yields a chunk (the async
    policy server) or where the policy's queue is shorter than ``n_action_steps``."""

    device: str | None = None
    """Device of the detector and tracker, e.g. ``cuda``; ``None`` means the policy's device."""

    bf16_autocast: bool = False
    """Run the detector and tracker under bfloat16 autocast (faster on GPUs and AMX CPUs)."""

    debug_dir: str | None = None
    """Folder for masked views: a PNG per camera and env at every fresh mask, and an mp4 per episode; ``None``
    writes nothing."""

    def __post_init__(self) -> None:
        def fail(name: str, problem: str, fix: str) -> None:
            raise SDNConfigError(f"sdn.masking.{name}", problem, fix)

        check_field_values(self, "sdn.masking.")

        choices = (("source", SOURCES), ("mask_type", MASK_TYPES), ("on_missing_object", ON_MISSING_OBJECT))
        for name, allowed in choices:
            value = getattr(self, name)
            if value not in allowed:
                fail(name, f"{value!r} is not one of {allowed}",
                     f"set --policy.sdn.masking.{name} to one of them")
        if self.source == "grounded_sam2":
            for name in ("detector", "tracker"):
                if not getattr(self, name).strip():
                    fail(name, "needs a hub id or a local folder when source='grounded_sam2'",
                         f"name a checkpoint with --policy.sdn.masking.{name}, or choose "
                         "--policy.sdn.masking.source=simulator|observation")
        if any(not isinstance(p, str) or not p.strip() for p in self.phrases):
            fail("phrases", f"every phrase must be a non-empty string, got {self.phrases!r}",
                 "drop the empty phrases")
        if any("." in p for p in self.phrases):
            fail("phrases", f"phrases may not contain '.', which separates phrases in the detector prompt: "
                 f"{self.phrases!r}", "give each object as its own phrase")
        unknown = [name for name in self.objects if name not in OBJECT_ROLES]
        if unknown or not self.objects or len(set(self.objects)) != len(self.objects):
            fail("objects", f"{self.objects!r} must name each of {OBJECT_ROLES} at most once, and at least "
                 "one", "set e.g. --policy.sdn.masking.objects=[target], [distractor] or "
                 "[target,distractor]")
        if self.objects != ["target"] and self.source not in SIMULATOR_SOURCES:
            fail("objects", f"{self.objects!r} selects simulator objects, but source={self.source!r}",
                 "use --policy.sdn.masking.source=simulator (or sham), or name objects with "
                 "--policy.sdn.masking.phrases")
        for name in ("box_threshold", "text_threshold"):
            value = getattr(self, name)
            if not 0.0 <= value <= 1.0:
                fail(name, f"must be in [0, 1], got {value}", f"set --policy.sdn.masking.{name} in [0, 1]")
        for name in ("redetect_every", "replan_every"):
            value = getattr(self, name)
            if value is not None and value < 1:
                fail(name, f"must be a positive number of steps or None, got {value}",
                     f"set --policy.sdn.masking.{name} to 1 or more, or leave it out")
        if self.device is not None and not self.device.strip():
            fail("device", "must be a torch device name such as 'cpu' or 'cuda', or None",
                 "name a device or leave --policy.sdn.masking.device out")
        if self.source != "grounded_sam2":
            refuse_unused(self, "sdn.masking.", GROUNDED_SAM2_SETTINGS, "sdn.masking.source=grounded_sam2",
                          f"source={self.source!r}")
        if self.source == "observation":
            refuse_unused(self, "sdn.masking.", MASKING_STEP_SETTINGS,
                          "sdn.masking.source=grounded_sam2|simulator",
                          "source='observation' (the caller's masks, no masking step)")
