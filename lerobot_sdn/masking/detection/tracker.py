"""SAM2 video tracking (transformers) in streaming mode: one session per camera and env, fed frame by frame.

A streaming ``Sam2VideoInferenceSession`` keeps every frame and every per-frame output it was given, which
over a long episode grows without bound (about 12 MB per 1024x1024 frame and 6 MB per object and frame).
After every frame the session is pruned to what SAM2 reads back: the conditioning (prompt) outputs, the
outputs of the last ``max(num_maskmem, max_object_pointers_in_encoder)`` frames, and the current frame.
Because frames are dropped, every call passes ``frame_idx`` explicitly (SAM2's default is the number of
stored frames).
"""

from __future__ import annotations

from contextlib import nullcontext
from typing import Any, Protocol

import torch
from torch import Tensor


class Track(Protocol):
    """The objects of one camera stream, followed from frame to frame."""

    def update(self, frame: Tensor) -> Tensor:
        """Masks ``(K, H, W)`` bool of the tracked objects in the next ``frame`` (uint8 ``(H, W, 3)``)."""
        ...


class ObjectTracker(Protocol):
    """Starts tracks from boxes."""

    def start(self, frame: Tensor, boxes: Tensor) -> tuple[Track, Tensor]:
        """A track of the ``boxes (K, 4)`` (xyxy pixels) in ``frame`` and the objects' masks ``(K, H, W)``."""
        ...


class Sam2Tracker:
    """``Sam2VideoModel`` + ``Sam2VideoProcessor`` from a hub id or a local folder, shared by all tracks."""

    def __init__(self, checkpoint: str, device: str, bf16_autocast: bool = False) -> None:
        from transformers import Sam2VideoModel, Sam2VideoProcessor

        self.device = torch.device(device)
        self.bf16_autocast = bf16_autocast
        self.processor = Sam2VideoProcessor.from_pretrained(checkpoint)
        self.model = Sam2VideoModel.from_pretrained(checkpoint).to(self.device).eval()
        config = self.model.config
        self.memory_window = max(config.num_maskmem, config.max_object_pointers_in_encoder)
        """Past frames whose outputs SAM2 reads back: mask memories and object pointers."""

    def autocast(self):
        if not self.bf16_autocast:
            return nullcontext()
        return torch.autocast(self.device.type, dtype=torch.bfloat16)

    def start(self, frame: Tensor, boxes: Tensor) -> tuple[Sam2Track, Tensor]:
        if boxes.ndim != 2 or boxes.shape[-1] != 4 or boxes.shape[0] == 0:
            raise ValueError(f"expected (K >= 1, 4) boxes, got {tuple(boxes.shape)}")
        track = Sam2Track(self, num_objects=boxes.shape[0])
        return track, track.prompt(frame, boxes)


class Sam2Track:
    """One streaming SAM2 session with bounded memory."""

    def __init__(self, tracker: Sam2Tracker, num_objects: int) -> None:
        self.tracker = tracker
        self.num_objects = num_objects
        self.object_ids = list(range(1, num_objects + 1))
        self.session = tracker.processor.init_video_session(
            inference_device=tracker.device, processing_device="cpu", dtype=torch.float32
        )
        self.next_frame = 0

    @property
    def stored_frames(self) -> int:
        """Frames held by the session (bounded: the current one)."""
        return len(self.session.processed_frames or {})

    @property
    def stored_outputs(self) -> int:
        """Per-frame outputs held by the session, summed over objects (bounded by the memory window)."""
        return sum(
            len(d["cond_frame_outputs"]) + len(d["non_cond_frame_outputs"])
            for d in self.session.output_dict_per_obj.values()
        )

    def prompt(self, frame: Tensor, boxes: Tensor) -> Tensor:
        """Masks of the ``boxes`` on the first frame of the session."""
        # A copy: the processor consumes the id list it is given.
        height, width = int(frame.shape[0]), int(frame.shape[1])
        self.tracker.processor.add_inputs_to_inference_session(
            self.session,
            frame_idx=self.next_frame,
            obj_ids=list(self.object_ids),
            input_boxes=[[[float(v) for v in box] for box in boxes.tolist()]],
            original_size=(height, width),
        )
        return self.update(frame)

    @torch.inference_mode()
    def update(self, frame: Tensor) -> Tensor:
        if frame.dtype != torch.uint8 or frame.ndim != 3 or frame.shape[-1] != 3:
            raise ValueError(f"expected a uint8 RGB (H, W, 3) frame, got {frame.dtype} {tuple(frame.shape)}")
        processor = self.tracker.processor
        inputs = processor(images=frame.numpy(), return_tensors="pt")
        frame_idx = self.next_frame
        with self.tracker.autocast():
            output = self.tracker.model(
                inference_session=self.session, frame=inputs["pixel_values"][0], frame_idx=frame_idx
            )
        masks = processor.post_process_masks(
            [output.pred_masks.float()], original_sizes=inputs["original_sizes"]
        )[0]
        order = [output.object_ids.index(obj_id) for obj_id in self.object_ids]
        self.next_frame += 1
        self._prune(frame_idx)
        return masks[order, 0].bool().cpu()

    def _prune(self, frame_idx: int) -> None:
        oldest_kept = frame_idx - self.tracker.memory_window + 1
        session: Any = self.session
        for obj_idx, outputs in session.output_dict_per_obj.items():
            non_cond = outputs["non_cond_frame_outputs"]
            for old in [t for t in non_cond if t < oldest_kept]:
                del non_cond[old]
            # High-resolution masks only feed the memory encoder of the frame that produced them.
            for stored in (*outputs["cond_frame_outputs"].values(), *non_cond.values()):
                stored.pop("high_res_masks", None)
            tracked = session.frames_tracked_per_obj[obj_idx]
            for old in [t for t in tracked if t < oldest_kept]:
                del tracked[old]
        for old in [t for t in session.processed_frames if t != frame_idx]:
            del session.processed_frames[old]
