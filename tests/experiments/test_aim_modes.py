"""Mode classification of candidate chunks (decoy experiment, two-cube task): by hand, and on the expert's own
grounded, decoy and wrong-cube demonstrations."""

import json
import os
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest
from safetensors.torch import load_file

from lerobot_sdn.envs.scripted_expert import (
    DECOY_REGION,
    decoy_target,
    joint_trajectory,
    object_poses,
    planned_poses,
)
from lerobot_sdn.envs.two_cubes import cube_pose, other_cube, target_cube
from lerobot_sdn.experiments.aim_modes import (
    NEAR_M,
    StepModes,
    aim_distances,
    aim_points,
    distance_to_region,
    mode_places,
    point_region,
    summarize,
)

RUN = Path(__file__).resolve().parents[2] / "scripts" / "closed_loop" / "run.py"


def test_distance_to_the_region_by_hand():
    region = ((0.0, 0.2), (0.7, 0.8))
    points = np.array([[0.1, 0.75], [0.1, 0.5], [0.5, 0.9], [-0.3, 0.75]])
    np.testing.assert_allclose(distance_to_region(points, region), [0.0, 0.2, np.hypot(0.3, 0.1), 0.3])
    # a cube's place is a region of one point: the distance is the plain one
    np.testing.assert_allclose(distance_to_region(points, point_region(np.array([0.1, 0.5, 0.05]))),
                               [0.25, 0.0, np.hypot(0.4, 0.4), np.hypot(0.4, 0.25)])


def second_mode(task: str, seed: int) -> np.ndarray:
    """The expert's motion towards the other mode's place: the decoy region, or the cube that is not the target."""
    if task == "transfer_cube":
        return joint_trajectory(task, seed, plan_poses=decoy_target(seed))
    return joint_trajectory(task, seed, plan_poses=planned_poses(task, seed, cube=other_cube(target_cube(task, seed))))


@pytest.mark.parametrize(("task", "seed"), [("transfer_cube", 3), ("transfer_cube", 8),
                                            ("transfer_cube_distractor", 3), ("transfer_cube_instruction", 3),
                                            ("transfer_cube_instruction", 4)])  # instruction: blue, red target
def test_expert_chunks_are_classified_by_what_they_aim_at(task, seed):
    """Every 64-step chunk of the approach, from the expert and from its twin aimed at the other mode's place
    (the decoy region, or the other cube: the contaminated demonstrations): classified by what it aims at, and from
    the second replanning step within NEAR_M of its own aim and beyond NEAR_M of the other."""
    target_xy, other = mode_places(task, seed)
    starts = range(0, 150, 32)
    for actions, expected in ((joint_trajectory(task, seed), True), (second_mode(task, seed), False)):
        chunks = np.stack([actions[t : t + 64] for t in starts])
        to_target, to_other = aim_distances(aim_points(chunks), target_xy, other)
        assert StepModes(0, 0, to_target, to_other, chosen=0).grounded.tolist() == [expected] * len(starts)
        near, far = (to_target[1:], to_other[1:]) if expected else (to_other[1:], to_target[1:])
        assert (near < NEAR_M).all() and (far > NEAR_M).all()


def test_the_places_are_the_episodes_target_and_its_other_mode():
    cube = object_poses("transfer_cube", 3)
    assert mode_places("transfer_cube", 3)[1] == DECOY_REGION
    np.testing.assert_array_equal(mode_places("transfer_cube", 3)[0], cube[:2])
    poses = object_poses("transfer_cube_instruction", 3)  # seed 3 names the blue cube
    target_xy, other = mode_places("transfer_cube_instruction", 3)
    np.testing.assert_array_equal(target_xy, cube_pose(poses, "blue")[:2])
    assert other == point_region(cube_pose(poses, "red"))


@pytest.mark.parametrize("seed", [3, 8])
def test_the_lowest_point_of_the_chunk_that_holds_the_grasp_is_the_grasp_point(seed):
    grasp = aim_points(joint_trajectory("transfer_cube", seed)[128:192])
    np.testing.assert_allclose(grasp, object_poses("transfer_cube", seed)[:3] + [0, 0, -0.015], atol=0.01)


