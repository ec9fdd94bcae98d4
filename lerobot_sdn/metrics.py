"""Metrics of executed trajectories and of SDN's per-step choices, as pure functions.

Executed actions are the ``(T, D)`` actions an episode sent to ``env.step``: after lerobot's postprocessor
(unnormalised, in the environment's action units, e.g. radians for ALOHA's joints) and up to and including
the step that ended the episode. With ``a[t]`` the action at control step ``t``:

- ``JerkRMS = sqrt(mean_t ||a[t+3] - 3 a[t+2] + 3 a[t+1] - a[t]||^2)`` over the ``T - 3`` windows, the norm
  taken over all ``D`` dimensions (the same :func:`lerobot_sdn.selection.jerk_rms` that stage 2 ranks with).
  Per control step it is in action units; multiplied by ``fps^3`` it is in action units per second cubed.
- ``ATV = mean_t sum_d |a[t+1, d] - a[t, d]|`` over the ``T - 1`` steps (the total variation of every
  dimension, summed over dimensions, per step). Multiplied by ``fps`` it is in action units per second.

Both are undefined (``None``) for episodes too short to hold one window (4 and 2 steps).
"""

from __future__ import annotations

import math
import statistics
from collections.abc import Sequence

import torch
from torch import Tensor

from lerobot_sdn.selection import jerk_rms


def trajectory_jerk_rms(actions: Tensor) -> float | None:
    """JerkRMS of executed actions ``(T, D)`` per control step, ``None`` when ``T < 4``."""
    _check_trajectory(actions)
    return None if actions.shape[0] < 4 else float(jerk_rms(actions))


def action_total_variation(actions: Tensor) -> float | None:
    """ATV of executed actions ``(T, D)`` per control step, ``None`` when ``T < 2``."""
    _check_trajectory(actions)
    if actions.shape[0] < 2:
        return None
    return float(actions.float().diff(dim=0).abs().sum(-1).mean())


def per_second(value: float | None, fps: float | None, order: int) -> float | None:
    """A per-control-step derivative metric of ``order`` in per-second units: ``value * fps^order``."""
    return None if value is None or fps is None else value * fps**order


def _check_trajectory(actions: Tensor) -> None:
    if actions.ndim != 2:
        raise ValueError(f"executed actions must have shape (T, D), got {tuple(actions.shape)}")


def latency_summary(seconds: Sequence[float]) -> dict[str, float | int | None]:
    """Mean, median and 95th percentile in milliseconds of per-step latencies (linear interpolation)."""
    if not seconds:
        return {"n": 0, "mean_ms": None, "p50_ms": None, "p95_ms": None}
    ms = torch.tensor(seconds, dtype=torch.float64) * 1000
    return {
        "n": len(seconds),
        "mean_ms": float(ms.mean()),
        "p50_ms": float(ms.quantile(0.5)),
        "p95_ms": float(ms.quantile(0.95)),
    }


def grounding_margin(grounding: Tensor, index: Tensor) -> Tensor:
    """``(B,)`` grounding score of the chosen candidate minus the mean score of the ``N - 1`` rejected ones.

    Args:
        grounding: ``(B, N)`` stage-1 scores (higher is better grounded), ``N >= 2``.
        index: ``(B,)`` the chosen candidate.
    """
    b, n = grounding.shape
    if n < 2:
        raise ValueError(f"a margin needs rejected candidates: N >= 2, got {n}")
    chosen = grounding[torch.arange(b, device=grounding.device), index]
    return chosen - (grounding.sum(-1) - chosen) / (n - 1)


def candidate_spread(candidates: Tensor) -> Tensor:
    """``(B,)`` spread of candidates ``(B, N, L, D)``: the standard deviation over the ``N`` candidates of
    each chunk element (population form, 0 for one candidate), averaged over the ``L * D`` elements."""
    if candidates.ndim != 4:
        raise ValueError(f"candidates must have shape (B, N, L, D), got {tuple(candidates.shape)}")
    return candidates.float().std(dim=1, correction=0).mean(dim=(1, 2))


def mean_of(values: Sequence[float | bool | None]) -> float | None:
    """Mean of the defined values (``None`` entries left out), ``None`` when none is defined."""
    defined = [float(v) for v in values if v is not None]
    return sum(defined) / len(defined) if defined else None


