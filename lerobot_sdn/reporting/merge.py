"""One arm evaluated in parts on consecutive seed ranges, joined into the ``eval_info.json`` that one lerobot-eval
call over the whole range would have written.

A long evaluation is split so that a killed session loses one part, not the run. lerobot-eval runs episode ``i``
on seed ``--seed + i``, so a part started at seed ``s`` holds episodes ``s - first_seed + i`` of the whole run:
the parts must tile the range without gaps or overlaps. Aggregates are recomputed from the joined episodes with
the hook's own :func:`~lerobot_sdn.evaluation.episodes.aggregate`; latency pools every replanning step's time
(``replan_ms``, and the masking step's ``masking_ms``), which is exact for batch size 1 (larger batches share one
step among several episodes' rows).
Each part's policy noise stream starts from its own ``--seed``, so joined parts are not bit-identical to one call;
the scenes (the pairing) are. Pure functions of the parsed files; ``run.py merge`` does the I/O.
"""

from __future__ import annotations

import dataclasses
from collections import defaultdict
from collections.abc import Callable, Iterable, Iterator
from dataclasses import dataclass
from typing import Any

from lerobot_sdn.evaluation.episodes import EpisodeMetrics, aggregate

CONCATENATED = ("sum_rewards", "max_rewards", "successes", "video_paths", "predicted_video_paths")
"""lerobot's per-task metric lists, joined in seed order."""

EPISODE_FIELDS = {field.name for field in dataclasses.fields(EpisodeMetrics)}


@dataclass
class Part:
    """One part of a run.

    Attributes:
        name: how errors name it (its folder).
        seed: its lerobot-eval ``--seed``.
        info: its ``eval_info.json``, with the plugin's ``sdn_metrics``.
    """

    name: str
    seed: int
    info: dict[str, Any]

    @property
    def tasks(self) -> list[tuple[str, int]]:
        return [(entry["task_group"], entry["task_id"]) for entry in self.info["per_task"]]

    @property
    def masking_timed(self) -> bool:
        """Whether its episodes timed an object-masking step (``masking_ms``)."""
        return any(row.get("masking_ms") is not None for entry in self.info["per_task"]
                   for row in entry["metrics"]["sdn_metrics"]["per_episode"])

    @property
    def n_episodes(self) -> int:
        """Episodes per task (lerobot evaluates every task on the same seeds)."""
        counts = {len(entry["metrics"]["successes"]) for entry in self.info["per_task"]}
        if len(counts) != 1:
            raise ValueError(f"{self.name}: its tasks ran {sorted(counts)} episodes; a part runs one count per task")
        return counts.pop()


def ordered_parts(parts: list[Part]) -> list[Part]:
    """``parts`` by seed, checked to tile one seed range with the same tasks and the same method."""
    if not parts:
        raise ValueError("no parts to merge")
    parts = sorted(parts, key=lambda part: part.seed)
    first = parts[0]
    for before, part in zip(parts, parts[1:]):
        end = before.seed + before.n_episodes
        if part.seed != end:
            raise ValueError(f"{part.name} starts at seed {part.seed}, but {before.name} covers seeds {before.seed}-"
                             f"{end - 1}: parts must tile one range (the next one starts at --seed {end})")
    for part in parts:
        run = part.info["overall"].get("sdn_metrics", {}).get("run")
        if run is None:
            raise ValueError(f"{part.name}: eval_info.json has no sdn_metrics; evaluate with lerobot_sdn installed")
        if part.tasks != first.tasks:
            raise ValueError(f"{part.name} evaluated tasks {part.tasks}, {first.name} {first.tasks}; merge parts "
                             "of one run")
        if run["policy_metrics"] and run["batch_size"] != 1:
            raise ValueError(f"{part.name} ran with batch size {run['batch_size']}: its replanning steps are shared "
                             "by several episodes and cannot be pooled; evaluate the parts with --eval.batch_size=1")
        if run != first.info["overall"]["sdn_metrics"]["run"]:
            raise ValueError(f"{part.name} ran {run}, {first.name} {first.info['overall']['sdn_metrics']['run']}; "
                             "merge parts of one run")
        if part.masking_timed != first.masking_timed:
            timed, untimed = (part, first) if part.masking_timed else (first, part)
            raise ValueError(f"{timed.name} timed an object-masking step, {untimed.name} did not; merge parts of "
                             "one run")
    return parts


