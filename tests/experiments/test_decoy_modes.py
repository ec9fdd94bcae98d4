"""Decoy-experiment mode classification: by hand, and on the expert's own grounded and decoy demonstrations."""

import json
import os
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest
from safetensors.torch import load_file

from lerobot_sdn.envs.scripted_expert import decoy_target, joint_trajectory, object_poses
from lerobot_sdn.experiments.decoy import (
    NEAR_M,
    StepModes,
    aim_distances,
    aim_points,
    distance_to_region,
    summarize,
)

RUN = Path(__file__).resolve().parents[2] / "scripts" / "closed_loop" / "run.py"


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
        to_cube, to_decoy = aim_distances(aim_points(chunks), cube_xy)
        assert StepModes(0, 0, to_cube, to_decoy, chosen=0).grounded.tolist() == [expected] * len(starts)
        # from the second replanning step the expert aims where it grasps: near its own target, not the other
        near, far = (to_cube[1:], to_decoy[1:]) if expected else (to_decoy[1:], to_cube[1:])
        assert (near < NEAR_M).all() and (far > NEAR_M).all()
    # the lowest point of the chunk that holds the grasp is the grasp point itself
    grasp = aim_points(real[128:192])
    np.testing.assert_allclose(grasp, object_poses("transfer_cube", seed)[:3] + [0, 0, -0.015], atol=0.01)


def modes(episode: int, step: int, to_cube: list[float], to_decoy: list[float], chosen: int) -> StepModes:
    return StepModes(episode, step, np.array(to_cube), np.array(to_decoy), chosen)


def test_summary_weighs_episodes_equally_and_ignores_steps_after_the_approach():
    steps = [  # grounded = to_cube < to_decoy; near = under 0.05 m
        modes(0, 0, [0.01, 0.20, 0.30, 0.20], [0.30, 0.10, 0.02, 0.15], chosen=0),  # all 0.25, picked 1
        modes(0, 32, [0.01, 0.10, 0.30, 0.20], [0.30, 0.20, 0.10, 0.10], chosen=2),  # all 0.5, picked 0
        modes(0, 200, [0.01, 0.01, 0.01, 0.01], [0.30, 0.30, 0.30, 0.30], chosen=0),  # after the approach: left out
        modes(1, 0, [0.20, 0.20, 0.30, 0.04], [0.10, 0.10, 0.20, 0.30], chosen=3),  # all 0.25, picked 1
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
    # near (< 0.05 m), from step 32 on: one step, cube 0.01, decoy none; its pick (0.30, 0.10) is near neither
    assert summary["near"] == {"all": {"cube": 0.25, "decoy": 0.0, "neither": 0.75},
                               "picked": {"cube": 0.0, "decoy": 0.0, "neither": 1.0}}
    # step 0: cube 0.01, 0.04 and decoy 0.02 of 8 candidates, 0.20 / 0.10 ... near neither
    assert summary["by_step"] == [
        {"step": 0, "steps": 2, "share_all": pytest.approx(0.25), "share_picked": pytest.approx(1.0),
         "near_all": {"cube": 0.25, "decoy": 0.125, "neither": 0.625}},
        {"step": 32, "steps": 1, "share_all": pytest.approx(0.5), "share_picked": pytest.approx(0.0),
         "near_all": {"cube": 0.25, "decoy": 0.0, "neither": 0.75}},
    ]
    assert summarize(steps[:2])["picked_minus_all_ci95"] is None  # one episode: no interval


def test_run_modes_classifies_recorded_candidates_in_env_units(tmp_path):
    """``run.py modes`` on a hand-made run: the committed checkpoint's postprocessor turns the recorded normalised
    candidates back into joint targets, the episode's seed (--seed + episode) gives the cube."""
    checkpoint = Path(__file__).resolve().parents[2] / "docs/closed_loop_results/dp_tc200/checkpoint"
    stats = load_file(checkpoint / "policy_postprocessor_step_0_unnormalizer_processor.safetensors")
    low, high = stats["action.min"].numpy(), stats["action.max"].numpy()

    def normalised(chunk):  # lerobot's MIN_MAX: [min, max] -> [-1, 1]
        return 2 * (chunk - low) / (high - low) - 1

    run_seed, lines = 3, []
    picks = {0: [0, 0, 0, 0, 0, 0], 5: [1, 0, 0, 0, 0, 1]}  # episode 5 (seed 8) picks a decoy at steps 0 and 160
    for episode, chosen in picks.items():
        seed = run_seed + episode
        real = joint_trajectory("transfer_cube", seed)
        decoy = joint_trajectory("transfer_cube", seed, plan_poses=decoy_target(seed))
        for step, pick in zip((0, 32, 64, 96, 128, 160), chosen):
            chunks = [normalised(actions[step : step + 64]) for actions in (real, decoy, decoy, real)]
            lines.append({"task_group": "aloha", "task_id": 0, "episode_ix": episode, "step": step, "chosen": pick,
                          "positives": np.stack(chunks).round(5).tolist()})
    run_dir = tmp_path / "sdn_full"
    run_dir.mkdir()
    (run_dir / "sdn_candidates.jsonl").write_text("".join(json.dumps(line) + "\n" for line in lines))
    argv = ["lerobot-eval", f"--policy.path={checkpoint}", f"--seed={run_seed}", "--eval.n_episodes=6"]
    (run_dir / "run_meta.json").write_text(json.dumps({"argv": argv}))

    done = subprocess.run([sys.executable, str(RUN), "modes", "--run", str(run_dir)], capture_output=True,
                          text=True, env={**os.environ, "MUJOCO_GL": "egl", "HF_HUB_OFFLINE": "1"}, timeout=300)
    assert done.returncode == 0, done.stderr[-3000:]
    summary = json.loads((run_dir / "decoy_modes.json").read_text())
    # step 160 is after the approach; half the candidates aim at the cube; picks: 5/5 and 4/5 grounded
    assert summary["episodes"] == 2 and summary["steps"] == 10 and summary["candidates"] == 40
    assert summary["share_all_episodes"] == pytest.approx(0.5)
    assert summary["share_picked_episodes"] == pytest.approx(0.9)
    assert summary["picked_minus_all"] == pytest.approx(0.4)


def test_run_modes_without_recorded_candidates_says_how_to_record(tmp_path):
    (tmp_path / "run_meta.json").write_text(json.dumps({"argv": ["lerobot-eval", "--seed=3"]}))
    done = subprocess.run([sys.executable, str(RUN), "modes", "--run", str(tmp_path)], capture_output=True,
                          text=True, timeout=300)
    assert done.returncode == 1
    assert done.stderr.strip().splitlines()[-1] == (
        f"{tmp_path}/sdn_candidates.jsonl: no recorded candidates; evaluate with --sdn record_candidates=true")
