"""Outcome flags from the envs' step infos (``wrong_object``): hand-built vector infos, their aggregate, and
lerobot's own rollout on the two-cube task through the plugin's hook, replaying the scripted expert."""

from types import SimpleNamespace

import numpy as np
import pytest
import torch

from lerobot_sdn.evaluation import lerobot_eval_hook as hook
from lerobot_sdn.evaluation.episode_flags import RolloutFlags, recording_flags, step_flags
from lerobot_sdn.evaluation.episodes import EpisodeMetrics, aggregate, format_summary
from lerobot_sdn.reporting.statistics import wilson_interval


def _info(values, mask, final=None):
    info = {"wrong_object": np.array(values), "_wrong_object": np.array(mask)}
    if final is not None:
        info["final_info"] = {"wrong_object": np.array(final[0]), "_wrong_object": np.array(final[1])}
    return info


def test_flags_read_the_ending_step_under_final_info():
    # env 1 ended this step: its terminal info is under final_info, its reset info (False) at the top level
    info = _info([False, False, True], [True, True, True], final=([False, True, True], [False, True, False]))
    assert step_flags(info, 3)["wrong_object"].tolist() == [False, True, True]
    assert step_flags({"is_success": np.zeros(2, bool)}, 2) == {}  # an env without the flag reports nothing
    masked = _info([True, True], [True, False])  # gymnasium's mask says env 1 did not report it
    assert step_flags(masked, 2)["wrong_object"].tolist() == [True, False]


def test_an_episode_counts_its_executed_steps_only():
    flags = RolloutFlags()
    for values in ([False, False], [False, True], [True, False]):  # env 1 ends at step 2, env 0 at step 3
        flags.add(_info(values, [True, True]), 2)
    assert flags.per_episode([3, 1]) == {"wrong_object": [True, False]}  # env 1's flag came after its end
    assert flags.per_episode([2, 2]) == {"wrong_object": [False, True]}
    silent = RolloutFlags()
    silent.add({"is_success": np.zeros(2, bool)}, 2)
    assert silent.per_episode([1, 1]) == {}


def test_recording_flags_restores_the_step():
    class Vector:
        num_envs = 1

        def step(self, action):
            return None, 0.0, False, False, _info([action], [True])

    env = Vector()
    with recording_flags(env) as flags:
        env.step(True)
        env.step(False)
    assert "step" not in vars(env) and env.step(True)[-1]["wrong_object"].tolist() == [True]
    assert flags.per_episode([2]) == {"wrong_object": [True]}


def _episode(success, wrong_object):
    return EpisodeMetrics(n_steps=3, jerk_rms=None, jerk_rms_per_s3=None, atv=None, atv_per_s=None,
                          success=success, wrong_object=wrong_object)


def test_aggregate_reports_the_wrong_object_rate_when_every_episode_has_it():
    episodes = [_episode(True, False), _episode(False, True), _episode(False, True), _episode(False, False)]
    summary = aggregate(episodes, None)
    assert (summary["n_wrong_object"], summary["pc_wrong_object"]) == (2, 50.0)
    assert summary["pc_wrong_object_ci95"] == pytest.approx([100 * b for b in wilson_interval(2, 4)])
    assert "wrong object 50.0% (2/4)" in format_summary("overall", summary)
    partial = aggregate([*episodes, _episode(False, None)], None)
    assert partial["pc_wrong_object"] is None and "wrong object" not in format_summary("overall", partial)


