"""Markdown tables of several runs: in the paper's layout (one row per method, one column per task), and paired
seed by seed with a reference arm (the closed-loop experiment's arms, all run with the same ``--seed``)."""

from __future__ import annotations

from collections.abc import Sequence

from lerobot_sdn.reporting.paired import paired_metric, success_pairs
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


def _interval(values: tuple[float, float, float] | None, spec: str, scale: float = 1.0) -> str:
    if values is None:
        return "-"
    mean, low, high = (scale * value for value in values)
    return f"{mean:{spec}} [{low:{spec}}, {high:{spec}}]"


def paired_table(runs: Sequence[Run], reference: Run) -> str:
    """Success with its Wilson interval and, paired per seed with ``reference`` (see
    :mod:`lerobot_sdn.reporting.paired`): the success difference (points, 95% interval, seeds won and lost, exact
    McNemar p) and the JerkRMS and ATV differences of the executed actions (95% intervals)."""
    rows = []
    for run in runs:
        o = run.overall
        low, high = o["pc_success_ci95"]
        cells = ["(reference)"] * 3
        if run is not reference:
            success = success_pairs(run, reference)
            cells = [
                f"{_interval(success.difference, '+.1f', 100.0)} (+{success.won}/-{success.lost} of "
                f"{success.pairs}, McNemar p={success.p_value:.3g})",
                _interval(paired_metric(run, reference, "jerk_rms"), "+.4f"),
                _interval(paired_metric(run, reference, "atv"), "+.4f"),
            ]
        rows.append([run.label, str(o["n_episodes"]), f"{o['pc_success']:.1f} [{low:.1f}, {high:.1f}]", cells[0],
                     _num(run.avg_max_reward, ".2f"), _num(o["jerk_rms"], ".4f"), cells[1], _num(o["atv"], ".4f"),
                     cells[2]])
    name = reference.label
    return _table(["condition", "episodes", "success % [95% Wilson CI]",
                   f"Δsuccess pp vs {name} [95% CI] (seeds won/lost, McNemar p)", "avg max reward", "JerkRMS",
                   f"ΔJerkRMS vs {name} [95% CI]", "ATV", f"ΔATV vs {name} [95% CI]"], rows)


def cost_table(runs: Sequence[Run], wall_s: dict[str, float] | None = None) -> str:
    """Per run: candidates per step, latency per replanning step (p50, p95), SDN's diagnostics (mean grounding
    margin, share of steps where stage 1 changed the pick, candidate spread) and, when given per label, the
    run's wall seconds."""
    rows = []
    for run in runs:
        o, latency = run.overall, run.overall["latency"] or {}
        changed = o["stage1_changed_rate"]
        rows.append([run.label, run.candidates, _num(latency.get("p50_ms"), ".0f"), _num(latency.get("p95_ms"), ".0f"),
                     _num(o["grounding_margin"], ".4f"), _num(None if changed is None else 100 * changed, ".1f"),
                     _num(o["candidate_spread"], ".4f"), _num((wall_s or {}).get(run.label), ".0f")])
    return _table(["condition", "N", "latency p50 (ms)", "p95 (ms)", "grounding margin", "stage 1 changed the pick %",
                   "candidate spread", "wall s"], rows)


def detectability_lines(runs: Sequence[Run], reference: Run, power: float = 0.8, alpha: float = 0.05) -> list[str]:
    """One sentence per run against ``reference``: the discordance observed, and the smallest success difference
    the exact McNemar test would detect at that discordance with ``power``."""
    lines = []
    for run in runs:
        if run is reference:
            continue
        success = success_pairs(run, reference)
        head = (f"{run.label} vs {reference.label}: {success.won + success.lost} of {success.pairs} seeds discordant "
                f"({100 * success.discordance:.1f}%)")
        detectable = success.detectable_difference(power, alpha)
        if detectable is None:
            lines.append(f"{head}; no difference is detectable with {power:.0%} power at alpha {alpha:g}")
        else:
            lines.append(f"{head}; at that discordance the exact McNemar test (alpha {alpha:g}) detects a difference "
                         f"of {100 * detectable:.1f} points with {power:.0%} power")
    return lines


def paired_report(runs: Sequence[Run], reference: Run, wall_s: dict[str, float] | None = None) -> str:
    """``runs`` paired per seed with ``reference`` (one of them): outcomes (:func:`paired_table`), what the
    McNemar test could detect at the discordance observed (:func:`detectability_lines`), and costs
    (:func:`cost_table`, with each label's wall seconds when given)."""
    lines = [paired_table(runs, reference), "", *(f"- {line}" for line in detectability_lines(runs, reference)), "",
             cost_table(runs, wall_s)]
    return "\n".join(lines)


def latency_table(runs: Sequence[Run]) -> str:
    """Per run, per replanning step: candidates sampled, the policy step's latency (p50, p95), the object-masking
    step's (mean, p95; ``-`` without one) and their sum, what a user waits for a chunk (p50, p95)."""
    rows = []
    for run in runs:
        o = run.overall
        policy, masking, total = (o.get(key) or {} for key in ("latency", "masking_latency", "total_latency"))
        rows.append([run.label, run.candidates, _num(policy.get("p50_ms"), ".1f"), _num(policy.get("p95_ms"), ".1f"),
                     _num(masking.get("mean_ms"), ".1f"), _num(masking.get("p95_ms"), ".1f"),
                     _num(total.get("p50_ms"), ".1f"), _num(total.get("p95_ms"), ".1f")])
    return _table(["condition", "candidates per step", "policy p50 (ms)", "policy p95 (ms)", "masking mean (ms)",
                   "masking p95 (ms)", "total p50 (ms)", "total p95 (ms)"], rows)
