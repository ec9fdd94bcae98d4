"""One lerobot-eval output folder, read back as what the comparison needs."""

from __future__ import annotations

import json
from collections import Counter
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from lerobot_sdn.evaluation.lerobot_eval_hook import FAN_FILE


@dataclass
class TaskResult:
    """Success counts of one task of a run.

    Attributes:
        name: the task's column: its group, or ``<group>_<task_id>`` when the group has several tasks.
        n_episodes: episodes evaluated.
        n_successes: successful episodes.
    """

    name: str
    n_episodes: int
    n_successes: int

    @property
    def pc_success(self) -> float:
        return 100 * self.n_successes / self.n_episodes


@dataclass
class Run:
    """A lerobot-eval run with the plugin's metrics.

    Attributes:
        label: the run's row name.
        folder: the ``--output_dir`` it was read from.
        tasks: per-task success, in lerobot's order.
        overall: ``overall.sdn_metrics`` of ``eval_info.json`` (aggregates and the ``run`` description).
        episodes: every episode's metrics row, all tasks.
        fan: the ``sdn_candidate_fan.json`` contents, or ``None``.
        avg_max_reward: lerobot's mean over episodes of the highest reward reached (on ALOHA the stage of the
            task an episode got to), or ``None`` when the file lacks it.
    """

    label: str
    folder: Path
    tasks: list[TaskResult]
    overall: dict[str, Any]
    episodes: list[dict[str, Any]]
    fan: dict[str, Any] | None
    avg_max_reward: float | None = None

    @property
    def method(self) -> str:
        return self.overall["run"]["method"]

    @property
    def num_candidates(self) -> int:
        """Candidates per step; with adaptive N the most a step samples (see :attr:`candidates`)."""
        return self.overall["run"]["num_candidates"]

    @property
    def adaptive(self) -> bool:
        return self.overall["run"].get("adaptive", False)  # runs from before adaptive N have no key

    @property
    def candidates(self) -> str:
        """``12``, or for adaptive N the mean sampled per step and the most: ``7.3 (<= 12)``."""
        if not self.adaptive:
            return str(self.num_candidates)
        return f"{self.overall['mean_candidates']:.1f} (<= {self.num_candidates})"


def default_label(overall: dict[str, Any]) -> str:
    """``base``, ``cfg``, ... and ``sdn N=12`` for the methods that sample several candidates (``sdn N<=12
    adaptive`` with adaptive N)."""
    run = overall["run"]
    if run.get("adaptive", False):
        return f"{run['method']} N<={run['num_candidates']} adaptive"
    return run["method"] if run["num_candidates"] == 1 else f"{run['method']} N={run['num_candidates']}"


def load_run(folder: Path, label: str | None = None) -> Run:
    """Read ``folder/eval_info.json`` (written by lerobot-eval with the plugin installed)."""
    info_path = Path(folder) / "eval_info.json"
    if not info_path.is_file():
        raise FileNotFoundError(f"{info_path} does not exist: pass lerobot-eval's --output_dir folders")
    info = json.loads(info_path.read_text())
    if "sdn_metrics" not in info["overall"]:
        raise ValueError(f"{info_path} has no sdn_metrics: run lerobot-eval with lerobot_sdn installed")
    per_group = Counter(entry["task_group"] for entry in info["per_task"])
    tasks, episodes = [], []
    for entry in info["per_task"]:
        group, metrics = entry["task_group"], entry["metrics"]
        name = group if per_group[group] == 1 else f"{group}_{entry['task_id']}"
        tasks.append(TaskResult(name, len(metrics["successes"]), int(sum(metrics["successes"]))))
        episodes.extend(metrics["sdn_metrics"]["per_episode"])
    fan_path = Path(folder) / FAN_FILE
    fan = json.loads(fan_path.read_text()) if fan_path.is_file() else None
    overall = info["overall"]["sdn_metrics"]
    return Run(label or default_label(overall), Path(folder), tasks, overall, episodes, fan,
               info["overall"].get("avg_max_reward"))


def pick_base(runs: list[Run], label: str | None) -> Run:
    """The run named ``label``; without one, the only ``base`` run, else the first run."""
    if label is not None:
        named = [run for run in runs if run.label == label]
        if not named:
            raise ValueError(f"--base {label!r} is none of the runs {[run.label for run in runs]}")
        return named[0]
    bases = [run for run in runs if run.method == "base"]
    return bases[0] if len(bases) == 1 else runs[0]
