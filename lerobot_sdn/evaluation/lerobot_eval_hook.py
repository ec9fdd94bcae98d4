"""Adds the plugin's metrics to ``lerobot-eval``: ``eval_info.json`` gains them, the log prints them.

lerobot-eval only calls ``policy.select_action`` and writes ``eval_info.json`` itself, from what
``eval_policy_all`` returns. Two names of ``lerobot.scripts.lerobot_eval`` are wrapped (see
:mod:`lerobot_sdn.plumbing.integration`; looked up at call time, so the wrappers take effect when the plugin is
imported before ``eval_main`` runs, as lerobot's plugin discovery does); lerobot's own keys are left as they
are:

- ``rollout``: after each batched rollout, the executed actions it returns (as sent to ``env.step``) give
  per-episode JerkRMS and ATV; the policy's :class:`ReplanRecorder` gives latency and the choice diagnostics,
  and the preprocessor's object-masking step, when it has one, the masking time each replanning step paid;
  the env's step infos, recorded during the rollout, give outcome flags such as ``wrong_object``
  (:mod:`lerobot_sdn.evaluation.episode_flags`). The :data:`rollout_observers` are told of every rollout,
  before and after it.
- ``eval_policy_all``: checks the envs' cameras against the policy (:mod:`lerobot_sdn.evaluation.run_inputs`) before
  the first episode, attaches the recorder to the policy for the run, then adds ``sdn_metrics`` to every
  ``per_task[i].metrics`` (per episode and aggregated), ``per_group[g]`` and ``overall`` (aggregated, plus a
  ``run`` description), writes one step's candidates to ``sdn_candidate_fan.json`` next to
  ``eval_info.json``, and logs one summary line per group and overall.

Policy-side metrics need an SDN-capable policy type and ``--env.max_parallel_tasks=1`` (tasks evaluated in
parallel threads share the policy, so its steps could not be told apart); otherwise they are ``null``.
Importing ``lerobot_sdn`` installs the wrappers only where lerobot-eval is already loaded (its console script,
``python -m lerobot.scripts.lerobot_eval``), since importing it costs seconds elsewhere.
"""

from __future__ import annotations

import contextlib
import functools
import inspect
import json
import logging
import threading
from collections import defaultdict
from collections.abc import Callable, Iterator, Sequence
from pathlib import Path
from typing import Any, Protocol

from lerobot.utils.constants import ACTION

from lerobot_sdn.evaluation.episode_flags import RolloutFlags, recording_flags
from lerobot_sdn.evaluation.episodes import (
    EpisodeMetrics,
    aggregate,
    episode_rows,
    episodes_from_rollout,
    executed_lengths,
    format_summary,
    masking_per_replan,
)
from lerobot_sdn.evaluation.replans import ReplanRecorder, candidate_lines
from lerobot_sdn.evaluation.run_inputs import check_env_inputs
from lerobot_sdn.masking.step import ObjectMaskingStep
from lerobot_sdn.plumbing.errors import SDNConfigError

logger = logging.getLogger("lerobot_sdn")

FAN_FILE = "sdn_candidate_fan.json"
"""Sidecar of ``eval_info.json`` with one replanning step's candidates (see ``CandidateFan``)."""

CANDIDATES_FILE = "sdn_candidates.jsonl"
"""Sidecar of ``eval_info.json`` with every step's candidates, with ``--policy.sdn.record_candidates=true``
(see :func:`~lerobot_sdn.evaluation.replans.candidate_lines`)."""


def run_description(policy: Any) -> dict[str, Any]:
    """What ran: the policy type and the test-time method (``base`` for lerobot's own sampler)."""
    config = policy.config
    sdn = getattr(config, "sdn", None)
    enabled = sdn is not None and sdn.enable
    return {
        "policy_type": config.type,
        "method": sdn.method if enabled else "base",
        "num_candidates": sdn.num_candidates if enabled else 1,
        "adaptive": enabled and sdn.adaptive,  # then num_candidates is the most a step samples
        "n_action_steps": config.n_action_steps,
    }


class RolloutObserver(Protocol):
    """Told of every rollout lerobot-eval runs (see :data:`rollout_observers`)."""

    def before_rollout(self, policy: Any, seeds: Sequence[int] | None) -> None:
        """Before lerobot resets the policy and seeds the environments with ``seeds``."""

    def after_rollout(self, data: dict[str, Any]) -> None:
        """With what the rollout returned."""


rollout_observers: list[RolloutObserver] = []
"""Observers of lerobot-eval's rollouts in this process (``lerobot-sdn-compare`` seeds every episode and
counts it); lerobot-eval itself has none."""


