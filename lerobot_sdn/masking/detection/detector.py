"""Grounding-DINO (transformers) as a phrase detector, batched over all images of a replanning step."""

from __future__ import annotations

from collections.abc import Sequence
from contextlib import nullcontext
from typing import Protocol

import torch
from torch import Tensor

from lerobot_sdn.masking.detection.grounding import (
    PhraseBoxes,
    assign_phrase_boxes,
    detector_prompt,
    phrase_token_spans,
)


class PhraseDetector(Protocol):
    """Finds the best box of each phrase in each image."""

    def detect(self, images: Sequence[Tensor], phrases: Sequence[Sequence[str]]) -> list[PhraseBoxes]:
        """``images``: uint8 RGB ``(H, W, 3)``; ``phrases[i]``: what to look for in ``images[i]``."""
        ...


class GroundingDinoDetector:
    """``AutoModelForZeroShotObjectDetection`` + ``AutoProcessor`` from a hub id or a local folder."""

    def __init__(
        self,
        checkpoint: str,
        device: str,
        box_threshold: float,
        text_threshold: float,
        bf16_autocast: bool = False,
    ) -> None:
        from transformers import AutoModelForZeroShotObjectDetection, AutoProcessor

        self.device = torch.device(device)
        self.box_threshold = box_threshold
        self.text_threshold = text_threshold
        self.bf16_autocast = bf16_autocast
        self.processor = AutoProcessor.from_pretrained(checkpoint)
        self.model = AutoModelForZeroShotObjectDetection.from_pretrained(checkpoint).to(self.device).eval()

    def _autocast(self):
        if not self.bf16_autocast:
            return nullcontext()
        return torch.autocast(self.device.type, dtype=torch.bfloat16)

    @torch.inference_mode()
    def detect(self, images: Sequence[Tensor], phrases: Sequence[Sequence[str]]) -> list[PhraseBoxes]:
        if len(images) != len(phrases):
            raise ValueError(f"{len(images)} images but {len(phrases)} phrase lists")
        if not images:
            return []
        for image in images:
            if image.dtype != torch.uint8 or image.ndim != 3 or image.shape[-1] != 3:
                raise ValueError(
                    f"expected uint8 RGB (H, W, 3) images, got {image.dtype} {tuple(image.shape)}"
                )
        prompts = [detector_prompt(p) for p in phrases]
        inputs = self.processor(
            images=[image.numpy() for image in images], text=prompts, return_tensors="pt", padding="longest"
        ).to(self.device)
        with self._autocast():
            outputs = self.model(**inputs)
        tokenizer = self.processor.tokenizer
        results = []
        for i, (image, image_phrases) in enumerate(zip(images, phrases, strict=True)):
            phrase_ids = [
                tokenizer(p.strip().lower(), add_special_tokens=False)["input_ids"] for p in image_phrases
            ]
            spans = phrase_token_spans(inputs["input_ids"][i].tolist(), phrase_ids)
            results.append(
                assign_phrase_boxes(
                    outputs.logits[i].float(),
                    outputs.pred_boxes[i].float(),
                    spans,
                    (int(image.shape[0]), int(image.shape[1])),
                    self.box_threshold,
                    self.text_threshold,
                )
            )
        return [PhraseBoxes(r.boxes.cpu(), r.scores.cpu(), r.found.cpu()) for r in results]
