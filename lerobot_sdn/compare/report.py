"""The comparison's report: ``report.md`` (what ran, the arms paired per seed with the first one, costs and
latency with the masking step) and ``report.png`` beside it, from each arm's merged ``eval_info.json``, with the
project's reporting code (:mod:`lerobot_sdn.reporting`)."""

from __future__ import annotations

import json
import shlex
from pathlib import Path

from lerobot_sdn.compare.arms import Arm
from lerobot_sdn.compare.config import CompareConfig
from lerobot_sdn.evaluation.parts import RUN_META
from lerobot_sdn.reporting.plots import plot_comparison
from lerobot_sdn.reporting.runs import Run, load_run
from lerobot_sdn.reporting.tables import latency_table, paired_report

REPORT = "report.md"
PICTURE = "report.png"


def arm_runs(arms: list[Arm], output_dir: Path) -> list[Run]:
    """Each arm's merged run, labelled as ``--arms`` names it."""
    return [load_run(output_dir / arm.folder, label=arm.label) for arm in arms]


def report_text(runs: list[Run], config: CompareConfig, command: list[str], n_shards: int) -> str:
    """The markdown report; ``runs[0]`` is the reference."""
    reference = runs[0]
    wall = {run.label: json.loads((run.folder / RUN_META).read_text())["wall_s"] for run in runs}
    last = config.seed + config.n_episodes - 1
    return "\n".join([
        f"# Comparison: {', '.join(run.label for run in runs)}",
        "",
        f"`{shlex.join(['lerobot-sdn-compare', *command])}`",
        "",
        f"{config.n_episodes} episodes per arm on seeds {config.seed}-{last}, the same scenes for every arm, each "
        f"episode seeded by its own seed; {n_shards} shards of up to {config.shard_size} seeds. Differences are "
        f"paired per seed with {reference.label}; wall s is the sum of an arm's shards.",
        "",
        "## Outcomes, smoothness and cost",
        "",
        paired_report(runs, reference, wall),
        "",
        "## Latency per replanning step: the policy, the object-masking step, and what a user waits for a chunk",
        "",
        latency_table(runs),
        "",
        f"![comparison]({PICTURE})",
        "",
    ])


def write_report(arms: list[Arm], config: CompareConfig, command: list[str], n_shards: int) -> Path:
    """``report.md`` and ``report.png`` in ``--output_dir``; returns the markdown's path."""
    runs = arm_runs(arms, config.output_dir)
    path = config.output_dir / REPORT
    path.write_text(report_text(runs, config, command, n_shards))
    plot_comparison(runs, runs[0], config.output_dir / PICTURE)
    return path