class EvalCollector:
    """The plugin's records of one ``eval_policy_all`` call, keyed by ``(task_group, task_id)``."""

    def __init__(self, envs: dict[str, dict[int, Any]], policy: Any, records_policy: bool,
                 output_dir: Path | None = None, n_episodes: int | None = None, preprocessor: Any = None) -> None:
        self.task_of = {
            id(env): (group, task_id) for group, tasks in envs.items() for task_id, env in tasks.items()
        }
        self.recorder = ReplanRecorder() if records_policy and hasattr(policy, "sdn_step_listeners") else None
        self.masking_steps = [step for step in getattr(preprocessor, "steps", ())
                              if isinstance(step, ObjectMaskingStep)]
        """The preprocessor's object-masking steps: they are timed and told the episode numbers."""
        self._masking_calls: list[float] | None = [] if self.recorder is not None and self.masking_steps else None
        """The masking time of each preprocessor call of the rollout in progress, when it is timed."""
        self.episodes: dict[tuple, list[EpisodeMetrics]] = defaultdict(list)
        self.replan_seconds: dict[tuple, list[float]] = defaultdict(list)
        self.masking_seconds: dict[tuple, list[float]] = defaultdict(list)
        self.fps: float | None = None
        self.batch_size: int | None = None
        self._lock = threading.Lock()
        self.n_episodes = n_episodes
        """Episodes per task; the last batch's extra environments, which lerobot drops, are not written."""
        sdn = getattr(policy.config, "sdn", None)
        self.candidates_file: Path | None = None
        if sdn is not None and sdn.enable and sdn.record_candidates and self.recorder is not None:
            self.candidates_file = _empty_candidates_file(output_dir)

    def time_masking(self, seconds: float) -> None:
        """A masking step's timer (see :meth:`attached`)."""
        self._masking_calls.append(seconds)

    @contextlib.contextmanager
    def attached(self, policy: Any) -> Iterator[None]:
        """Listen to ``policy`` and time the masking steps while the block runs."""
        hooks: list[tuple[list, Any]] = []
        if self.recorder is not None:
            hooks.append((policy.sdn_step_listeners, self.recorder))
        if self._masking_calls is not None:
            hooks += [(step.timers, self.time_masking) for step in self.masking_steps]
        for where, hook in hooks:
            where.append(hook)
        try:
            yield
        finally:
            for where, hook in hooks:
                where.remove(hook)
            for step in self.masking_steps:
                step.first_episode = None

    def start_rollout(self, env: Any) -> None:
        if self.recorder is not None:
            self.recorder.start_rollout()
        if self._masking_calls is not None:
            self._masking_calls.clear()
        first = len(self.episodes[self.task_of[id(env)]])
        for step in self.masking_steps:
            step.first_episode = first

    def end_rollout(self, env: Any, data: dict[str, Any], flags: RolloutFlags) -> None:
        fps = env.unwrapped.metadata.get("render_fps")
        replans = None if self.recorder is None else list(self.recorder.replans)
        outcomes = flags.per_episode(executed_lengths(data["done"]))
        masking = None
        if replans is not None and self._masking_calls is not None:
            masking = masking_per_replan(self._masking_calls, [r.step for r in replans])
        episodes = episodes_from_rollout(data[ACTION], data["done"], replans, fps, flags=outcomes,
                                         masking_seconds=masking)
        key = self.task_of[id(env)]
        with self._lock:
            self.fps, self.batch_size = fps, data[ACTION].shape[0]
            if self.candidates_file is not None:
                lines = [line for line in candidate_lines(replans, len(self.episodes[key]), key)
                         if self.n_episodes is None or line["episode_ix"] < self.n_episodes]
                with self.candidates_file.open("a") as file:
                    file.writelines(json.dumps(line) + "\n" for line in lines)
            self.episodes[key].extend(episodes)
            if replans is not None:
                self.replan_seconds[key].extend(r.seconds for r in replans)
            if masking is not None:
                self.masking_seconds[key].extend(masking)

    def _aggregate(self, keys: list[tuple]) -> dict[str, Any]:
        episodes = [e for key in keys for e in self.episodes[key]]
        seconds = None if self.recorder is None else [s for key in keys for s in self.replan_seconds[key]]
        masking = None if self._masking_calls is None else [s for key in keys for s in self.masking_seconds[key]]
        return aggregate(episodes, seconds, masking)

    def add_to(self, info: dict[str, Any], policy: Any) -> None:
        """Add ``sdn_metrics`` to lerobot's ``info`` (see the module docstring); episodes beyond each task's
        ``n_episodes`` (the last batch's extra environments) are dropped, as lerobot drops them."""
        groups: dict[str, list[tuple]] = defaultdict(list)
        for entry in info["per_task"]:
            key = (entry["task_group"], entry["task_id"])
            successes = entry["metrics"]["successes"]
            episodes = self.episodes[key] = self.episodes[key][: len(successes)]
            if len(episodes) != len(successes):
                raise RuntimeError(
                    f"lerobot_sdn recorded {len(episodes)} episodes of task {key}, lerobot {len(successes)}"
                )
            for episode, success in zip(episodes, successes, strict=True):
                episode.success = bool(success)
            entry["metrics"]["sdn_metrics"] = {
                "per_episode": episode_rows(episodes),
                "aggregated": self._aggregate([key]),
            }
            groups[key[0]].append(key)
        for group, keys in groups.items():
            info["per_group"][group]["sdn_metrics"] = self._aggregate(keys)
        overall = self._aggregate([key for keys in groups.values() for key in keys])
        overall["run"] = {
            **run_description(policy),
            "batch_size": self.batch_size,
            "fps": self.fps,
            "policy_metrics": self.recorder is not None,
        }
        info["overall"]["sdn_metrics"] = overall


