#!/usr/bin/env python
"""Success rate of the scripted expert, judged in gym-aloha's official joint-space env.

On the two-cube tasks, ``--cube target`` (default) counts the episodes in which the expert hands over the
episode's target first, ``--cube distractor`` those in which the wrong-object expert hands over the other cube
first (the demonstrations ``record_expert_dataset.py --distractor-share`` records).

    MUJOCO_GL=egl OMP_NUM_THREADS=1 .venv/bin/python scripts/closed_loop/expert_success.py \
        --task transfer_cube --seeds 0 50
    MUJOCO_GL=egl OMP_NUM_THREADS=1 .venv/bin/python scripts/closed_loop/expert_success.py \
        --task transfer_cube_distractor --cube distractor --seeds 0 50
"""

import argparse
import time

from lerobot_sdn.envs.scripted_expert import (
    EXPERT_TASKS,
    first_transfer,
    joint_trajectory,
    load_mocap_model,
    planned_poses,
    replay_cube_stages,
    replay_rewards,
)
from lerobot_sdn.envs.two_cubes import TWO_CUBE_TASKS, other_cube, target_cube


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--task", choices=sorted(EXPERT_TASKS), default="transfer_cube")
    parser.add_argument("--cube", choices=("target", "distractor"), default="target",
                        help="two-cube tasks: which cube the expert hands over")
    parser.add_argument("--seeds", type=int, nargs=2, metavar=("FIRST", "STOP"), default=(0, 50),
                        help="seeds FIRST..STOP-1")
    args = parser.parse_args()
    if args.cube != "target" and args.task not in TWO_CUBE_TASKS:
        parser.error(f"--cube distractor needs a two-cube task ({', '.join(TWO_CUBE_TASKS)})")
    model = load_mocap_model(args.task)
    start = time.perf_counter()
    seeds = range(*args.seeds)
    failures = []
    for seed in seeds:
        if args.task not in TWO_CUBE_TASKS:
            rewards = replay_rewards(args.task, seed, joint_trajectory(args.task, seed, model))
            if not (rewards == 4).any():
                failures.append((seed, int(rewards.max())))
            continue
        target = target_cube(args.task, seed)
        cube = target if args.cube == "target" else other_cube(target)
        actions = joint_trajectory(args.task, seed, model, plan_poses=planned_poses(args.task, seed, cube))
        handed_over = first_transfer(replay_cube_stages(args.task, seed, actions))
        if handed_over != cube:
            failures.append((seed, handed_over))
    successes = len(seeds) - len(failures)
    detail = "(seed, max reward)" if args.task not in TWO_CUBE_TASKS else "(seed, cube handed over first)"
    print(f"{args.task} [{args.cube}]: {successes}/{len(seeds)} successes on seeds {args.seeds[0]}.."
          f"{args.seeds[1] - 1} ({time.perf_counter() - start:.1f} s); failures {detail}: {failures}")


if __name__ == "__main__":
    main()
