"""Statistics of paired evaluations, as pure functions: Wilson intervals of success rates, paired differences,
the exact McNemar test, its power and the smallest difference it detects."""

from __future__ import annotations

import math
import statistics
from collections.abc import Sequence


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
