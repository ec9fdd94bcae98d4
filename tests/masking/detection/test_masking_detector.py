"""The real Grounding-DINO code path on a tiny random checkpoint: plumbing and geometry, not quality."""

import math

import torch

from lerobot_sdn.masking.detection.detector import GroundingDinoDetector


def test_detects_batched_over_cameras_with_clipped_boxes(masking_models):
    detector = GroundingDinoDetector(
        str(masking_models.detector), "cpu", box_threshold=0.0, text_threshold=0.0
    )
    generator = torch.Generator().manual_seed(0)
    images = [
        torch.randint(0, 256, (48, 64, 3), dtype=torch.uint8, generator=generator),
        torch.randint(0, 256, (40, 40, 3), dtype=torch.uint8, generator=generator),
    ]
    results = detector.detect(images, [["carrot", "plate"], ["red peg", "socket", "box"]])
    assert [r.boxes.shape for r in results] == [(2, 4), (3, 4)]
    for result, image in zip(results, images, strict=True):
        height, width = image.shape[:2]
        assert result.found.all()  # zero thresholds: every phrase gets its best box
        assert (result.boxes[:, 0] >= 0).all() and (result.boxes[:, 2] <= width).all()
        assert (result.boxes[:, 1] >= 0).all() and (result.boxes[:, 3] <= height).all()
        assert (result.boxes[:, 2] >= result.boxes[:, 0]).all() and (
            result.boxes[:, 3] >= result.boxes[:, 1]
        ).all()


def test_unreachable_threshold_finds_nothing(masking_models):
    # Scores are probabilities and reaching a threshold counts, so a saturated sigmoid reaches 1.0: only a
    # threshold above 1 is out of reach for every box.
    above_one = math.nextafter(1.0, 2.0)
    detector = GroundingDinoDetector(
        str(masking_models.detector), "cpu", box_threshold=above_one, text_threshold=above_one
    )
    result = detector.detect([torch.zeros(32, 32, 3, dtype=torch.uint8)], [["carrot"]])[0]
    assert not result.found.any() and result.boxes.abs().sum() == 0


def test_bf16_autocast_runs(masking_models):
    detector = GroundingDinoDetector(str(masking_models.detector), "cpu", 0.0, 0.0, bf16_autocast=True)
    result = detector.detect([torch.zeros(32, 32, 3, dtype=torch.uint8)], [["plate"]])[0]
    assert result.boxes.dtype == torch.float32 and torch.isfinite(result.boxes).all()