def _episodes(rows: list[dict[str, Any]], name: str, policy_metrics: bool) -> list[EpisodeMetrics]:
    if policy_metrics and any(row.get("replan_ms") is None for row in rows):
        raise ValueError(f"{name}: its episodes have no replan_ms (evaluated before lerobot_sdn recorded it), so "
                         "its latency cannot be pooled; re-run that part")
    return [EpisodeMetrics(**{key: value for key, value in row.items() if key in EPISODE_FIELDS}) for row in rows]


def _aggregate(episodes: list[EpisodeMetrics], policy_metrics: bool) -> dict[str, Any]:
    seconds = [ms / 1000 for e in episodes for ms in e.replan_ms] if policy_metrics else None
    timed = policy_metrics and any(e.masking_ms is not None for e in episodes)
    masking = [ms / 1000 for e in episodes for ms in e.masking_ms] if timed else None
    return aggregate(episodes, seconds, masking)


def _summary(tasks: list[dict[str, Any]], policy_metrics: bool) -> dict[str, Any]:
    """lerobot's per-group / overall keys of ``tasks`` (joined per-task lists and ``episodes``) and the plugin's
    aggregate of their episodes."""
    joined = {key: [value for task in tasks for value in task[key]] for key in (*CONCATENATED, "episodes")}
    n = len(joined["episodes"])
    return {
        "avg_sum_reward": sum(joined["sum_rewards"]) / n,
        "avg_max_reward": sum(joined["max_rewards"]) / n,
        "pc_success": 100 * sum(joined["successes"]) / n,
        "n_episodes": n,
        "video_paths": joined["video_paths"],
        "predicted_video_paths": joined["predicted_video_paths"],
        "sdn_metrics": _aggregate(joined["episodes"], policy_metrics),
    }


def merge_infos(parts: list[Part]) -> dict[str, Any]:
    """The ``eval_info.json`` of the whole range ``parts`` tile (see the module docstring); ``overall.parts``
    lists each part's first seed and episode count."""
    parts = ordered_parts(parts)
    policy_metrics = parts[0].info["overall"]["sdn_metrics"]["run"]["policy_metrics"]
    per_task = []
    by_group: dict[str, list[dict[str, Any]]] = defaultdict(list)
    for index, (group, task_id) in enumerate(parts[0].tasks):
        metrics: dict[str, Any] = {key: [] for key in CONCATENATED}
        rows: list[dict[str, Any]] = []
        episodes: list[EpisodeMetrics] = []
        for part in parts:
            part_metrics = part.info["per_task"][index]["metrics"]
            for key in CONCATENATED:
                metrics[key].extend(part_metrics.get(key, []))
            part_rows = part_metrics["sdn_metrics"]["per_episode"]
            offset = part.seed - parts[0].seed
            rows.extend({**row, "episode_ix": offset + row["episode_ix"]} for row in part_rows)
            episodes.extend(_episodes(part_rows, part.name, policy_metrics))
        metrics["sdn_metrics"] = {"per_episode": rows, "aggregated": _aggregate(episodes, policy_metrics)}
        entry = {"task_group": group, "task_id": task_id, "metrics": metrics}
        per_task.append(entry)
        by_group[group].append({**metrics, "episodes": episodes})

    overall = _summary([task for tasks in by_group.values() for task in tasks], policy_metrics)
    eval_s = sum(part.info["overall"]["eval_s"] for part in parts)
    overall.update(eval_s=eval_s, eval_ep_s=eval_s / overall["n_episodes"],
                   parts=[{"seed": part.seed, "n_episodes": part.n_episodes} for part in parts])
    overall["sdn_metrics"]["run"] = parts[0].info["overall"]["sdn_metrics"]["run"]
    return {"per_task": per_task, "per_group": {group: _summary(tasks, policy_metrics) for group, tasks in by_group.items()},
            "overall": overall}


def merged_candidate_lines(parts: list[Part], lines_of: Callable[[Part], Iterable[dict[str, Any]]]
                           ) -> Iterator[dict[str, Any]]:
    """The ``sdn_candidates.jsonl`` lines of ``parts`` (``lines_of(part)``), in seed order, renumbered into the
    whole run's episodes."""
    ordered = ordered_parts(parts)
    for part in ordered:
        for line in lines_of(part):
            yield {**line, "episode_ix": part.seed - ordered[0].seed + line["episode_ix"]}
