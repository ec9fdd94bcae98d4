"""Per-episode metrics of one batched rollout and their aggregates, as written into ``eval_info.json``.

Pure functions of what lerobot's ``rollout`` returns (``action`` ``(B, T, D)`` as sent to ``env.step``,
cumulative ``done`` ``(B, T)``) and of the
policy's :class:`~lerobot_sdn.evaluation.replans.ReplanRecord` list.
"""

from __future__ import annotations

import dataclasses
from collections.abc import Sequence
from dataclasses import dataclass
from typing import Any

from torch import Tensor

from lerobot_sdn.evaluation.episode_flags import EPISODE_FLAGS
from lerobot_sdn.evaluation.replans import ReplanRecord
from lerobot_sdn.evaluation.trajectory import (
    action_total_variation,
    latency_summary,
    mean_of,
    per_second,
    trajectory_jerk_rms,
)
from lerobot_sdn.reporting.statistics import wilson_interval


@dataclass
class EpisodeMetrics:
    """One episode; policy-side fields are ``None`` when the policy recorded nothing (see the hook).

    Attributes:
        n_steps: executed steps, up to and including the one that ended the episode.
        jerk_rms, atv: of the executed actions per control step (:mod:`lerobot_sdn.evaluation.trajectory`).
        jerk_rms_per_s3, atv_per_s: the same per second (``None`` when the env declares no fps).
        n_replans: chunks computed during the episode.
        latency_ms: mean ``select_action`` time of those replanning steps.
        replan_ms: each of those times, in order (with batch size 1 they pool exactly across runs evaluated in
            parts, :mod:`lerobot_sdn.reporting.merge`).
        masking_ms: for each of those steps, the time the object-masking step of the preprocessor took on the
            calls whose masks the step's chunk read (:func:`masking_per_replan`); ``None`` without a masking step.
        grounding_margin, stage1_changed_rate, candidate_spread: means over the episode's replanning steps.
        mean_candidates: candidates sampled per replanning step (per observation), over the episode's steps;
            below ``num_samples`` only with adaptive N.
        success: lerobot's own verdict for the episode.
        wrong_object: the env handed over an object that is not the target (the two-cube tasks, which end the
            episode there); ``None`` where the env does not report it
            (:mod:`lerobot_sdn.evaluation.episode_flags`).
        target_lifted_first, other_lifted_first: the first cube held off the table was the target / the other
            one (both ``False``: none was lifted, or both at once); ``None`` as ``wrong_object``.
    """

    n_steps: int
    jerk_rms: float | None
    jerk_rms_per_s3: float | None
    atv: float | None
    atv_per_s: float | None
    n_replans: int | None = None
    latency_ms: float | None = None
    replan_ms: list[float] | None = None
    masking_ms: list[float] | None = None
    grounding_margin: float | None = None
    stage1_changed_rate: float | None = None
    candidate_spread: float | None = None
    mean_candidates: float | None = None
    success: bool | None = None
    wrong_object: bool | None = None
    target_lifted_first: bool | None = None
    other_lifted_first: bool | None = None


def executed_lengths(done: Tensor) -> list[int]:
    """Executed steps per environment: up to and including the first ``done`` (all steps if none is set)."""
    if done.ndim != 2:
        raise ValueError(f"done must have shape (B, T), got {tuple(done.shape)}")
    lengths = []
    for row in done.bool():
        hits = row.nonzero()
        lengths.append(int(hits[0]) + 1 if len(hits) else row.shape[0])
    return lengths


def masking_per_replan(call_seconds: Sequence[float], replan_steps: Sequence[int]) -> list[float]:
    """The masking time each replanning step pays: the masking step's times (one per ``select_action`` call of
    the rollout, in order) summed from the call after the previous replanning step through the step's own call
    (``replan_steps``, ascending), since those calls computed or handed on the masks its chunk read. Calls
    after the last replanning step fed no chunk and are not counted."""
    if any(step >= len(call_seconds) for step in replan_steps):
        raise ValueError(f"replanning at calls {list(replan_steps)}, but the masking step timed "
                         f"{len(call_seconds)} calls")
    starts = [0, *(step + 1 for step in replan_steps)]
    return [sum(call_seconds[start:step + 1]) for start, step in zip(starts, replan_steps)]


