"""Markdown tables of several runs, in the paper's layout: one row per method, one column per task."""

from __future__ import annotations

from collections.abc import Sequence

from lerobot_sdn.reporting.runs import Run


def task_names(runs: Sequence[Run]) -> list[str]:
    """Every task of the runs, in the order they first appear."""
    names: list[str] = []
    for run in runs:
        names += [task.name for task in run.tasks if task.name not in names]
    return names


def mean_success(run: Run, tasks: Sequence[str]) -> float | None:
    """Mean over ``tasks`` of the run's per-task success rate (%), ``None`` if the run lacks one of them."""
    rates = {task.name: task.pc_success for task in run.tasks}
    if any(name not in rates for name in tasks):
        return None
    return sum(rates[name] for name in tasks) / len(tasks)


def _row(cells: Sequence[str]) -> str:
    return "| " + " | ".join(cells) + " |"


def _table(header: Sequence[str], rows: Sequence[Sequence[str]]) -> str:
    lines = [_row(header), _row(["---"] * len(header)), *(_row(row) for row in rows)]
    return "\n".join(lines)


def _num(value: float | None, spec: str) -> str:
    return "-" if value is None else format(value, spec)


def _delta(value: float | None, base: float | None, spec: str = "+.1f") -> str:
    return "-" if value is None or base is None else format(value - base, spec)


def _relative(value: float | None, base: float | None) -> str:
    return "-" if value is None or not base else f"{100 * (value - base) / base:+.1f}%"


def success_table(runs: Sequence[Run], base: Run) -> str:
    """Success rate (%) per task, the mean over tasks, and the mean's difference to ``base`` (points)."""
    tasks = task_names(runs)
    base_mean = mean_success(base, tasks)
    rows = []
    for run in runs:
        rates = {task.name: task.pc_success for task in run.tasks}
        mean = mean_success(run, tasks)
        delta = "(base)" if run is base else _delta(mean, base_mean)
        rows.append([run.label, *(_num(rates.get(name), ".1f") for name in tasks), _num(mean, ".1f"), delta])
    return _table(["Method", *tasks, "Mean", "Δ vs base"], rows)


def motion_table(runs: Sequence[Run], base: Run) -> str:
    """Success with its 95 % interval, JerkRMS and ATV of the executed actions (per second, relative change to
    ``base``), and latency per replanning step."""
    rows = []
    for run in runs:
        o, b = run.overall, base.overall
        low, high = o["pc_success_ci95"]
        latency = o["latency"] or {}
        rows.append(
            [
                run.label,
                run.candidates,
                f"{_num(o['pc_success'], '.1f')} [{low:.1f}, {high:.1f}]",
                str(o["n_episodes"]),
                _num(o["jerk_rms_per_s3"], ".4g"),
                "(base)" if run is base else _relative(o["jerk_rms_per_s3"], b["jerk_rms_per_s3"]),
                _num(o["atv_per_s"], ".4g"),
                "(base)" if run is base else _relative(o["atv_per_s"], b["atv_per_s"]),
                _num(latency.get("p50_ms"), ".1f"),
                _num(latency.get("p95_ms"), ".1f"),
            ]
        )
    return _table(
        [
            "Method",
            "N",
            "Success % [95% CI]",
            "Episodes",
            "JerkRMS (/s³)",
            "Δ",
            "ATV (/s)",
            "Δ",
            "Latency p50 (ms)",
            "p95 (ms)",
        ],
        rows,
    )
