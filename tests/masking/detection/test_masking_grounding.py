"""Naming Grounding-DINO boxes by each phrase's own tokens, on hand-made logits."""

import pytest
import torch

from lerobot_sdn.masking.detection.grounding import assign_phrase_boxes, detector_prompt, phrase_token_spans

# Prompt "[CLS] red cube . plate . [SEP]" -> phrase spans 1:3 and 4:5.
INPUT_IDS = [101, 7, 8, 1012, 9, 1012, 102]
SPANS = [slice(1, 3), slice(4, 5)]


def _logits(probabilities):
    """(Q, T) logits whose sigmoid is ``probabilities`` (0 -> very negative)."""
    p = torch.tensor(probabilities).clamp(1e-6, 1 - 1e-6)
    return torch.log(p / (1 - p))


def test_prompt_and_spans():
    assert detector_prompt(["Red cube", "plate"]) == "red cube. plate."
    assert phrase_token_spans(INPUT_IDS, [[7, 8], [9]]) == SPANS
    with pytest.raises(ValueError, match="not found"):
        phrase_token_spans(INPUT_IDS, [[9], [7, 8]])  # searched in order
    with pytest.raises(ValueError):
        detector_prompt([])


def test_best_box_per_phrase_from_its_own_tokens():
    # Query 0: strong on "cube" only; query 1: "plate"; query 2: stronger on "plate" than query 1.
    probs = [[0, 0.1, 0.9, 0, 0.2, 0, 0], [0, 0.0, 0.1, 0, 0.6, 0, 0], [0, 0.0, 0.0, 0, 0.8, 0, 0]]
    boxes = torch.tensor([[0.5, 0.5, 0.5, 0.5], [0.25, 0.25, 0.1, 0.1], [0.75, 0.5, 0.2, 0.4]])
    result = assign_phrase_boxes(_logits(probs), boxes, SPANS, (100, 200), 0.35, 0.25)
    assert result.found.tolist() == [True, True]
    assert result.scores.tolist() == pytest.approx([0.9, 0.8], abs=1e-4)
    # cxcywh normalised -> xyxy pixels: query 0 and query 2.
    torch.testing.assert_close(
        result.boxes, torch.tensor([[50.0, 25.0, 150.0, 75.0], [130.0, 30.0, 170.0, 70.0]])
    )


def test_thresholds_and_clipping():
    probs = [
        [0, 0.3, 0.3, 0, 0.0, 0, 0],  # box confidence 0.3 < box_threshold
        [0, 0.0, 0.0, 0, 0.5, 0, 0.9],
    ]  # box ok (0.9 on [SEP]), phrase "plate" 0.5
    boxes = torch.tensor([[0.5, 0.5, 0.2, 0.2], [0.95, 0.1, 0.3, 0.4]])
    result = assign_phrase_boxes(_logits(probs), boxes, SPANS, (100, 100), 0.35, 0.25)
    assert result.found.tolist() == [False, True]
    assert result.boxes[0].tolist() == [0.0, 0.0, 0.0, 0.0]
    assert result.boxes[1].tolist() == pytest.approx([80.0, 0.0, 100.0, 30.0])  # clipped at x=100 and y=0
    strict = assign_phrase_boxes(_logits(probs), boxes, SPANS, (100, 100), 0.35, 0.6)
    assert strict.found.tolist() == [False, False]


def test_a_box_names_one_phrase():
    # The only confident query favours "cube": "plate" stays unfound although its tokens pass text_threshold.
    probs = [[0, 0.9, 0.0, 0, 0.5, 0, 0]]
    result = assign_phrase_boxes(
        _logits(probs), torch.tensor([[0.5, 0.5, 0.2, 0.2]]), SPANS, (10, 10), 0.35, 0.25
    )
    assert result.found.tolist() == [True, False]
