"""What the reports of pre-registered protocols share: loading an arm only once it has the protocol's number of
episodes (the stopping rule), Holm's adjustment, a paired success test as one line and as a verdict, and the
command line of a report script."""

from __future__ import annotations

import argparse
from collections.abc import Callable, Sequence
from pathlib import Path

from lerobot_sdn.reporting.paired import paired_values, success_pairs
from lerobot_sdn.reporting.runs import Run, load_run
from lerobot_sdn.reporting.statistics import wilson_interval

ALPHA = 0.05
"""Two-sided significance level of every pre-registered test."""


def complete_run(folder: Path, episodes: int, label: str) -> Run | None:
    """The merged arm in ``folder`` labelled ``label``, or ``None`` while it is missing or has another number of
    episodes than the protocol's ``episodes``."""
    if not (folder / "eval_info.json").is_file():
        return None
    run = load_run(folder, label=label)
    return run if run.overall["n_episodes"] == episodes else None


def holm(p_values: Sequence[float]) -> list[float]:
    """Holm-adjusted p-values, in the order given."""
    order = sorted(range(len(p_values)), key=lambda i: p_values[i])
    adjusted, running = [0.0] * len(p_values), 0.0
    for rank, i in enumerate(order):
        running = max(running, min(1.0, (len(p_values) - rank) * p_values[i]))
        adjusted[i] = running
    return adjusted


def success_line(arm: Run, reference: Run, p: float | None = None) -> str:
    """``arm`` vs ``reference`` on success over their common seeds: the paired difference with its interval, the
    discordant seeds and the exact McNemar p (and an adjusted ``p`` when given)."""
    pairs = success_pairs(arm, reference)
    mean, low, high = (100 * v for v in pairs.difference)
    p_text = f"p = {pairs.p_value:.3g}" + ("" if p is None else f", Holm-adjusted p = {p:.3g}")
    return (f"{arm.label} vs {reference.label}: {mean:+.1f} points [{low:+.1f}, {high:+.1f}], seeds +{pairs.won}/"
            f"-{pairs.lost} of {pairs.pairs}, exact McNemar {p_text}")


def success_rate(successes: int, episodes: int) -> str:
    """``10/100 (10.0% [5.5, 17.4])``: a success count with its rate and Wilson 95% interval."""
    low, high = wilson_interval(successes, episodes)
    return f"{successes}/{episodes} ({100 * successes / episodes:.1f}% [{100 * low:.1f}, {100 * high:.1f}])"


def common_seed_success(arm: Run, reference: Run) -> str:
    """Both arms' success on the seeds both ran, with Wilson intervals: what a paired difference between arms of
    different sizes (a 100-seed diagnostic against a 200-seed base) is a difference of."""
    treated, base = paired_values(arm, reference, "success")
    return (f"On the {len(base)} seeds both ran: {arm.label} {success_rate(int(sum(treated)), len(treated))}, "
            f"{reference.label} {success_rate(int(sum(base)), len(base))}")


def above(arm: Run, reference: Run, p: float | None = None) -> bool:
    """``arm`` succeeds more than ``reference``, significantly at ALPHA (on ``p`` when given)."""
    pairs = success_pairs(arm, reference)
    return pairs.won > pairs.lost and (pairs.p_value if p is None else p) < ALPHA


def report_main(report: Callable[[Path], str], description: str, argv: list[str] | None = None) -> int:
    """A report script's command line: ``report`` of ``--results`` (default ``docs/closed_loop_results``), printed
    and, with ``--out``, written."""
    parser = argparse.ArgumentParser(description=description, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--results", type=Path, default=Path("docs/closed_loop_results"))
    parser.add_argument("--out", type=Path, default=None, help="also write the report here")
    args = parser.parse_args(argv)
    text = report(args.results)
    print(text)
    if args.out is not None:
        args.out.write_text(text)
    return 0
