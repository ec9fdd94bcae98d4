#!/usr/bin/env python
"""Record scripted-expert gym-aloha episodes into a local LeRobotDataset (v3, as lerobot-record writes it).

Each episode: the scripted expert's joint trajectory for one seed (``lerobot_sdn.envs.scripted_expert``) is
first checked in the physics-only joint env; a successful one is replayed in the ``aloha_fast`` env at the
chosen camera resolution and every step is written as one frame (``observation.images.top`` uint8 HxWx3,
``observation.state`` = gym-aloha's ``agent_pos`` (14,), ``action`` (14,), the natural-language ``task``).
Failed seeds are skipped and reported. Seeds start at ``--first-seed`` (default 100000), far from
lerobot-eval's (``--seed``, default 1000, one per episode), so evaluation scenes are unseen. No hub access.

``--decoy-share S`` (TransferCube) makes a share ``S`` of the episodes, spread evenly (episode ``k`` is a decoy
when ``floor((k + 1) S) > floor(k S)``), decoy demonstrations: the expert's motion aimed at
``scripted_expert.decoy_target(seed)``, drawn independently of the cube, which stays where the seed put it.
The other episodes are the same expert episodes (same seeds) as without decoys.

``--distractor-share S`` (the two-cube tasks, ``AlohaTransferCubeDistractor-v0`` / ``...Instruction-v0``)
makes a share ``S`` of the episodes, spread by the same rule, wrong-object demonstrations: the expert hands
over the episode's other cube (blue, or on the instruction task the cube its instruction does not name)
instead of the target; each is kept only if that cube is handed over first, as target episodes are kept only
if the target is. Every frame's ``task`` is the env's instruction of its episode (on the instruction task it
names the target).

On the instruction task half of the episodes name each cube (:func:`instruction_quota`): a seed whose cube
already has its half is passed over (``passed_over_seeds`` in the summary), so that the policy sees both
instructions equally often.

    MUJOCO_GL=egl OMP_NUM_THREADS=1 HF_HUB_OFFLINE=1 .venv/bin/python scripts/record_expert_dataset.py \
        --root outputs/closed_loop/datasets/tc_120x160 --episodes 50 --task AlohaTransferCube-v0 \
        --height 120 --width 160
"""

from __future__ import annotations

import argparse
import json
import time
from dataclasses import asdict, dataclass
from pathlib import Path

import gymnasium as gym
import numpy as np
from gym_aloha.constants import FPS, JOINTS
from lerobot.datasets.lerobot_dataset import LeRobotDataset

from lerobot_sdn.envs.configs import GYM_NAMESPACE, GYM_TASKS, TASK_DESCRIPTIONS
from lerobot_sdn.envs.scripted_expert import (
    decoy_target,
    hands_over,
    joint_trajectory,
    load_mocap_model,
    planned_poses,
)
from lerobot_sdn.envs.two_cubes import CUBES, TWO_CUBE_TASKS, other_cube, target_cube
from lerobot_sdn.experiments.closed_loop import CAMERA_KEY

STATE_KEY = "observation.state"
ACTION_KEY = "action"


@dataclass
class RecordingSummary:
    """What ``record_expert_dataset`` wrote (also saved as ``<root>/expert_recording.json``)."""

    root: str
    repo_id: str
    gym_task: str
    instruction: str
    image_hw: tuple[int, int]
    episodes: int
    frames: int
    seeds: list[int]
    skipped_seeds: list[int]
    seconds: float
    decoy_share: float = 0.0
    decoy_targets: dict[int, list[float]] | None = None
    """Seed -> decoy target (x, y, z) of the decoy episodes."""
    distractor_share: float = 0.0
    wrong_object_seeds: list[int] | None = None
    """Seeds of the episodes that hand over the non-target cube (two-cube tasks)."""
    camera_zoom: float = 1.0
    """The env's ``camera_zoom`` the frames were rendered with (evaluate with the same)."""
    passed_over_seeds: list[int] | None = None
    """Instruction task: seeds not recorded because the cube they name already had its half of the episodes."""


