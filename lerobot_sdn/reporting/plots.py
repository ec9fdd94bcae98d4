"""PNG plots of several runs: success with intervals, motion bars, paired motion differences, latency against N,
one candidate fan."""

from __future__ import annotations

import math
from collections import defaultdict
from collections.abc import Sequence
from pathlib import Path
from typing import Any

import matplotlib

matplotlib.use("Agg")  # files only, no display

import matplotlib.pyplot as plt

from lerobot_sdn.reporting.paired import paired_metric
from lerobot_sdn.reporting.runs import Run


def _save(figure: Any, path: Path) -> Path:
    figure.tight_layout()
    figure.savefig(path, dpi=120)
    plt.close(figure)
    return path


def _success_bars(axis: Any, runs: Sequence[Run]) -> None:
    """One bar per run: its overall success rate (%), the error bar its 95% Wilson interval."""
    rates = [run.overall["pc_success"] for run in runs]
    low = [rate - run.overall["pc_success_ci95"][0] for rate, run in zip(rates, runs, strict=True)]
    high = [run.overall["pc_success_ci95"][1] - rate for rate, run in zip(rates, runs, strict=True)]
    axis.bar([run.label for run in runs], rates, yerr=[low, high], capsize=4, color="tab:blue")


def plot_success(runs: Sequence[Run], path: Path) -> Path:
    """Overall success rate per run with its 95 % Wilson interval."""
    figure, axis = plt.subplots(figsize=(max(4, 1.2 * len(runs)), 3.5))
    _success_bars(axis, runs)
    axis.set_ylabel("success (%)")
    axis.set_ylim(0, 100)
    axis.set_title("Success rate, 95% Wilson interval")
    axis.tick_params(axis="x", rotation=30)
    return _save(figure, path)


def _mean_and_error(values: list[float]) -> tuple[float, float]:
    mean = sum(values) / len(values)
    if len(values) < 2:
        return mean, 0.0
    variance = sum((v - mean) ** 2 for v in values) / (len(values) - 1)
    return mean, math.sqrt(variance / len(values))


def plot_motion(runs: Sequence[Run], path: Path) -> Path:
    """JerkRMS and ATV of the executed actions per run: mean over episodes with its standard error."""
    figure, axes = plt.subplots(1, 2, figsize=(max(6, 2.2 * len(runs)), 3.5))
    for axis, (key, title) in zip(
        axes,
        (("jerk_rms_per_s3", "JerkRMS (action units / s³)"), ("atv_per_s", "ATV (action units / s)")),
        strict=True,
    ):
        labels, means, errors = [], [], []
        for run in runs:
            values = [e[key] for e in run.episodes if e[key] is not None]
            if values:
                mean, error = _mean_and_error(values)
                labels.append(run.label)
                means.append(mean)
                errors.append(error)
        axis.bar(labels, means, yerr=errors, capsize=4, color="tab:orange")
        axis.set_title(title)
        axis.tick_params(axis="x", rotation=30)
    return _save(figure, path)


def _paired_bars(axis: Any, others: Sequence[Run], reference: Run, key: str, name: str, scale: float = 1.0) -> None:
    """One bar per run of ``others``: its mean per-seed difference of ``key`` against ``reference`` (times
    ``scale``), the error bar its 95% interval."""
    deltas = [tuple(scale * v for v in paired_metric(run, reference, key) or (math.nan,) * 3) for run in others]
    axis.bar([run.label for run in others], [mean for mean, _, _ in deltas],
             yerr=[[mean - lo for mean, lo, _ in deltas], [hi - mean for mean, _, hi in deltas]], capsize=4)
    axis.axhline(0.0, color="black", linewidth=0.8)
    axis.set_ylabel(f"Δ{name} vs {reference.label} (95% CI)")


def plot_paired(runs: Sequence[Run], reference: Run, path: Path) -> Path:
    """Success per run with its Wilson interval; beside it the JerkRMS and ATV differences against ``reference``,
    paired per seed, with their 95% intervals."""
    figure, axes = plt.subplots(1, 3, figsize=(13, 3.4))
    _success_bars(axes[0], runs)
    axes[0].set_ylabel("success % (95% Wilson CI)")
    others = [run for run in runs if run is not reference]
    for axis, (key, name) in zip(axes[1:], (("jerk_rms", "JerkRMS"), ("atv", "ATV")), strict=True):
        _paired_bars(axis, others, reference, key, name)
    for axis in axes:
        axis.tick_params(axis="x", rotation=20)
    return _save(figure, path)


