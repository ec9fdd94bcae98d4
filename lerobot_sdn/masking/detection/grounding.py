"""Pure helpers that turn Grounding-DINO outputs into one box per requested phrase.

Boxes are named from the token probabilities of each phrase's own tokens, not from the processor's decoded
``text_labels``, which can merge neighbouring phrases or drop words.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass

import torch
from torch import Tensor

from lerobot_sdn.masking.geometry import clip_boxes, cxcywh_to_xyxy


@dataclass
class PhraseBoxes:
    """The best box of each requested phrase in one image."""

    boxes: Tensor
    """(K, 4) float xyxy pixel boxes, clipped to the image; zero where not found."""

    scores: Tensor
    """(K,) the phrase's token probability in its box; zero where not found."""

    found: Tensor
    """(K,) bool."""


def detector_prompt(phrases: Sequence[str]) -> str:
    """Grounding-DINO's prompt for ``phrases``: lower case, each phrase closed by a full stop."""
    if not phrases:
        raise ValueError("no phrases to detect")
    return " ".join(f"{phrase.strip().lower()}." for phrase in phrases)


def phrase_token_spans(input_ids: Sequence[int], phrase_ids: Sequence[Sequence[int]]) -> list[slice]:
    """Positions of each phrase's tokens in the prompt's ``input_ids``, searched in order.

    Raises ValueError when a phrase's tokens are not found, which means the tokenizer split the prompt in
    another way than the phrases alone (the boxes could then not be named reliably).
    """
    ids = list(input_ids)
    spans: list[slice] = []
    cursor = 0
    for tokens in phrase_ids:
        tokens = list(tokens)
        if not tokens:
            raise ValueError("a phrase tokenised to no tokens")
        for start in range(cursor, len(ids) - len(tokens) + 1):
            if ids[start : start + len(tokens)] == tokens:
                spans.append(slice(start, start + len(tokens)))
                cursor = start + len(tokens)
                break
        else:
            raise ValueError(
                f"phrase tokens {tokens} not found in the prompt tokens {ids} after position {cursor}"
            )
    return spans


def assign_phrase_boxes(
    logits: Tensor,
    pred_boxes: Tensor,
    spans: Sequence[slice],
    image_size: tuple[int, int],
    box_threshold: float,
    text_threshold: float,
) -> PhraseBoxes:
    """The best box of every phrase in one image.

    ``logits (Q, T)`` are Grounding-DINO's per-query token logits, ``pred_boxes (Q, 4)`` its normalised
    centre-size boxes, ``image_size`` is ``(height, width)``. A query is a candidate for phrase k when its box
    confidence (highest token probability, Grounding-DINO's own box score) reaches ``box_threshold``, phrase
    k's tokens reach ``text_threshold`` in it, and k is the phrase its tokens favour most. Each phrase keeps
    its highest-scoring candidate; with one box per phrase, non-maximum suppression would keep exactly that
    box, so none is run.
    """
    if logits.ndim != 2 or pred_boxes.shape != (logits.shape[0], 4):
        raise ValueError(
            f"logits {tuple(logits.shape)} and pred_boxes {tuple(pred_boxes.shape)} do not match"
        )
    probs = logits.float().sigmoid()
    phrase_scores = torch.stack([probs[:, span].amax(dim=-1) for span in spans], dim=1)  # (Q, K)
    box_scores = probs.amax(dim=-1)  # (Q,)
    favoured = phrase_scores.argmax(dim=1)  # (Q,)
    phrase_index = torch.arange(len(spans), device=logits.device)
    candidate = (
        (favoured[:, None] == phrase_index[None, :])
        & (box_scores[:, None] >= box_threshold)
        & (phrase_scores >= text_threshold)
    )
    masked = torch.where(candidate, phrase_scores, torch.full_like(phrase_scores, -1.0))
    best_score, best_query = masked.max(dim=0)  # (K,)
    found = best_score >= 0
    height, width = image_size
    scale = torch.tensor([width, height, width, height], dtype=torch.float32, device=logits.device)
    boxes = clip_boxes(cxcywh_to_xyxy(pred_boxes[best_query].float()) * scale, height, width)
    return PhraseBoxes(
        boxes=torch.where(found[:, None], boxes, torch.zeros_like(boxes)),
        scores=torch.where(found, best_score, torch.zeros_like(best_score)),
        found=found,
    )
