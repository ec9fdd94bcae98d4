"""Sham masks: the real mask's shape and area, moved the shortest way off every object and the robot."""

from __future__ import annotations

import itertools

import pytest
import torch
from lerobot.envs.utils import preprocess_observation
from lerobot.processor import TransitionKey

from lerobot_sdn.masking import MaskingConfig, ObjectMaskingStep
from lerobot_sdn.masking.geometry import dilate
from lerobot_sdn.masking.simulator.labels import AlohaFastSdnEnv
from lerobot_sdn.masking.simulator.sham import sham_offset, translated


def test_sham_offset_by_hand():
    # a 2x2 mask inside a 4x4 forbidden block: four moves of length 3 fit, (0, -3) wins the ties
    mask = torch.zeros(10, 10, dtype=torch.bool)
    mask[4:6, 4:6] = True
    forbidden = torch.zeros(10, 10, dtype=torch.bool)
    forbidden[3:7, 3:7] = True
    assert sham_offset(mask, forbidden) == (0, -3)
    forbidden[:, :3] = True  # the left is closed now: (0, 3) is next in the tie order
    assert sham_offset(mask, forbidden) == (0, 3)
    assert sham_offset(mask, torch.ones(10, 10, dtype=torch.bool)) is None


def brute_force_offset(mask, forbidden):
    """Reference: every translation, in the documented order, checked pixel by pixel."""
    height, width = mask.shape
    rows, cols = mask.nonzero(as_tuple=True)
    order = sorted(itertools.product(range(-height, height), range(-width, width)),
                   key=lambda d: (d[0] ** 2 + d[1] ** 2, abs(d[0]), d[0] > 0, d[1] > 0))
    for dy, dx in order:
        r, c = rows + dy, cols + dx
        if r.min() >= 0 and c.min() >= 0 and r.max() < height and c.max() < width and not forbidden[r, c].any():
            return dy, dx
    return None


@pytest.mark.parametrize("seed", range(6))
def test_sham_offset_matches_a_brute_force_search(seed):
    g = torch.Generator().manual_seed(seed)
    mask = torch.zeros(9, 11, dtype=torch.bool)
    y, x = torch.randint(0, 6, (1,), generator=g).item(), torch.randint(0, 8, (1,), generator=g).item()
    mask[y : y + 3, x : x + 3] = torch.rand(3, 3, generator=g) > 0.3
    mask[y + 1, x + 1] = True
    forbidden = (torch.rand(9, 11, generator=g) > 0.75) | dilate(mask, 1)
    expected = brute_force_offset(mask, forbidden)
    assert sham_offset(mask, forbidden) == expected
    if expected is not None:
        moved = translated(mask, expected)
        assert moved.sum() == mask.sum() and not (moved & forbidden).any()


def test_sham_on_the_simulator_hides_the_cube_mask_area_off_every_object():
    config = AlohaFastSdnEnv(task="AlohaTransferCube-v0", episode_length=5, observation_height=120,
                             observation_width=160)
    vector = config.create_envs(n_envs=1)[config.type][0]
    try:
        observation, _ = vector.reset(seed=0)
    finally:
        vector.close()
    batch = preprocess_observation(observation)
    labels = batch["observation.sdn_segmentation.top"][0, 0]
    transition = {TransitionKey.OBSERVATION: batch, TransitionKey.COMPLEMENTARY_DATA: {"task": ["cube"]}}
    masks = {}
    for source in ("simulator", "sham"):
        step = ObjectMaskingStep(masking=MaskingConfig(source=source), mask_pad_px=3, replan_every=1)
        masks[source] = step(dict(transition))[TransitionKey.OBSERVATION]["observation.sdn_masks.top"][0, 0].bool()
    real, sham = masks["simulator"], masks["sham"]
    assert real.sum() > 20 and sham.sum() == real.sum()
    touched = dilate((labels > 0), 3)  # the cube and the robot, grown by the padding
    assert not (sham & touched).any() and not (sham & real).any()
    rows, cols = real.nonzero(as_tuple=True)
    moved_rows, moved_cols = sham.nonzero(as_tuple=True)
    offset = (int(moved_rows.min() - rows.min()), int(moved_cols.min() - cols.min()))
    assert torch.equal(translated(real, offset), sham)  # the same shape, translated