def test_aggregate_reports_which_cube_was_lifted_first_among_the_episodes_that_lifted_one():
    def lifted(target, other):
        return EpisodeMetrics(n_steps=3, jerk_rms=None, jerk_rms_per_s3=None, atv=None, atv_per_s=None,
                              success=False, target_lifted_first=target, other_lifted_first=other)

    # three went for the target, one for the other cube, one lifted none (or both at once): 3 of 4
    episodes = [lifted(True, False)] * 3 + [lifted(False, True), lifted(False, False)]
    summary = aggregate(episodes, None)
    assert (summary["n_target_lifted_first"], summary["n_other_lifted_first"], summary["n_lifted_first"]) == (3, 1, 4)
    assert summary["pc_target_first_of_lifted"] == 75.0
    assert summary["pc_target_first_of_lifted_ci95"] == pytest.approx([100 * b for b in wilson_interval(3, 4)])
    assert "target lifted first 75.0% of the 4 episodes that lifted one cube first" in format_summary("o", summary)
    none_lifted = aggregate([lifted(False, False)] * 2, None)
    assert (none_lifted["n_lifted_first"], none_lifted["pc_target_first_of_lifted"]) == (0, None)
    unreported = aggregate([*episodes, lifted(None, None)], None)
    assert (unreported["n_lifted_first"], unreported["pc_target_first_of_lifted"]) == (None, None)
    assert "lifted first" not in format_summary("o", unreported)


class ReplayPolicy(torch.nn.Module):
    """Plays fixed per-env action sequences, one step per ``select_action`` call."""

    def __init__(self, actions: np.ndarray) -> None:
        super().__init__()
        self.actions = torch.from_numpy(actions.astype(np.float32))  # (B, T, 14)
        self.config = SimpleNamespace(type="replay", n_action_steps=1)
        self.step = 0

    def reset(self) -> None:
        self.step = 0

    def select_action(self, observation: dict) -> torch.Tensor:
        self.step += 1
        return self.actions[:, self.step - 1]


def _black_render(physics, height, width, **_):
    return np.zeros((height, width, 3), np.uint8)


def test_lerobot_rollout_reports_wrong_object_per_episode_and_overall(monkeypatch):
    from dm_control.mujoco import Physics
    from lerobot.envs.factory import make_env
    from lerobot.scripts import lerobot_eval

    from lerobot_sdn.envs.configs import AlohaFastEnv
    from lerobot_sdn.envs.scripted_expert import joint_trajectory, planned_poses

    task, seeds = "transfer_cube_distractor", [0, 1]
    actions = np.stack([
        joint_trajectory(task, seeds[0]),  # hands the red target over
        joint_trajectory(task, seeds[1], plan_poses=planned_poses(task, seeds[1], "blue")),  # the blue cube
    ])
    # camera images play no part in the outcome, and rendering would take most of the test's time
    monkeypatch.setattr(Physics, "render", _black_render)
    config = AlohaFastEnv(task="AlohaTransferCubeDistractor-v0", observation_height=24, observation_width=32)
    envs = make_env(config, n_envs=2, use_async_envs=False)
    vector = envs[config.type][0]
    policy = ReplayPolicy(actions)
    collector = hook.EvalCollector(envs, policy, records_policy=False)
    monkeypatch.setattr(hook._active, "collector", collector)  # noqa: SLF001 - as eval_policy_all sets it
    identity = lambda x: x  # noqa: E731
    try:
        data = hook.recording_rollouts(lerobot_eval.rollout)(
            vector, policy, identity, identity, identity, identity, seeds=seeds)
    finally:
        vector.close()
    assert "step" not in vars(vector)
    successes = data["success"].any(dim=1).tolist()
    assert successes == [True, False]
    info = {"per_task": [{"task_group": config.type, "task_id": 0, "metrics": {"successes": successes}}],
            "per_group": {config.type: {}}, "overall": {}}
    collector.add_to(info, policy)
    rows = info["per_task"][0]["metrics"]["sdn_metrics"]["per_episode"]
    assert [(row["success"], row["wrong_object"]) for row in rows] == [(True, False), (False, True)]
    assert rows[1]["n_steps"] < 400  # handing over the wrong cube ended the episode
    overall = info["overall"]["sdn_metrics"]
    assert (overall["n_wrong_object"], overall["pc_wrong_object"], overall["pc_success"]) == (1, 50.0, 50.0)
    assert [(row["target_lifted_first"], row["other_lifted_first"]) for row in rows] == [(True, False), (False, True)]
    assert (overall["n_lifted_first"], overall["pc_target_first_of_lifted"]) == (2, 50.0)