def episodes_from_rollout(
    actions: Tensor,
    done: Tensor,
    replans: Sequence[ReplanRecord] | None,
    fps: float | None,
    flags: dict[str, list[bool]] | None = None,
    masking_seconds: Sequence[float] | None = None,
) -> list[EpisodeMetrics]:
    """One :class:`EpisodeMetrics` per environment of a rollout; ``replans`` as the policy recorded them,
    ``flags`` per env flag of :data:`~lerobot_sdn.evaluation.episode_flags.EPISODE_FLAGS` the env reported,
    ``masking_seconds`` the masking time of each replanning step (:func:`masking_per_replan`), ``None`` without
    a masking step."""
    if actions.ndim != 3 or actions.shape[:2] != done.shape:
        raise ValueError(
            f"actions (B, T, D) and done (B, T) disagree: {tuple(actions.shape)}, {tuple(done.shape)}"
        )
    episodes = []
    for b, length in enumerate(executed_lengths(done)):
        executed = actions[b, :length]
        jerk, atv = trajectory_jerk_rms(executed), action_total_variation(executed)
        episode = EpisodeMetrics(
            n_steps=length,
            jerk_rms=jerk,
            jerk_rms_per_s3=per_second(jerk, fps, 3),
            atv=atv,
            atv_per_s=per_second(atv, fps, 1),
        )
        if replans is not None:
            kept = [i for i, r in enumerate(replans) if r.step < length]
            _add_replans(episode, [replans[i] for i in kept], b)
            if masking_seconds is not None:
                episode.masking_ms = [masking_seconds[i] * 1000 for i in kept]
        for name, values in (flags or {}).items():
            setattr(episode, name, values[b])
        episodes.append(episode)
    return episodes


def _add_replans(episode: EpisodeMetrics, replans: list[ReplanRecord], env: int) -> None:
    episode.n_replans = len(replans)
    episode.replan_ms = [r.seconds * 1000 for r in replans]
    episode.latency_ms = mean_of(episode.replan_ms)
    episode.mean_candidates = mean_of([r.candidates for r in replans])
    chosen = [r.diagnostics for r in replans if r.diagnostics is not None]
    episode.grounding_margin = mean_of([d.grounding_margin[env] for d in chosen])
    episode.stage1_changed_rate = mean_of([d.stage1_changed[env] for d in chosen])
    episode.candidate_spread = mean_of([d.candidate_spread[env] for d in chosen])


MEANS = (
    "jerk_rms",
    "jerk_rms_per_s3",
    "atv",
    "atv_per_s",
    "grounding_margin",
    "stage1_changed_rate",
    "candidate_spread",
    "mean_candidates",
)
"""Episode fields whose aggregate is the mean over the episodes that define them."""


def aggregate(episodes: Sequence[EpisodeMetrics], replan_seconds: Sequence[float] | None,
              masking_seconds: Sequence[float] | None = None) -> dict[str, Any]:
    """Aggregates of episodes whose ``success`` is set; latency over every replanning step (each counted once,
    though one step serves all environments of its batch), ``None`` when the policy recorded nothing.

    ``masking_seconds``, one per replanning step as ``replan_seconds``, is the object-masking step's share
    (``None`` without a masking step): ``masking_latency`` summarises it, ``total_latency`` the policy step
    plus its masking, what a user waits for a chunk (the policy's latency where nothing was masked)."""
    successes = [e.success for e in episodes]
    if None in successes:
        raise ValueError("every episode needs lerobot's success verdict before aggregation")
    wins = sum(successes)
    low, high = wilson_interval(wins, len(episodes))
    summary: dict[str, Any] = {
        "n_episodes": len(episodes),
        "n_successes": wins,
        "pc_success": 100 * wins / len(episodes) if episodes else None,
        "pc_success_ci95": [100 * low, 100 * high],
    }
    for name in EPISODE_FLAGS:
        summary.update(_flag_rate(episodes, name))
    summary.update(_target_first_share(summary))
    summary.update({name: mean_of([getattr(e, name) for e in episodes]) for name in MEANS})
    summary["latency"] = None if replan_seconds is None else latency_summary(replan_seconds)
    summary["masking_latency"] = None if masking_seconds is None else latency_summary(masking_seconds)
    summary["total_latency"] = None
    if replan_seconds is not None:
        masking = [0.0] * len(replan_seconds) if masking_seconds is None else masking_seconds
        summary["total_latency"] = latency_summary([r + m for r, m in zip(replan_seconds, masking, strict=True)])
    return summary


