#!/usr/bin/env python
"""Synthetic check of the paper's Theorem 2: SDN's chance of executing the failure mode falls as N grows.

A known mixture policy stands in for the VLA. Each candidate's noise ``(u, eps)`` decides its mode and its
shape: with probability ``p_fail`` (``u < p_fail``) the real-observation chunk follows the failure mode, a
spurious behaviour that does not depend on the task objects, otherwise the expert mode, which reaches for
them. Without the objects (the negative, object-masked observation) the policy can only produce the failure
behaviour, so with the same noise a failure-mode candidate stays within ``offset`` of its negative twin while
an expert candidate is a whole mode away. The failure mode is also the smoother one (``failure_noise <
expert_noise``), so smoothness alone prefers it: only grounding can avoid it.

    expert(t)  = (t * separation, 0)            + expert_noise  * walk(eps)
    failure(t) = (0, t * separation / 2)        + failure_noise * walk(eps) + offset
    negative   = (0, t * separation / 2)        + failure_noise * walk(eps)
    walk(eps)  = cumsum_t(eps) / sqrt(L),  t in [0, 1] over L steps, eps ~ N(0, I)

For every N, ``trials`` independent replanning steps run :func:`lerobot_sdn.core.selection.select` (paper score,
stage 1 then 2, ``knn_k = min(6, max(1, N // 2))``, ``top_m = max(1, N // 4)``: the defaults 6 and 3 at
N = 12). The table reports how often the chosen candidate is a failure for SDN, for the plain sampler (one
noise), for stage 2 alone, and ``p_fail^N``, the chance that all N candidates are failures (no selection can
avoid it then).

    python scripts/theorem2_check.py [--trials 2000] [--n 2 4 8 12 24] [--plot theorem2.png]
"""

from __future__ import annotations

import argparse
import math
import sys
from dataclasses import dataclass

import torch
from torch import Tensor

from lerobot_sdn.core.selection import select


@dataclass
class MixturePolicy:
    """The synthetic policy's parameters (see the module docstring)."""

    p_fail: float = 0.4
    """Probability that a candidate follows the failure mode."""
    separation: float = 1.0
    """Distance the expert mode travels towards the object over the chunk."""
    expert_noise: float = 0.4
    """Scale of the expert mode's random walk."""
    failure_noise: float = 0.3
    """Scale of the failure mode's random walk (smaller: the failure mode is smoother)."""
    offset: float = 0.1
    """How far a failure-mode candidate is from its negative twin, per element."""
    steps: int = 8
    """L, chunk length."""
    dims: int = 2
    """D, action dimensions."""

    def candidates(self, trials: int, n: int, generator: torch.Generator) -> tuple[Tensor, Tensor, Tensor]:
        """``(positives, negatives, is_failure)``: ``(trials, n, L, D)`` chunks and ``(trials, n)`` modes."""
        u = torch.rand(trials, n, generator=generator)
        eps = torch.randn(trials, n, self.steps, self.dims, generator=generator)
        walk = eps.cumsum(dim=2) / math.sqrt(self.steps)
        t = torch.linspace(0, 1, self.steps)[:, None]
        expert_mean = torch.cat([t * self.separation, torch.zeros_like(t)], dim=-1)
        failure_mean = torch.cat([torch.zeros_like(t), t * self.separation / 2], dim=-1)
        is_failure = u < self.p_fail
        negatives = failure_mean + self.failure_noise * walk
        positives = torch.where(
            is_failure[..., None, None], negatives + self.offset, expert_mean + self.expert_noise * walk
        )
        return positives, negatives, is_failure


@dataclass
class Rates:
    """Failure pick rates at one N."""

    n: int
    sdn: float
    plain: float
    smoothness_only: float
    all_failures: float
    """Fraction of trials whose N candidates were all failures (SDN's rate cannot be lower)."""
    bound: float
    """``p_fail^N``, the expectation of ``all_failures``."""


def sdn_settings(n: int) -> tuple[int, int]:
    """``(knn_k, top_m)`` used at N candidates."""
    return min(6, max(1, n // 2)), max(1, n // 4)


def failure_pick_rates(policy: MixturePolicy, ns: list[int], trials: int, seed: int = 0) -> list[Rates]:
    """Rates for every N in ``ns``, each from ``trials`` fresh replanning steps."""
    generator = torch.Generator().manual_seed(seed)
    rows = []
    for n in ns:
        if n < 2:
            raise ValueError(f"SDN compares candidates: N >= 2, got {n}")
        positives, negatives, is_failure = policy.candidates(trials, n, generator)
        knn_k, top_m = sdn_settings(n)
        trial = torch.arange(trials)
        chosen = select(positives, negatives, stages="full", knn_k=knn_k, top_m=top_m).index
        smoothest = select(positives, None, stages="smoothness").index
        rows.append(
            Rates(
                n=n,
                sdn=is_failure[trial, chosen].float().mean().item(),
                plain=is_failure[:, 0].float().mean().item(),
                smoothness_only=is_failure[trial, smoothest].float().mean().item(),
                all_failures=is_failure.all(dim=1).float().mean().item(),
                bound=policy.p_fail**n,
            )
        )
    return rows


def format_table(rows: list[Rates], trials: int) -> str:
    """Markdown table of the rates."""
    lines = [
        "| N | knn_k / top_m | SDN | plain sampler | stage 2 alone | all N failures | p_fail^N |",
        "| --- | --- | --- | --- | --- | --- | --- |",
    ]
    for r in rows:
        k, m = sdn_settings(r.n)
        lines.append(
            f"| {r.n} | {k} / {m} | {r.sdn:.4f} | {r.plain:.4f} | {r.smoothness_only:.4f} | "
            f"{r.all_failures:.4f} | {r.bound:.4f} |"
        )
    return "\n".join(lines) + f"\n\nFailure pick rate over {trials} trials per N."


def plot(rows: list[Rates], path: str) -> None:
    """Rates against N on a log scale."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    figure, axis = plt.subplots(figsize=(5, 3.5))
    ns = [r.n for r in rows]
    for key, label in (
        ("sdn", "SDN"),
        ("plain", "plain sampler"),
        ("smoothness_only", "stage 2 alone"),
        ("bound", "p_fail^N"),
    ):
        axis.plot(ns, [max(getattr(r, key), 1e-4) for r in rows], marker="o", label=label)
    axis.set_yscale("log")
    axis.set_xlabel("N (candidates per step)")
    axis.set_ylabel("failure pick rate (floor 1e-4)")
    axis.set_title("Synthetic Theorem-2 check")
    axis.legend(fontsize=8)
    figure.tight_layout()
    figure.savefig(path, dpi=120)
    plt.close(figure)


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(
        description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter
    )
    parser.add_argument("--trials", type=int, default=2000, help="replanning steps per N")
    parser.add_argument("--n", type=int, nargs="+", default=[2, 4, 8, 12, 24], help="values of N")
    parser.add_argument("--seed", type=int, default=0)
    parser.add_argument("--plot", help="write the rates against N to this PNG")
    args = parser.parse_args(argv)
    torch.set_num_threads(1)
    rows = failure_pick_rates(MixturePolicy(), args.n, args.trials, args.seed)
    print(format_table(rows, args.trials))
    if args.plot:
        plot(rows, args.plot)
        print(f"wrote {args.plot}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
