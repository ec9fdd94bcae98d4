"""SAM2 streaming on a tiny random checkpoint: masks per object, bounded session memory."""

import pytest
import torch

from lerobot_sdn.masking.detection.tracker import Sam2Tracker


@pytest.fixture(scope="module")
def tracker(masking_models):
    return Sam2Tracker(str(masking_models.tracker), "cpu")


def _frame(seed, height=32, width=40):
    return torch.randint(
        0, 256, (height, width, 3), dtype=torch.uint8, generator=torch.Generator().manual_seed(seed)
    )


def test_masks_per_object_at_image_resolution(tracker):
    track, masks = tracker.start(_frame(0), torch.tensor([[2.0, 3.0, 20.0, 25.0], [10.0, 0.0, 40.0, 32.0]]))
    assert masks.shape == (2, 32, 40) and masks.dtype == torch.bool
    update = track.update(_frame(1))
    assert update.shape == (2, 32, 40) and update.dtype == torch.bool
    with pytest.raises(ValueError):
        track.update(_frame(2).float())
    with pytest.raises(ValueError):
        tracker.start(_frame(0), torch.zeros(0, 4))


def test_memory_stays_bounded_over_200_frames(tracker):
    track, _ = tracker.start(_frame(0), torch.tensor([[2.0, 3.0, 20.0, 25.0], [10.0, 0.0, 40.0, 32.0]]))
    window = tracker.memory_window
    assert window == max(
        tracker.model.config.num_maskmem, tracker.model.config.max_object_pointers_in_encoder
    )
    for t in range(1, 200):
        track.update(_frame(t % 7))
        assert track.stored_frames == 1
        # Per object: the prompt frame plus at most `window` recent frames.
        assert track.stored_outputs <= 2 * (1 + window)
    session = track.session
    assert track.next_frame == 200
    assert max(session.processed_frames) == 199
    for obj_idx, outputs in session.output_dict_per_obj.items():
        assert list(outputs["cond_frame_outputs"]) == [0]
        assert sorted(outputs["non_cond_frame_outputs"]) == list(range(200 - window, 200))
        assert all("high_res_masks" not in out for out in outputs["non_cond_frame_outputs"].values())
        assert len(session.frames_tracked_per_obj[obj_idx]) <= window


def test_bf16_autocast_tracks(masking_models):
    tracker = Sam2Tracker(str(masking_models.tracker), "cpu", bf16_autocast=True)
    track, masks = tracker.start(_frame(0), torch.tensor([[2.0, 3.0, 20.0, 25.0]]))
    for t in range(1, 4):
        masks = track.update(_frame(t))
    assert masks.shape == (1, 32, 40) and masks.dtype == torch.bool