def _empty_candidates_file(output_dir: Path | None) -> Path:
    """``output_dir/sdn_candidates.jsonl``, created empty before the first episode."""
    if output_dir is None:
        raise SDNConfigError("sdn.record_candidates", f"lerobot-eval gave no output folder to write "
                             f"{CANDIDATES_FILE} to", "set --output_dir")
    path = output_dir / CANDIDATES_FILE
    try:
        output_dir.mkdir(parents=True, exist_ok=True)
        path.write_text("")
    except OSError as error:
        raise SDNConfigError("sdn.record_candidates", f"cannot write {path} ({type(error).__name__}: "
                             f"{error.strerror})", "choose a writable --output_dir, or drop "
                             "--policy.sdn.record_candidates") from None
    return path


def recording_rollouts(original: Callable) -> Callable:
    """lerobot-eval's ``rollout`` that hands each rollout's executed actions to the running collector."""
    signature = inspect.signature(original)

    @functools.wraps(original)
    def rollout(*args: Any, **kwargs: Any) -> dict:
        collector = _active.collector
        if collector is None and not rollout_observers:
            return original(*args, **kwargs)
        arguments = signature.bind(*args, **kwargs).arguments
        env = arguments["env"]
        for observer in rollout_observers:
            observer.before_rollout(arguments["policy"], arguments.get("seeds"))
        if collector is None:
            data = original(*args, **kwargs)
        else:
            collector.start_rollout(env)
            with recording_flags(env) as flags:
                data = original(*args, **kwargs)
            collector.end_rollout(env, data, flags)
        for observer in rollout_observers:
            observer.after_rollout(data)
        return data

    return rollout


class _Active:
    """The collector of the ``eval_policy_all`` call in progress (rollouts may run in its worker threads)."""

    collector: EvalCollector | None = None


_active = _Active()


def _output_dir(arguments: dict[str, Any]) -> Path | None:
    # eval_main puts both under its output_dir, next to eval_info.json; only one of them is set.
    for name in ("videos_dir", "recording_dir"):
        if arguments.get(name) is not None:
            return Path(arguments[name]).parent
    return None


def adding_sdn_metrics(original: Callable) -> Callable:
    """lerobot-eval's ``eval_policy_all`` whose result gains ``sdn_metrics`` (see the module docstring)."""
    signature = inspect.signature(original)

    @functools.wraps(original)
    def eval_policy_all(*args: Any, **kwargs: Any) -> dict:
        bound = signature.bind(*args, **kwargs)
        bound.apply_defaults()
        arguments = bound.arguments
        policy = arguments["policy"]
        check_env_inputs(arguments["envs"], policy.config, arguments["preprocessor"])
        collector = EvalCollector(
            arguments["envs"], policy, records_policy=arguments["max_parallel_tasks"] <= 1,
            output_dir=_output_dir(arguments), n_episodes=arguments["n_episodes"],
            preprocessor=arguments["preprocessor"],
        )
        _active.collector = collector
        try:
            with collector.attached(policy):
                info = original(*args, **kwargs)
        finally:
            _active.collector = None
        collector.add_to(info, policy)
        _write_fan(collector, _output_dir(arguments))
        for group, summary in info["per_group"].items():
            logger.info(format_summary(group, summary["sdn_metrics"]))
        logger.info(format_summary("overall", info["overall"]["sdn_metrics"]))
        return info

    return eval_policy_all


def _write_fan(collector: EvalCollector, output_dir: Path | None) -> None:
    fan = None if collector.recorder is None else collector.recorder.fan
    if fan is None or output_dir is None:
        return
    output_dir.mkdir(parents=True, exist_ok=True)
    (output_dir / FAN_FILE).write_text(json.dumps(fan.to_json()))
