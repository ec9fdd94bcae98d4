#!/usr/bin/env python
"""Adaptive N against fixed N on the same observations and the same noises: pick agreement, candidates, latency.

Observations are recorded from the ALOHA simulator (TransferCube, ``aloha_fast`` rendering) along scripted-expert
episodes: every ``--every`` steps the top camera, the joint state and the cube's ground-truth mask (MuJoCo's
segmentation render). The policy is the mid-sized random PI0 of ``scripts/benchmark_sdn.py`` (``--width``,
``--depth``), with the mask corruption. For every observation one set of ``N`` noises is drawn and given to
one fixed-N SDN step and to one adaptive step per ``--patience`` (the adaptive step uses a prefix of them), so
the picks are comparable candidate for candidate: agreement = the adaptive step executes the candidate that
fixed N executes. Rows ``first n`` are the fixed-N selection over the first ``n`` candidates alone, what a
smaller fixed N would have picked. The row ``all N, rounds of r`` samples all N in adaptive N's rounds (it never
stops), which tells the cost of sampling in rounds from the candidates the stopping rule saves. Latency is the
median of ``sdn_step`` over the observations, on one thread, the steps of each observation run one after the
other, in alternating order.
"""

from __future__ import annotations

import argparse
import statistics
import sys
import time

import torch
from benchmark_sdn import mid_sized_pi0, pi0_observation

from lerobot_sdn.masking.simulator.labels import AlohaLabelRenderer

IMAGE = "observation.images.top"
TASK = "transfer_cube"


def recorded_observations(seeds: list[int], every: int, size: int) -> list[dict[str, torch.Tensor]]:
    """PI0 inputs (image in [0, 1], state, cube mask) along the scripted expert's episodes of ``seeds``."""
    from gym_aloha.tasks.sim import BOX_POSE

    from lerobot_sdn.envs.aloha_fast import make_joint_env
    from lerobot_sdn.envs.scripted_expert import joint_trajectory, object_poses

    env = make_joint_env(TASK, height=size, width=size)
    labels = AlohaLabelRenderer(env.physics, TASK, {"top": (size, size)})
    prompt = pi0_observation()  # the benchmark's token ids, one instruction for every observation
    observations = []
    for seed in seeds:
        BOX_POSE[0] = object_poses(TASK, seed)
        env.reset()
        for step, action in enumerate(joint_trajectory(TASK, seed)):
            timestep = env.step(action)
            if step % every:
                continue
            image = torch.from_numpy(timestep.observation["images"]["top"].copy()).permute(2, 0, 1)
            observations.append({
                **{key: value for key, value in prompt.items() if key.startswith("observation.language")},
                IMAGE: image[None].float() / 255,
                "observation.state": torch.from_numpy(timestep.observation["qpos"]).float()[None],
                "observation.sdn_masks.top": torch.from_numpy(labels("top") == 1).float()[None, None],
            })
    labels.close()
    return observations


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--samples", type=int, default=12, help="N")
    parser.add_argument("--knn-k", type=int, default=6)
    parser.add_argument("--top-m", type=int, default=3)
    parser.add_argument("--round", type=int, default=4, help="sdn.adaptive_round")
    parser.add_argument("--patience", type=int, nargs="+", default=[1, 2], help="values of sdn.adaptive_patience")
    parser.add_argument("--seeds", type=int, nargs="+", default=[0, 1, 2, 3], help="expert episodes")
    parser.add_argument("--every", type=int, default=40, help="record every this many steps")
    parser.add_argument("--width", type=int, default=256)
    parser.add_argument("--depth", type=int, default=4)
    args = parser.parse_args(argv)
    torch.set_num_threads(1)
    torch.manual_seed(0)  # the benchmark's instruction tokens come from torch's global generator

    from lerobot_sdn.core.selection import select

    observations = recorded_observations(args.seeds, args.every, 224)
    policy = mid_sized_pi0(args.width, args.depth)
    sdn = policy.config.sdn
    sdn.enable, sdn.num_samples, sdn.knn_k, sdn.top_m = True, args.samples, args.knn_k, args.top_m
    sdn.adaptive_round = args.round
    horizons = policy.config.sdn_horizons()
    sampler = policy.sdn_runner.sampler
    print(f"PI0 {sum(p.numel() for p in policy.parameters()) / 1e6:.1f}M params, {len(observations)} observations "
          f"(seeds {args.seeds}, every {args.every} steps), N={args.samples}, k={args.knn_k}, M={args.top_m}, "
          f"round {args.round}, corruption=mask, 1 thread")

    # condition -> sdn.adaptive_patience (None: fixed N; num_samples: rounds that can never settle, i.e. all N
    # in rounds, which separates the cost of the rounds from the candidates the rule saves)
    conditions = {f"fixed N={args.samples}": None, f"all N, rounds of {args.round}": args.samples,
                  **{f"adaptive, patience {p}": p for p in args.patience}}

    def run(batch, noise, patience: int | None):
        sdn.adaptive = patience is not None
        if patience is not None:
            sdn.adaptive_patience = patience
        start = time.perf_counter()
        step = policy.sdn_step(dict(batch), noise)
        return step, time.perf_counter() - start

    generator = torch.Generator().manual_seed(0)
    stats = {name: {"agree": 0, "candidates": [], "seconds": []} for name in conditions}
    first_n = {n: 0 for n in range(args.round, args.samples, args.round) if n > args.knn_k and n >= args.top_m}
    with torch.no_grad():
        for patience in conditions.values():  # warm-up
            run(observations[0], None, patience)
        for i, batch in enumerate(observations):
            noise = torch.randn(1, args.samples, sampler.chunk_size, sampler.noise_dim, generator=generator)
            order = list(conditions) if i % 2 else list(conditions)[::-1]  # alternate who goes first
            steps = {name: run(batch, noise, conditions[name]) for name in order}
            fixed = steps[f"fixed N={args.samples}"][0]
            for name, (step, seconds) in steps.items():
                stats[name]["agree"] += int(step.selection.index[0] == fixed.selection.index[0])
                stats[name]["candidates"].append(step.num_candidates)
                stats[name]["seconds"].append(seconds)
            for n in first_n:
                pick = select(fixed.positives[:, :n], fixed.negatives[:, :n], knn_k=args.knn_k, top_m=args.top_m,
                              grounding_horizon=horizons[0], smoothness_horizon=horizons[1]).index
                first_n[n] += int(pick[0] == fixed.selection.index[0])

    count = len(observations)
    fixed_ms = 1000 * statistics.median(stats[f"fixed N={args.samples}"]["seconds"])
    header = f"{'':22} | {'agreement':>9} | {'mean candidates':>15} | {'ms per step':>11} | {'vs fixed':>8}"
    print(f"\n{header}\n{'-' * len(header)}")
    for name, row in stats.items():
        ms = 1000 * statistics.median(row["seconds"])
        print(f"{name:22} | {100 * row['agree'] / count:8.1f}% | {statistics.mean(row['candidates']):15.2f} | "
              f"{ms:11.0f} | {ms / fixed_ms:8.2f}")
    for n, agree in first_n.items():
        print(f"{f'first {n} (fixed N={n})':22} | {100 * agree / count:8.1f}% | {n:15.2f} | {'-':>11} | {'-':>8}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