def instruction_quota(task_name: str, episodes: int) -> dict[str, int] | None:
    """Episodes naming each cube on the instruction task (half each, the odd one for the first of
    :data:`CUBES`); ``None`` on the tasks whose target is fixed."""
    if task_name != "transfer_cube_instruction":
        return None
    return {cube: (episodes + 1 - i) // 2 for i, cube in enumerate(CUBES)}


def is_decoy_episode(index: int, share: float) -> bool:
    """Whether episode ``index`` is a decoy (or wrong-object) episode when a share ``share`` of the episodes
    are, spread evenly."""
    return int((index + 1) * share) > int(index * share)


def dataset_features(height: int, width: int) -> dict:
    """LeRobotDataset features of the recorded episodes."""
    return {
        CAMERA_KEY: {"dtype": "image", "shape": (height, width, 3), "names": ["height", "width", "channels"]},
        STATE_KEY: {"dtype": "float32", "shape": (len(JOINTS),), "names": list(JOINTS)},
        ACTION_KEY: {"dtype": "float32", "shape": (len(JOINTS),), "names": list(JOINTS)},
    }


def record_expert_dataset(
    root: Path,
    *,
    episodes: int,
    gym_task: str = "AlohaTransferCube-v0",
    repo_id: str = "local/aloha_scripted",
    height: int = 120,
    width: int = 160,
    instruction: str | None = None,
    first_seed: int = 100_000,
    max_failures: int = 10,
    use_videos: bool = False,
    decoy_share: float = 0.0,
    distractor_share: float = 0.0,
    camera_zoom: float = 1.0,
) -> RecordingSummary:
    """Write ``episodes`` successful expert episodes to a new LeRobotDataset at ``root`` (must not exist).

    Raises ``RuntimeError`` after ``max_failures`` seeds on which the expert fails.
    """
    if gym_task not in GYM_TASKS:
        raise ValueError(f"gym_task must be one of {sorted(GYM_TASKS)}, got {gym_task!r}")
    if episodes < 1:
        raise ValueError(f"episodes must be >= 1, got {episodes}")
    if not 0.0 <= decoy_share < 1.0:
        raise ValueError(f"decoy_share must be in [0, 1), got {decoy_share}")
    if decoy_share and gym_task != "AlohaTransferCube-v0":
        raise ValueError("decoy demonstrations exist for AlohaTransferCube-v0 only")
    task_name = GYM_TASKS[gym_task]
    if not 0.0 <= distractor_share < 1.0:
        raise ValueError(f"distractor_share must be in [0, 1), got {distractor_share}")
    if distractor_share and task_name not in TWO_CUBE_TASKS:
        raise ValueError("wrong-object demonstrations exist for the two-cube tasks only "
                         f"({[gym_id for gym_id, task in GYM_TASKS.items() if task in TWO_CUBE_TASKS]})")
    instruction = instruction or TASK_DESCRIPTIONS[task_name]
    start = time.perf_counter()
    dataset = LeRobotDataset.create(
        repo_id=repo_id, fps=FPS, features=dataset_features(height, width), root=root, robot_type="aloha",
        use_videos=use_videos,
    )
    env = gym.make(f"{GYM_NAMESPACE}/{gym_task}", obs_type="pixels_agent_pos", observation_height=height,
                   observation_width=width, task_description=instruction, camera_zoom=camera_zoom).unwrapped
    mocap_model = load_mocap_model(task_name)
    seeds, skipped, decoys, wrong_object_seeds, passed_over = [], [], {}, [], []
    quota = instruction_quota(task_name, episodes)
    named = dict.fromkeys(CUBES, 0)
    seed = first_seed
    while len(seeds) < episodes:
        cube = target_cube(task_name, seed) if task_name in TWO_CUBE_TASKS else None
        if quota is not None and named[cube] >= quota[cube]:
            passed_over.append(seed)
            seed += 1
            continue
        decoy = decoy_target(seed) if is_decoy_episode(len(seeds), decoy_share) else None
        wrong_cube = None
        if is_decoy_episode(len(seeds), distractor_share):
            wrong_cube = other_cube(cube)
        plan_poses = decoy if decoy is not None else planned_poses(task_name, seed, wrong_cube)
        actions = joint_trajectory(task_name, seed, mocap_model, plan_poses=plan_poses).astype(np.float32)
        if decoy is not None:
            decoys[seed] = decoy[:3].tolist()
        elif not hands_over(task_name, seed, actions, wrong_cube):
            skipped.append(seed)
            if len(skipped) >= max_failures:
                raise RuntimeError(f"scripted expert failed on {len(skipped)} seeds: {skipped}")
            seed += 1
            continue
        observation, _ = env.reset(seed=seed)
        for action in actions:
            dataset.add_frame({
                CAMERA_KEY: observation["pixels"]["top"],
                STATE_KEY: observation["agent_pos"].astype(np.float32),
                ACTION_KEY: action,
                "task": env.task_description,
            })
            observation, *_ = env.step(action)
        dataset.save_episode()
        if wrong_cube is not None:
            wrong_object_seeds.append(seed)
        if cube is not None:
            named[cube] += 1
        seeds.append(seed)
        seed += 1
    dataset.finalize()
    summary = RecordingSummary(
        root=str(root), repo_id=repo_id, gym_task=gym_task, instruction=instruction, image_hw=(height, width),
        episodes=len(seeds), frames=dataset.num_frames, seeds=seeds, skipped_seeds=skipped,
        seconds=round(time.perf_counter() - start, 1), decoy_share=decoy_share, decoy_targets=decoys or None,
        distractor_share=distractor_share, wrong_object_seeds=wrong_object_seeds or None, camera_zoom=camera_zoom,
        passed_over_seeds=passed_over or None,
    )
    (Path(root) / "expert_recording.json").write_text(json.dumps(asdict(summary), indent=2) + "\n")
    return summary


def main(argv: list[str] | None = None) -> None:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--root", type=Path, required=True, help="dataset folder to create")
    parser.add_argument("--episodes", type=int, default=50)
    parser.add_argument("--task", choices=sorted(GYM_TASKS), default="AlohaTransferCube-v0")
    parser.add_argument("--repo-id", default="local/aloha_scripted", help="name only: nothing is pushed")
    parser.add_argument("--height", type=int, default=120)
    parser.add_argument("--width", type=int, default=160)
    parser.add_argument("--instruction", default=None, help="task string (default: the env's task_description)")
    parser.add_argument("--first-seed", type=int, default=100_000)
    parser.add_argument("--videos", action="store_true", help="store the camera as mp4 instead of PNG frames")
    parser.add_argument("--decoy-share", type=float, default=0.0,
                        help="share of decoy episodes (expert motion aimed away from the cube), spread evenly")
    parser.add_argument("--distractor-share", type=float, default=0.0,
                        help="two-cube tasks: share of episodes that hand over the non-target cube, spread "
                        "evenly")
    parser.add_argument("--camera-zoom", type=float, default=1.0,
                        help="the env's camera_zoom: the centre 1/Z of the camera's view (evaluate with "
                        "--env.camera_zoom=Z)")
    args = parser.parse_args(argv)
    summary = record_expert_dataset(
        args.root, episodes=args.episodes, gym_task=args.task, repo_id=args.repo_id, height=args.height,
        width=args.width, instruction=args.instruction, first_seed=args.first_seed, use_videos=args.videos,
        decoy_share=args.decoy_share, distractor_share=args.distractor_share, camera_zoom=args.camera_zoom,
    )
    print(f"{summary.episodes} episodes ({len(summary.decoy_targets or {})} decoys, "
          f"{len(summary.wrong_object_seeds or [])} wrong-object), {summary.frames} frames -> "
          f"{summary.root} ({summary.seconds} s); seeds {summary.seeds[0]}..{summary.seeds[-1]}, skipped "
          f"{summary.skipped_seeds}, passed over {len(summary.passed_over_seeds or [])} (instruction halves)")


if __name__ == "__main__":
    main()
