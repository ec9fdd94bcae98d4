"""Metrics of executed trajectories, of per-step latency and of SDN's per-step choices, as pure functions.

Executed actions are the ``(T, D)`` actions an episode sent to ``env.step``: after lerobot's postprocessor
(unnormalised, in the environment's action units, e.g. radians for ALOHA's joints) and up to and including
the step that ended the episode. With ``a[t]`` the action at control step ``t``:

- ``JerkRMS = sqrt(mean_t ||a[t+3] - 3 a[t+2] + 3 a[t+1] - a[t]||^2)`` over the ``T - 3`` windows, the norm
  taken over all ``D`` dimensions (the same :func:`lerobot_sdn.core.selection.jerk_rms` that stage 2 ranks with).
  Per control step it is in action units; multiplied by ``fps^3`` it is in action units per second cubed.
- ``ATV = mean_t sum_d |a[t+1, d] - a[t, d]|`` over the ``T - 1`` steps (the total variation of every
  dimension, summed over dimensions, per step). Multiplied by ``fps`` it is in action units per second.

Both are undefined (``None``) for episodes too short to hold one window (4 and 2 steps).
"""

from __future__ import annotations

from collections.abc import Sequence

import torch
from torch import Tensor

from lerobot_sdn.core.selection import jerk_rms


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
