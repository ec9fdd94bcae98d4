"""Which mode a candidate chunk belongs to in the decoy experiment: grasping at the cube, or at the decoy region.

A policy trained on grounded and decoy demonstrations (``scripted_expert.decoy_target``) has two ways to reach:
towards the cube, wherever it is, or towards the decoy region, wherever the cube is. A candidate's *aim point*
is where its right gripper would grasp at the candidate's lowest point (the approach descends monotonically
until the grasp, so the lowest point is where it is heading, or where it grasps); the candidate is *grounded*
when that point is nearer, in x and y, to the cube than to the decoy region (its nearest point).
"""

from __future__ import annotations

from collections.abc import Callable, Iterable
from dataclasses import dataclass

import numpy as np

from lerobot_sdn.envs.kinematics import right_grasp_points
from lerobot_sdn.envs.scripted_expert import DECOY_REGION

APPROACH_STEPS = 150
"""Replanning steps before this env step are classified: the expert's right gripper closes at its grasp point
over steps 130-170, so until then a candidate's lowest point says where it is going to grasp."""


def aim_points(chunks: np.ndarray) -> np.ndarray:
    """``(..., 3)`` the right gripper's grasp point at the lowest step of each chunk of joint-space actions
    ``(..., L, 14)`` (in the environment's units, after the policy's postprocessor)."""
    points = right_grasp_points(chunks)  # (..., L, 3)
    lowest = points[..., 2].argmin(axis=-1)
    return np.take_along_axis(points, lowest[..., None, None], axis=-2)[..., 0, :]


def distance_to_region(xy: np.ndarray, region: tuple[tuple[float, float], tuple[float, float]] = DECOY_REGION
                       ) -> np.ndarray:
    """Distance in the plane from points ``(..., 2)`` to the nearest point of an axis-aligned rectangle
    ``((x_low, x_high), (y_low, y_high))`` (0 inside)."""
    (x_low, x_high), (y_low, y_high) = region
    dx = np.maximum(np.maximum(x_low - xy[..., 0], xy[..., 0] - x_high), 0.0)
    dy = np.maximum(np.maximum(y_low - xy[..., 1], xy[..., 1] - y_high), 0.0)
    return np.hypot(dx, dy)


def grounded(aims: np.ndarray, cube_xy: np.ndarray) -> np.ndarray:
    """Whether each aim point ``(..., 3)`` is nearer to the cube at ``cube_xy`` ``(2,)`` than to the decoy region."""
    to_cube = np.linalg.norm(aims[..., :2] - np.asarray(cube_xy), axis=-1)
    return to_cube < distance_to_region(aims[..., :2])


@dataclass
class StepModes:
    """The modes of one replanning step's candidates in one environment.

    Attributes:
        episode: episode index within the run (its seed is the run's ``--seed`` plus this).
        step: the environment step of the replanning call.
        grounded: ``(N,)`` per candidate, whether it aims at the cube.
        chosen: the index of the candidate that ran.
    """

    episode: int
    step: int
    grounded: np.ndarray
    chosen: int

    @property
    def share_all(self) -> float:
        """Grounded share among all candidates (also what a uniform random pick among them is, on average)."""
        return float(self.grounded.mean())

    @property
    def chosen_grounded(self) -> bool:
        return bool(self.grounded[self.chosen])


def summarize(steps: list[StepModes]) -> dict[str, float | int]:
    """Grounded shares over the approach steps: among all candidates, among the picks, per step and averaged
    per episode first (episodes weigh equally, whatever their number of steps), with the per-episode paired
    difference picks - all and its 95% interval (normal approximation over episodes; ``None`` from one episode),
    and both shares at each replanning step (``by_step``: the first step is where a mode is committed to)."""
    steps = [s for s in steps if s.step < APPROACH_STEPS]
    episodes = sorted({s.episode for s in steps})
    per_episode = np.array([[np.mean([s.share_all for s in steps if s.episode == e]),
                             np.mean([s.chosen_grounded for s in steps if s.episode == e])] for e in episodes])
    diffs = per_episode[:, 1] - per_episode[:, 0]
    half = 1.96 * diffs.std(ddof=1) / np.sqrt(len(diffs)) if len(diffs) > 1 else None
    return {
        "episodes": len(episodes),
        "steps": len(steps),
        "candidates": int(sum(len(s.grounded) for s in steps)),
        "share_all_steps": float(np.mean([s.share_all for s in steps])),
        "share_picked_steps": float(np.mean([s.chosen_grounded for s in steps])),
        "share_all_episodes": float(per_episode[:, 0].mean()),
        "share_picked_episodes": float(per_episode[:, 1].mean()),
        "picked_minus_all": float(diffs.mean()),
        "picked_minus_all_ci95": None if half is None else (float(diffs.mean() - half), float(diffs.mean() + half)),
        "by_step": [{"step": step, "steps": len(at_step), "share_all": float(np.mean([s.share_all for s in at_step])),
                     "share_picked": float(np.mean([s.chosen_grounded for s in at_step]))}
                    for step in sorted({s.step for s in steps})
                    for at_step in [[s for s in steps if s.step == step]]],
    }


def step_modes(
    lines: Iterable[dict],
    cube_xy: Callable[[int], np.ndarray],
    to_env_units: Callable[[np.ndarray], np.ndarray],
) -> list[StepModes]:
    """The modes of the recorded replanning steps before ``APPROACH_STEPS``.

    Args:
        lines: ``sdn_candidates.jsonl`` records (``--policy.sdn.record_candidates=true``), each with
            ``episode_ix``, ``step``, ``chosen`` and ``positives`` (N, L, D) in the policy's normalised output space.
        cube_xy: the cube's initial (x, y) of an episode, from its index.
        to_env_units: the policy's postprocessor on an ``(N, L, D)`` array (normalised -> joint targets).
    """
    modes = []
    for line in lines:
        if line["step"] >= APPROACH_STEPS:
            continue
        chunks = to_env_units(np.asarray(line["positives"], dtype=np.float32))
        modes.append(StepModes(line["episode_ix"], line["step"],
                               grounded(aim_points(chunks), cube_xy(line["episode_ix"])), int(line["chosen"])))
    return modes