def modes(episode: int, step: int, to_target: list[float], to_other: list[float], chosen: int) -> StepModes:
    return StepModes(episode, step, np.array(to_target), np.array(to_other), chosen)


def test_summary_weighs_episodes_equally_and_ignores_steps_after_the_approach():
    steps = [  # grounded = to_target < to_other; near = under 0.05 m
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
    # t = mean / (sd / sqrt 2) = 1.4 on one degree of freedom, a Cauchy law: p = 1 - 2 atan(1.4) / pi
    assert summary["picked_minus_all_p"] == pytest.approx(1 - 2 * np.arctan(1.4) / np.pi)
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
    assert summarize(steps[:2])["picked_minus_all_ci95"] is None  # one episode: no interval, no test
    assert summarize(steps[:2])["picked_minus_all_p"] is None
    # the two-cube task's names for the same shares
    assert summarize(steps, ("target", "other_cube"))["near"]["all"] == {"target": 0.25, "other_cube": 0.0,
                                                                       "neither": 0.75}


CHECKPOINT = Path(__file__).resolve().parents[2] / "docs/closed_loop_results/dp_tc200/checkpoint"


def recorded_lines(task: str, run_seed: int) -> list[dict]:
    """Recorded candidates of a hand-made run of six episodes, two of which replan: four candidates per step, two
    from the expert's own trajectory and two from its other mode's, normalised as the committed checkpoint's
    preprocessor does (lerobot's MIN_MAX: [min, max] -> [-1, 1]). Episode 5 picks the other mode at steps 0 and
    160 (160 is after the approach)."""
    stats = load_file(CHECKPOINT / "policy_postprocessor_step_0_unnormalizer_processor.safetensors")
    low, high = stats["action.min"].numpy(), stats["action.max"].numpy()
    lines = []
    picks = {0: [0, 0, 0, 0, 0, 0], 5: [1, 0, 0, 0, 0, 1]}
    for episode, chosen in picks.items():
        seed = run_seed + episode
        real, other = joint_trajectory(task, seed), second_mode(task, seed)
        for step, pick in zip((0, 32, 64, 96, 128, 160), chosen):
            chunks = [2 * (actions[step : step + 64] - low) / (high - low) - 1 for actions in (real, other, other, real)]
            lines.append({"task_group": "aloha", "task_id": 0, "episode_ix": episode, "step": step, "chosen": pick,
                          "positives": np.stack(chunks).round(5).tolist()})
    return lines


def write_recorded_run(run_dir: Path, gym_id: str, seed: int, episodes: int, lines: list[dict]) -> Path:
    run_dir.mkdir(parents=True)
    (run_dir / "sdn_candidates.jsonl").write_text("".join(json.dumps(line) + "\n" for line in lines))
    argv = ["lerobot-eval", f"--policy.path={CHECKPOINT}", f"--env.task={gym_id}", f"--seed={seed}",
            f"--eval.n_episodes={episodes}"]
    (run_dir / "run_meta.json").write_text(json.dumps({"argv": argv}))
    return run_dir


def run_modes(*args: str) -> subprocess.CompletedProcess:
    return subprocess.run([sys.executable, str(RUN), "modes", *args], capture_output=True, text=True,
                          env={**os.environ, "MUJOCO_GL": "egl", "HF_HUB_OFFLINE": "1"}, timeout=300)


@pytest.mark.parametrize(("gym_id", "task", "written"), [
    ("AlohaTransferCube-v0", "transfer_cube", "decoy_modes.json"),
    ("AlohaTransferCubeInstruction-v0", "transfer_cube_instruction", "cube_modes.json"),
])
def test_run_modes_classifies_recorded_candidates_in_env_units(tmp_path, gym_id, task, written):
    """``run.py modes`` on a hand-made run: the committed checkpoint's postprocessor turns the recorded normalised
    candidates back into joint targets, the episode's seed (--seed + episode) gives the objects (and, on the
    instruction task, which cube is the target: seeds 3 and 8 name different cubes)."""
    run_dir = write_recorded_run(tmp_path / "sdn_full", gym_id, 3, 6, recorded_lines(task, 3))
    done = run_modes("--run", str(run_dir))
    assert done.returncode == 0, done.stderr[-3000:]
    summary = json.loads((run_dir / written).read_text())
    # step 160 is after the approach; half the candidates aim at the target; picks: 5/5 and 4/5 grounded
    assert summary["episodes"] == 2 and summary["steps"] == 10 and summary["candidates"] == 40
    assert summary["share_all_episodes"] == pytest.approx(0.5)
    assert summary["share_picked_episodes"] == pytest.approx(0.9)
    assert summary["picked_minus_all"] == pytest.approx(0.4)


def test_run_modes_of_an_arms_parts_equal_the_whole_runs_also_from_their_kept_steps(tmp_path):
    """The same six episodes as two parts of three (seeds 3-5 and 6-8, each numbering its episodes from 0): the
    summary over the parts is the whole run's; once a part's aim steps are kept, its candidates are not needed
    (a committed part has none)."""
    gym_id, task = "AlohaTransferCubeDistractor-v0", "transfer_cube_distractor"
    lines = recorded_lines(task, 3)
    whole = write_recorded_run(tmp_path / "whole", gym_id, 3, 6, lines)
    early = write_recorded_run(tmp_path / "parts/a", gym_id, 3, 3, [line for line in lines if line["episode_ix"] < 3])
    late = write_recorded_run(tmp_path / "parts/b", gym_id, 6, 3, [
        {**line, "episode_ix": line["episode_ix"] - 3} for line in lines if line["episode_ix"] >= 3])
    assert run_modes("--run", str(whole)).returncode == 0
    done = run_modes("--run", str(late), str(early), "--out", str(tmp_path / "arm"))
    assert done.returncode == 0, done.stderr[-3000:]
    expected = json.loads((whole / "cube_modes.json").read_text())
    assert json.loads((tmp_path / "arm/cube_modes.json").read_text()) == expected
    for part in (early, late):
        assert (part / "aim_steps.jsonl").is_file()
        (part / "sdn_candidates.jsonl").unlink()
    assert run_modes("--run", str(early), str(late), "--out", str(tmp_path / "again")).returncode == 0
    assert json.loads((tmp_path / "again/cube_modes.json").read_text()) == expected
    done = run_modes("--run", str(early), str(early), "--out", str(tmp_path / "twice"))
    assert done.returncode == 1 and done.stderr.strip().splitlines()[-1] == (
        f"--run: {early} repeats seed 3 of another run; pass each part once")
    done = run_modes("--run", str(early), str(late))
    assert done.returncode == 2 and "modes of several parts need --out" in done.stderr


def test_run_modes_without_recorded_candidates_says_how_to_record(tmp_path):
    (tmp_path / "run_meta.json").write_text(json.dumps({"argv": ["lerobot-eval", "--seed=3"]}))
    done = subprocess.run([sys.executable, str(RUN), "modes", "--run", str(tmp_path)], capture_output=True,
                          text=True, timeout=300)
    assert done.returncode == 1
    assert done.stderr.strip().splitlines()[-1] == (
        f"{tmp_path}/sdn_candidates.jsonl: no recorded candidates; evaluate with --sdn record_candidates=true")


def test_run_modes_on_a_task_without_a_second_mode_says_which_tasks_it_reads(tmp_path):
    argv = ["lerobot-eval", "--seed=3", "--env.task=AlohaInsertion-v0", "--policy.path=unused"]
    (tmp_path / "run_meta.json").write_text(json.dumps({"argv": argv}))
    (tmp_path / "sdn_candidates.jsonl").write_text("")
    done = subprocess.run([sys.executable, str(RUN), "modes", "--run", str(tmp_path)], capture_output=True,
                          text=True, timeout=300)
    assert done.returncode == 1
    assert done.stderr.strip().splitlines()[-1] == (
        f"{tmp_path}: --env.task=AlohaInsertion-v0 has no second mode to classify against; run.py modes reads runs "
        "of ['AlohaTransferCube-v0', 'AlohaTransferCubeDistractor-v0', 'AlohaTransferCubeInstruction-v0']")