def wilson_interval(successes: int, trials: int, z: float = 1.96) -> tuple[float, float]:
    """Wilson score interval of a success rate (95 % for ``z=1.96``); ``(0, 1)`` without trials."""
    if not 0 <= successes <= trials:
        raise ValueError(f"successes must be in [0, trials], got {successes} of {trials}")
    if trials == 0:
        return 0.0, 1.0
    p = successes / trials
    centre = (p + z * z / (2 * trials)) / (1 + z * z / trials)
    half = z / (1 + z * z / trials) * math.sqrt(p * (1 - p) / trials + z * z / (4 * trials * trials))
    return max(0.0, centre - half), min(1.0, centre + half)


def paired_difference(treated: Sequence[float], base: Sequence[float], z: float = 1.96) -> tuple[float, float, float]:
    """Mean of the per-seed differences ``treated - base`` and its normal-approximation interval
    ``mean -+ z * sd / sqrt(n)`` (same seeds, same order; at least two)."""
    if len(treated) != len(base) or len(base) < 2:
        raise ValueError(f"paired_difference needs two equal-length sequences of >= 2 values, got {len(treated)} "
                         f"and {len(base)}")
    diffs = [float(t) - float(b) for t, b in zip(treated, base)]
    mean = statistics.fmean(diffs)
    half = z * statistics.stdev(diffs) / math.sqrt(len(diffs))
    return mean, mean - half, mean + half


def mcnemar_exact(won: int, lost: int) -> float:
    """Two-sided exact McNemar p-value of paired binary outcomes: ``won`` pairs where only the treated arm
    succeeded, ``lost`` where only the base did (the binomial test of ``won`` out of ``won + lost`` against 1/2;
    1.0 without discordant pairs)."""
    if won < 0 or lost < 0:
        raise ValueError(f"discordant pair counts must be >= 0, got {won} and {lost}")
    n = won + lost
    tail = sum(math.comb(n, i) for i in range(min(won, lost) + 1)) / 2**n
    return min(1.0, 2 * tail)


def mcnemar_power(pairs: int, discordance: float, difference: float, alpha: float = 0.05) -> float:
    """Power of :func:`mcnemar_exact` at level ``alpha`` for ``pairs`` paired episodes, when a share
    ``discordance`` of the pairs is discordant and the treated arm's success rate exceeds the base's by
    ``difference`` (so a discordant pair is a win with probability ``1/2 + difference / (2 discordance)``).

    Exact: the number of discordant pairs is binomial, and given it the wins are binomial."""
    if not 0 < discordance <= 1 or abs(difference) > discordance:
        raise ValueError(f"need 0 < discordance <= 1 and |difference| <= discordance, got {discordance}, "
                         f"{difference}")
    win = 0.5 + difference / (2 * discordance)
    power = 0.0
    for n in range(pairs + 1):
        # mcnemar_exact(w, n - w) grows with min(w, n - w), so the test rejects on two tails min(w, n - w) <= c;
        # c is found on the running sum of C(n, i), the same integers mcnemar_exact divides by 2^n
        tail, c = 0, -1
        while c + 1 < n - c - 1:
            wider = tail + math.comb(n, c + 1)
            if 2 * wider / 2**n >= alpha:
                break
            tail, c = wider, c + 1
        rejected = sum(math.comb(n, w) * (win**w * (1 - win) ** (n - w) + win ** (n - w) * (1 - win) ** w)
                       for w in range(c + 1))
        power += math.comb(pairs, n) * discordance**n * (1 - discordance) ** (pairs - n) * rejected
    return power


def minimum_detectable_difference(pairs: int, discordance: float, power: float = 0.8, alpha: float = 0.05,
                                  tolerance: float = 1e-4) -> float | None:
    """The smallest success difference (a share, within ``tolerance``) that :func:`mcnemar_exact` at level
    ``alpha`` detects with probability ``power`` over ``pairs`` pairs of which a share ``discordance`` is
    discordant; ``None`` when not even ``difference = discordance`` (every discordant pair a win) reaches it."""
    if not 0 < power < 1:
        raise ValueError(f"power must be in (0, 1), got {power}")
    if mcnemar_power(pairs, discordance, discordance, alpha) < power:
        return None
    low, high = 0.0, discordance  # power(low) < power <= power(high); the power grows with the difference
    while high - low > tolerance:
        middle = (low + high) / 2
        low, high = (low, middle) if mcnemar_power(pairs, discordance, middle, alpha) >= power else (middle, high)
    return high