def _latency_bars(axis: Any, runs: Sequence[Run]) -> None:
    """Per run, what a replanning step costs: the median of policy step plus masking step, the error bar to its
    95th percentile, the masking step's median drawn inside."""
    labels = [run.label for run in runs]
    totals = [run.overall.get("total_latency") or {} for run in runs]
    p50 = [total.get("p50_ms") or 0.0 for total in totals]
    p95 = [total.get("p95_ms") or 0.0 for total in totals]
    masking = [(run.overall.get("masking_latency") or {}).get("p50_ms") or 0.0 for run in runs]
    axis.bar(labels, p50, yerr=[[0.0] * len(p50), [hi - mid for mid, hi in zip(p50, p95, strict=True)]],
             capsize=4, color="tab:green", label="policy + masking, p50 (bar to p95)")
    axis.bar(labels, masking, width=0.4, color="tab:gray", label="masking step, p50")
    axis.set_ylabel("ms per replanning step")
    axis.legend(fontsize=7)


def plot_comparison(runs: Sequence[Run], reference: Run, path: Path) -> Path:
    """``lerobot-sdn-compare``'s picture: success per run with its Wilson interval; the success, JerkRMS and ATV
    differences against ``reference`` paired per seed, with their 95% intervals; latency per replanning step."""
    figure, axes = plt.subplots(1, 5, figsize=(21, 3.8))
    _success_bars(axes[0], runs)
    axes[0].set_ylabel("success % (95% Wilson CI)")
    axes[0].set_ylim(0, 100)
    others = [run for run in runs if run is not reference]
    _paired_bars(axes[1], others, reference, "success", "success pp", scale=100.0)
    for axis, (key, name) in zip(axes[2:4], (("jerk_rms", "JerkRMS"), ("atv", "ATV")), strict=True):
        _paired_bars(axis, others, reference, key, name)
    _latency_bars(axes[4], runs)
    for axis in axes:
        axis.tick_params(axis="x", rotation=20)
    return _save(figure, path)


def plot_latency_vs_n(runs: Sequence[Run], path: Path) -> Path:
    """Median latency per replanning step against the candidates per step, one line per method (adaptive N a
    line of its own, at the mean candidates it sampled); the bar reaches the 95th percentile."""
    by_method: dict[str, list[tuple[float, float, float]]] = defaultdict(list)
    for run in runs:
        latency = run.overall["latency"]
        if latency and latency["n"]:
            method, n = run.method, run.num_candidates
            if run.adaptive:
                method, n = f"{method} adaptive", run.overall["mean_candidates"]
            by_method[method].append((n, latency["p50_ms"], latency["p95_ms"]))
    figure, axis = plt.subplots(figsize=(5, 3.5))
    for method, points in sorted(by_method.items()):
        points.sort()
        n, p50, p95 = zip(*points, strict=True)
        axis.errorbar(
            n,
            p50,
            yerr=[[0] * len(p50), [hi - mid for mid, hi in zip(p50, p95, strict=True)]],
            marker="o",
            capsize=4,
            label=method,
        )
    if not by_method:
        axis.text(0.5, 0.5, "no run recorded latency", ha="center", va="center", transform=axis.transAxes)
    else:
        axis.legend()
    axis.set_xlabel("candidates per step (N)")
    axis.set_ylabel("latency per replanning step (ms)")
    axis.set_title("Latency: median, bar to p95")
    return _save(figure, path)


def plot_candidate_fan(fan: dict[str, Any], dim: int, path: Path, title: str) -> Path:
    """All candidates of one replanning step along one action dimension, the executed chunk highlighted."""
    width = len(fan["chunk"][0])
    if not -width <= dim < width:
        raise ValueError(f"--fan-dim {dim} is outside the {width} action dimensions")
    figure, axis = plt.subplots(figsize=(6, 3.5))
    for i, candidate in enumerate(fan["positives"]):
        axis.plot(
            [row[dim] for row in candidate],
            color="0.6",
            lw=1,
            label="candidates (real obs.)" if i == 0 else None,
        )
    for i, candidate in enumerate(fan["negatives"] or []):
        axis.plot(
            [row[dim] for row in candidate],
            color="tab:red",
            lw=0.8,
            ls="--",
            alpha=0.6,
            label="candidates (negative obs.)" if i == 0 else None,
        )
    axis.plot([row[dim] for row in fan["chunk"]], color="tab:blue", lw=2.5, label="executed chunk")
    axis.set_xlabel("chunk step")
    axis.set_ylabel(f"action dim {dim}")
    axis.set_title(f"{title}\n{fan['space']}", fontsize=9)
    axis.legend(fontsize=7)
    return _save(figure, path)


def plot_training_curve(rows: Sequence[dict[str, float]], path: Path) -> Path:
    """Training loss (log scale) and learning rate against the step (rows of
    :func:`lerobot_sdn.experiments.closed_loop.training_curve`)."""
    figure, axis = plt.subplots(figsize=(7, 3.4))
    axis.semilogy([r["step"] for r in rows], [r["loss"] for r in rows], label="loss")
    axis.set_xlabel("step")
    axis.set_ylabel("training loss (log)")
    lr_axis = axis.twinx()
    lr_axis.plot([r["step"] for r in rows], [r["lr"] for r in rows], color="tab:orange", label="lr")
    lr_axis.set_ylabel("learning rate")
    return _save(figure, path)
