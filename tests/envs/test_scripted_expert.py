"""Scripted gym-aloha expert: waypoint maths by hand, and success judged in the official joint-space env."""

import numpy as np
import pytest

from gym_aloha.tasks.sim import BOX_POSE

from lerobot_sdn.envs.aloha_fast import FastAlohaEnv, make_joint_env
from lerobot_sdn.envs.kinematics import RIGHT_GRASP_POINT_IN_LINK, RIGHT_GRIPPER_LINK, right_grasp_points
from lerobot_sdn.envs.scripted_expert import (
    DECOY_REGION,
    EPISODE_STEPS,
    Waypoint,
    decoy_target,
    expert_succeeds,
    joint_trajectory,
    plan,
    object_poses,
    pose_at,
    replay_rewards,
    rotated,
)


def test_pose_at_interpolates_linearly_and_holds_the_ends():
    waypoints = [Waypoint(10, (0.0, 0.0, 0.0), (1.0, 0.0, 0.0, 0.0), 0.0),
                 Waypoint(20, (1.0, 2.0, 0.0), (1.0, 0.0, 0.0, 0.0), 1.0)]
    xyz, quat, gripper = pose_at(waypoints, 15)
    np.testing.assert_allclose(xyz, [0.5, 1.0, 0.0])
    np.testing.assert_allclose(quat, [1, 0, 0, 0])
    assert gripper == 0.5
    assert pose_at(waypoints, 0)[2] == 0.0 and pose_at(waypoints, 99)[2] == 1.0
    np.testing.assert_allclose(pose_at(waypoints, 99)[0], [1.0, 2.0, 0.0])


def test_pose_at_returns_unit_quaternions_between_different_orientations():
    waypoints = [Waypoint(0, (0, 0, 0), (1.0, 0.0, 0.0, 0.0), 0.0), Waypoint(2, (0, 0, 0), (0.0, 1.0, 0.0, 0.0), 0.0)]
    np.testing.assert_allclose(pose_at(waypoints, 1)[1], [2**-0.5, 2**-0.5, 0, 0])


def test_rotated_composes_in_the_rotated_frame():
    np.testing.assert_allclose(rotated(np.array([1.0, 0, 0, 0]), (1, 0, 0), 90), [2**-0.5, 2**-0.5, 0, 0], atol=1e-12)
    # 90 deg about x, then 90 deg about the new y (= world z): (w, x, y, z) = (1, 1, 1, 1) / 2
    first = np.array(rotated(np.array([1.0, 0, 0, 0]), (1, 0, 0), 90))
    np.testing.assert_allclose(rotated(first, (0, 1, 0), 90), [0.5, 0.5, 0.5, 0.5], atol=1e-12)


@pytest.mark.parametrize("task", ["transfer_cube", "insertion"])
def test_joint_trajectory_follows_the_plan(task):
    actions = joint_trajectory(task, seed=3)
    assert actions.shape == (EPISODE_STEPS, 14)
    waypoints = plan(task, object_poses(task, 3))
    for step in (0, 150, 399):
        assert actions[step, 6] == pose_at(waypoints["left"], step)[2]
        assert actions[step, 13] == pose_at(waypoints["right"], step)[2]


@pytest.mark.parametrize("task", ["transfer_cube", "insertion"])
@pytest.mark.parametrize("seed", [0, 1])
def test_expert_succeeds_in_the_joint_env(task, seed):
    assert expert_succeeds(task, seed)


def test_replay_without_rendering_matches_the_gym_env():
    actions = joint_trajectory("transfer_cube", seed=5)
    env = FastAlohaEnv(task="transfer_cube", obs_type="pixels_agent_pos", observation_height=24, observation_width=32)
    env.reset(seed=5)
    gym_rewards = [env.step(action)[1] for action in actions]
    np.testing.assert_array_equal(replay_rewards("transfer_cube", 5, actions), gym_rewards)
    assert max(gym_rewards) == 4


def test_unknown_task_is_rejected():
    with pytest.raises(ValueError, match="unknown task"):
        joint_trajectory("push_t", seed=0)


def test_decoy_targets_are_independent_of_the_cube_pose():
    seeds = range(600)
    decoys = np.array([decoy_target(seed)[:2] for seed in seeds])
    cubes = np.array([object_poses("transfer_cube", seed)[:2] for seed in seeds])
    (x_low, x_high), (y_low, y_high) = DECOY_REGION
    assert (decoys[:, 0] >= x_low).all() and (decoys[:, 0] <= x_high).all()
    assert (decoys[:, 1] >= y_low).all() and (decoys[:, 1] <= y_high).all()
    assert (decoys[:, 1] - cubes[:, 1] >= 0.1).all()  # never where a cube can be
    # |r| of independent samples of 600 has a standard error of ~0.041: every pairing stays near zero
    correlations = np.corrcoef(np.concatenate([decoys, cubes], axis=1).T)[:2, 2:]
    assert np.abs(correlations).max() < 0.13, correlations
    # and the decoy's region is covered evenly: quartiles near the uniform's
    np.testing.assert_allclose(np.quantile(decoys[:, 0], [0.25, 0.75]), [0.05, 0.15], atol=0.015)
    np.testing.assert_allclose(np.quantile(decoys[:, 1], [0.25, 0.75]), [0.725, 0.775], atol=0.008)


GRASP_STEP = 170  # the plan has closed the right gripper at its grasp point (steps 130-170)


@pytest.mark.parametrize("seed", [2, 7])
def test_grasp_point_of_the_actions_is_where_the_expert_grasps(seed):
    """Forward kinematics of the expert's actions at the end of its grasp, against the planned grasp point
    (the cube's centre 1.5 cm down) and against the simulated gripper after replaying the actions."""
    actions = joint_trajectory("transfer_cube", seed)
    planned = object_poses("transfer_cube", seed)[:3] + [0, 0, -0.015]
    np.testing.assert_allclose(right_grasp_points(actions[GRASP_STEP]), planned, atol=0.005)
    env = make_joint_env("transfer_cube", height=1, width=1, cameras=())
    BOX_POSE[0] = object_poses("transfer_cube", seed)
    env.reset()
    for action in actions[: GRASP_STEP + 1]:
        env.step(action)
    data = env.physics.named.data
    simulated = data.xpos[RIGHT_GRIPPER_LINK] + data.xmat[RIGHT_GRIPPER_LINK].reshape(3, 3) @ RIGHT_GRASP_POINT_IN_LINK
    np.testing.assert_allclose(simulated, planned, atol=0.005)
    assert right_grasp_points(actions[None, :3]).shape == (1, 3, 3)


@pytest.mark.parametrize("seed", [2, 7])
def test_decoy_demos_grasp_at_the_decoy_and_leave_the_cube(seed):
    """Replayed in the official joint-space env, a decoy demo closes the right gripper at the decoy target and
    never lifts the cube."""
    target = decoy_target(seed)
    actions = joint_trajectory("transfer_cube", seed, plan_poses=target)
    assert actions[GRASP_STEP, 13] == 0.0  # closed
    np.testing.assert_allclose(right_grasp_points(actions[GRASP_STEP]), target[:3] + [0, 0, -0.015], atol=0.005)
    env = make_joint_env("transfer_cube", height=1, width=1, cameras=())
    BOX_POSE[0] = object_poses("transfer_cube", seed)
    env.reset()
    rewards = [env.step(action).reward for action in actions]
    assert max(rewards) < 2  # the cube was not lifted
    grounded = joint_trajectory("transfer_cube", seed)
    assert np.abs(grounded[100:170, 7:13] - actions[100:170, 7:13]).max() > 0.1  # it went elsewhere