def _flag_rate(episodes: Sequence[EpisodeMetrics], name: str) -> dict[str, Any]:
    """``n_<name>``, ``pc_<name>`` and its Wilson interval; ``None`` unless every episode reports the flag."""
    values = [getattr(e, name) for e in episodes]
    if not values or None in values:
        return {f"n_{name}": None, f"pc_{name}": None, f"pc_{name}_ci95": None}
    low, high = wilson_interval(sum(values), len(values))
    return {f"n_{name}": sum(values), f"pc_{name}": 100 * sum(values) / len(values),
            f"pc_{name}_ci95": [100 * low, 100 * high]}


def _target_first_share(summary: dict[str, Any]) -> dict[str, Any]:
    """Of the episodes that lifted one cube first, the share whose first cube was the target
    (``pc_target_first_of_lifted``, with ``n_lifted_first`` and the Wilson interval): which cube the policy went
    for, whether or not it then handed it over; on the instruction task the instruction-following rate, 50% for
    a policy blind to the instruction. ``None`` unless every episode reports both lift flags."""
    target, other = summary["n_target_lifted_first"], summary["n_other_lifted_first"]
    if target is None or other is None or target + other == 0:
        return {"n_lifted_first": None if target is None or other is None else 0,
                "pc_target_first_of_lifted": None, "pc_target_first_of_lifted_ci95": None}
    low, high = wilson_interval(target, target + other)
    return {"n_lifted_first": target + other, "pc_target_first_of_lifted": 100 * target / (target + other),
            "pc_target_first_of_lifted_ci95": [100 * low, 100 * high]}


def episode_rows(episodes: Sequence[EpisodeMetrics]) -> list[dict[str, Any]]:
    """Episodes as JSON rows, numbered within their task."""
    return [{"episode_ix": i, **dataclasses.asdict(e)} for i, e in enumerate(episodes)]


def _fmt(value: float | None, spec: str) -> str:
    return "-" if value is None else format(value, spec)


def format_summary(name: str, summary: dict[str, Any]) -> str:
    """One log line of an aggregate."""
    latency = summary["latency"]
    parts = [
        f"success {_fmt(summary['pc_success'], '.1f')}% ({summary['n_successes']}/{summary['n_episodes']})",
        f"JerkRMS {_fmt(summary['jerk_rms'], '.4g')}/step ({_fmt(summary['jerk_rms_per_s3'], '.4g')}/s^3)",
        f"ATV {_fmt(summary['atv'], '.4g')}/step ({_fmt(summary['atv_per_s'], '.4g')}/s)",
    ]
    if summary.get("pc_wrong_object") is not None:
        parts.append(f"wrong object {summary['pc_wrong_object']:.1f}% ({summary['n_wrong_object']}/"
                     f"{summary['n_episodes']})")
    if summary.get("pc_target_first_of_lifted") is not None:
        parts.append(f"target lifted first {summary['pc_target_first_of_lifted']:.1f}% of the "
                     f"{summary['n_lifted_first']} episodes that lifted one cube first")
    if latency is not None:
        parts.append(
            f"latency mean {_fmt(latency['mean_ms'], '.1f')} p50 {_fmt(latency['p50_ms'], '.1f')} "
            f"p95 {_fmt(latency['p95_ms'], '.1f')} ms over {latency['n']} replanning steps"
        )
    masking, total = summary["masking_latency"], summary["total_latency"]
    if masking is not None:
        parts.append(f"masking mean {_fmt(masking['mean_ms'], '.1f')} ms per replanning step, with it "
                     f"p50 {_fmt(total['p50_ms'], '.1f')} p95 {_fmt(total['p95_ms'], '.1f')} ms")
    if summary["grounding_margin"] is not None:
        parts.append(f"grounding margin {summary['grounding_margin']:.4g}")
    if summary["stage1_changed_rate"] is not None:
        parts.append(f"stage 1 changed the pick {100 * summary['stage1_changed_rate']:.0f}%")
    if summary["candidate_spread"] is not None:
        parts.append(f"candidate spread {summary['candidate_spread']:.4g}")
    if summary["mean_candidates"] is not None:
        parts.append(f"{summary['mean_candidates']:.3g} candidates per step")
    return f"lerobot_sdn metrics [{name}]: " + " | ".join(parts)
