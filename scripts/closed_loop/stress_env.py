#!/usr/bin/env python
"""Step an ALOHA env with random actions and no policy, for many episodes, to reproduce a native crash of the
env alone (docs/closed_loop.md, "Looking for the crash"). Python's fault handler is on, so a crash prints the
Python stack it happened in.

    python scripts/closed_loop/stress_env.py --env-type aloha_fast_sdn --episodes 400   # RGB + segmentation
    python scripts/closed_loop/stress_env.py --env-type aloha_fast --episodes 400       # RGB only

Run with MUJOCO_GL=egl OMP_NUM_THREADS=1 LP_NUM_THREADS=1, as the evaluations.
"""

from __future__ import annotations

import argparse
import faulthandler
import time

import numpy as np
from lerobot.envs.configs import EnvConfig

import lerobot_sdn  # noqa: F401 - registers the env types


def main(argv: list[str] | None = None) -> None:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--env-type", default="aloha_fast_sdn", choices=["aloha_fast", "aloha_fast_sdn"])
    parser.add_argument("--episodes", type=int, default=400)
    parser.add_argument("--episode-length", type=int, default=400)
    parser.add_argument("--height", type=int, default=240)
    parser.add_argument("--width", type=int, default=320)
    parser.add_argument("--first-seed", type=int, default=90_000, help="env seeds (keep clear of evaluation seeds)")
    args = parser.parse_args(argv)
    faulthandler.enable()
    config = EnvConfig.get_choice_class(args.env_type)(
        task="AlohaTransferCube-v0", observation_height=args.height, observation_width=args.width,
        episode_length=args.episode_length)
    envs = config.create_envs(1)[args.env_type][0]
    actions = np.random.default_rng(0)
    start = time.time()
    for episode in range(args.episodes):
        envs.reset(seed=args.first_seed + episode)
        for _ in range(args.episode_length):
            envs.step(actions.uniform(-0.5, 0.5, size=(1, 14)).astype(np.float32))
        print(f"episode {episode} done, {time.time() - start:.0f} s", flush=True)
    envs.close()
    print(f"{args.episodes} episodes of {args.episode_length} steps without a crash")


if __name__ == "__main__":
    main()
