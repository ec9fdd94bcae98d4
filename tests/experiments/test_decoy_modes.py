"""Decoy-experiment mode classification: by hand, and on the expert's own grounded and decoy demonstrations."""

import numpy as np
import pytest

from lerobot_sdn.envs.scripted_expert import decoy_target, joint_trajectory, object_poses
from lerobot_sdn.experiments.decoy import StepModes, aim_points, distance_to_region, grounded, summarize


def test_distance_to_the_region_by_hand():
    region = ((0.0, 0.2), (0.7, 0.8))
    points = np.array([[0.1, 0.75], [0.1, 0.5], [0.5, 0.9], [-0.3, 0.75]])
    np.testing.assert_allclose(distance_to_region(points, region), [0.0, 0.2, np.hypot(0.3, 0.1), 0.3])


@pytest.mark.parametrize("seed", [3, 8])
def test_expert_chunks_are_classified_by_what_they_aim_at(seed):
    """Every 64-step chunk of the approach, from the grounded expert and from its decoy twin."""
    cube_xy = object_poses("transfer_cube", seed)[:2]
    real = joint_trajectory("transfer_cube", seed)
    decoy = joint_trajectory("transfer_cube", seed, plan_poses=decoy_target(seed))
    starts = range(0, 150, 32)
    for actions, expected in ((real, True), (decoy, False)):
        chunks = np.stack([actions[t : t + 64] for t in starts])
        assert grounded(aim_points(chunks), cube_xy).tolist() == [expected] * len(starts)
    # the lowest point of the chunk that holds the grasp is the grasp point itself
    grasp = aim_points(real[128:192])
    np.testing.assert_allclose(grasp, object_poses("transfer_cube", seed)[:3] + [0, 0, -0.015], atol=0.01)


def test_summary_weighs_episodes_equally_and_ignores_steps_after_the_approach():
    steps = [
        StepModes(0, 0, np.array([True, False, False, False]), chosen=0),  # all 0.25, picked 1
        StepModes(0, 32, np.array([True, True, False, False]), chosen=2),  # all 0.5, picked 0
        StepModes(0, 200, np.array([True, True, True, True]), chosen=0),  # after the approach: left out
        StepModes(1, 0, np.array([False, False, False, True]), chosen=3),  # all 0.25, picked 1
    ]
    summary = summarize(steps)
    assert summary["episodes"] == 2 and summary["steps"] == 3 and summary["candidates"] == 12
    assert summary["share_all_steps"] == pytest.approx(1 / 3)
    assert summary["share_picked_steps"] == pytest.approx(2 / 3)
    assert summary["share_all_episodes"] == pytest.approx((0.375 + 0.25) / 2)
    assert summary["share_picked_episodes"] == pytest.approx((0.5 + 1.0) / 2)
    diffs = np.array([0.5 - 0.375, 1.0 - 0.25])
    assert summary["picked_minus_all"] == pytest.approx(diffs.mean())
    half = 1.96 * diffs.std(ddof=1) / np.sqrt(2)
    assert summary["picked_minus_all_ci95"] == pytest.approx((diffs.mean() - half, diffs.mean() + half))
