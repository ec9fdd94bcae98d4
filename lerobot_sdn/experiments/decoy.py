"""Which mode a candidate chunk belongs to in the decoy experiment: grasping at the cube, or at the decoy region.

A policy trained on grounded and decoy demonstrations (``scripted_expert.decoy_target``) has two ways to reach:
towards the cube, wherever it is, or towards the decoy region, wherever the cube is. A candidate's *aim point*
is where its right gripper would grasp at the candidate's lowest point (the approach descends monotonically
until the grasp, so the lowest point is where it is heading, or where it grasps); the candidate is *grounded*
when that point is nearer, in x and y, to the cube than to the decoy region (its nearest point). An imprecise
policy aims near neither; the summary says how many candidates aim within ``NEAR_M`` of each.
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

NEAR_M = 0.05
"""An aim point this close (in x, y) to the cube or to the decoy region is *near* it. From the second replanning
step (``NEAR_FROM_STEP``) on, the expert's own chunks aim within 1.2 cm of their target and at least 9.9 cm from
the other (seeds 0-196), so a candidate near neither is not one of the demonstrated motions."""

NEAR_FROM_STEP = 32
"""The first replanning step whose candidates are counted for ``near``: the expert's chunk from step 0 ends before
its descent does, up to 9 cm short of its target."""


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


def aim_distances(aims: np.ndarray, cube_xy: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Distances in the plane from each aim point ``(..., 3)`` to the cube at ``cube_xy`` ``(2,)`` and to the
    decoy region."""
    return np.linalg.norm(aims[..., :2] - np.asarray(cube_xy), axis=-1), distance_to_region(aims[..., :2])


@dataclass
class StepModes:
    """The modes of one replanning step's candidates in one environment.

    Attributes:
        episode: episode index within the run (its seed is the run's ``--seed`` plus this).
        step: the environment step of the replanning call.
        to_cube: ``(N,)`` per candidate, the distance (m, in x and y) from its aim point to the cube.
        to_decoy: ``(N,)`` the same to the decoy region.
        chosen: the index of the candidate that ran.
    """

    episode: int
    step: int
    to_cube: np.ndarray
    to_decoy: np.ndarray
    chosen: int

    @property
    def grounded(self) -> np.ndarray:
        """``(N,)`` whether each candidate aims nearer to the cube than to the decoy region."""
        return self.to_cube < self.to_decoy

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
    both shares at each replanning step (``by_step``: the first step is where a mode is committed to), and how
    precise the aims are: the shares of all candidates, and of the picks, aiming within ``NEAR_M`` of the cube,
    of the decoy region, or of neither (``near``, pooled over the steps from ``NEAR_FROM_STEP``; per step in
    ``by_step``)."""
    steps = [s for s in steps if s.step < APPROACH_STEPS]
    episodes = sorted({s.episode for s in steps})
    per_episode = np.array([[np.mean([s.share_all for s in steps if s.episode == e]),
                             np.mean([s.chosen_grounded for s in steps if s.episode == e])] for e in episodes])
    diffs = per_episode[:, 1] - per_episode[:, 0]
    half = 1.96 * diffs.std(ddof=1) / np.sqrt(len(diffs)) if len(diffs) > 1 else None
    by_step = {step: [s for s in steps if s.step == step] for step in sorted({s.step for s in steps})}
    counted_for_near = [s for s in steps if s.step >= NEAR_FROM_STEP]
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
        "near": {"all": near_shares(counted_for_near, picked=False),
                 "picked": near_shares(counted_for_near, picked=True)},
        "by_step": [{"step": step, "steps": len(group), "share_all": float(np.mean([s.share_all for s in group])),
                     "share_picked": float(np.mean([s.chosen_grounded for s in group])),
                     "near_all": near_shares(group, picked=False)}
                    for step, group in by_step.items()],
    }


def near_shares(steps: list[StepModes], picked: bool) -> dict[str, float] | None:
    """Shares of the candidates of ``steps`` (only the picks when ``picked``) aiming within ``NEAR_M`` of the cube,
    of the decoy region, and of neither (a candidate can be near both); ``None`` without steps."""
    if not steps:
        return None
    to_cube = np.concatenate([s.to_cube[[s.chosen]] if picked else s.to_cube for s in steps])
    to_decoy = np.concatenate([s.to_decoy[[s.chosen]] if picked else s.to_decoy for s in steps])
    return {"cube": float(np.mean(to_cube < NEAR_M)), "decoy": float(np.mean(to_decoy < NEAR_M)),
            "neither": float(np.mean((to_cube >= NEAR_M) & (to_decoy >= NEAR_M)))}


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
        to_cube, to_decoy = aim_distances(aim_points(chunks), cube_xy(line["episode_ix"]))
        modes.append(StepModes(line["episode_ix"], line["step"], to_cube, to_decoy, int(line["chosen"])))
    return modes
