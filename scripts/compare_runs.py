#!/usr/bin/env python
"""Compare lerobot-eval runs (one per method): a markdown table in the paper's layout and PNG plots.

Each RUN is a lerobot-eval ``--output_dir`` written with lerobot_sdn installed, optionally named as
``LABEL=DIR`` (default label: the run's method, e.g. ``base``, ``cfg``, ``sdn N=12``). Writes into ``--out``:

    comparison.md        success per task (method rows, task columns, mean, delta vs base) and a motion /
                         latency table (success with 95% CI, JerkRMS, ATV, latency p50/p95)
    success.png          success rate per run with 95% Wilson intervals
    motion.png           JerkRMS and ATV of the executed actions, mean over episodes with standard errors
    latency_vs_n.png     latency per replanning step against the candidates per step, one line per method
    candidate_fan.png    one replanning step's candidates along one action dimension, executed chunk
                         highlighted

Example::

    python scripts/compare_runs.py base=outputs/eval_base outputs/eval_sdn --out outputs/comparison
"""

from __future__ import annotations

import argparse
import sys
from collections import Counter
from pathlib import Path

from lerobot_sdn.reporting.plots import plot_candidate_fan, plot_latency_vs_n, plot_motion, plot_success
from lerobot_sdn.reporting.runs import Run, load_run, pick_base
from lerobot_sdn.reporting.tables import motion_table, success_table


def parse_run(spec: str) -> Run:
    label, sep, folder = spec.partition("=")
    return load_run(Path(folder), label) if sep else load_run(Path(spec))


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(
        description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter
    )
    parser.add_argument("runs", nargs="+", metavar="RUN", help="[LABEL=]DIR of a lerobot-eval run")
    parser.add_argument("--out", type=Path, required=True, help="folder for comparison.md and the PNGs")
    parser.add_argument(
        "--base", help="label of the reference run (default: the only 'base' run, else the first)"
    )
    parser.add_argument(
        "--fan-run",
        help="label of the run whose candidate fan is drawn (default: the first "
        "run with more than one candidate)",
    )
    parser.add_argument("--fan-dim", type=int, default=0, help="action dimension of the fan plot")
    args = parser.parse_args(argv)

    runs = [parse_run(spec) for spec in args.runs]
    repeated = [label for label, count in Counter(run.label for run in runs).items() if count > 1]
    if repeated:
        parser.error(f"several runs are labelled {repeated}: name them as LABEL=DIR")
    base = pick_base(runs, args.base)
    args.out.mkdir(parents=True, exist_ok=True)

    report = (
        f"# Comparison (base: {base.label})\n\n## Success rate (%)\n\n{success_table(runs, base)}\n\n"
        f"## Motion and latency\n\n{motion_table(runs, base)}\n"
    )
    (args.out / "comparison.md").write_text(report)
    print(report)
    written = [
        args.out / "comparison.md",
        plot_success(runs, args.out / "success.png"),
        plot_motion(runs, args.out / "motion.png"),
        plot_latency_vs_n(runs, args.out / "latency_vs_n.png"),
    ]

    with_fan = [
        run
        for run in runs
        if run.fan is not None
        and (args.fan_run is None and len(run.fan["positives"]) > 1 or run.label == args.fan_run)
    ]
    if with_fan:
        run = with_fan[0]
        title = f"{run.label}: candidates at step {run.fan['step']}, dim {args.fan_dim}"
        written.append(plot_candidate_fan(run.fan, args.fan_dim, args.out / "candidate_fan.png", title))
    else:
        print(
            "no candidate fan drawn: no run recorded one with several candidates"
            + (f" under the label {args.fan_run!r}" if args.fan_run else ""),
            file=sys.stderr,
        )
    print("wrote " + ", ".join(str(path) for path in written))
    return 0


if __name__ == "__main__":
    sys.exit(main())
