"""Which mode a candidate chunk belongs to: reaching for the task's object, or for the place of a second,
demonstrated mode.

Two experiments have such a second mode. In the decoy experiment, a policy trained on grounded and decoy
demonstrations (``scripted_expert.decoy_target``) reaches towards the cube, wherever it is, or towards the decoy
region, wherever the cube is. On the two-cube task (:mod:`lerobot_sdn.envs.two_cubes`), a policy trained on
demonstrations that sometimes hand over the wrong cube reaches for the target cube or for the other one. A
candidate's *aim point* is where its right gripper would grasp at the candidate's lowest point (the approach
descends monotonically until the grasp, so the lowest point is where it is heading, or where it grasps); the
candidate is *grounded* when that point is nearer, in x and y, to the target than to the other mode's place (a
region: its nearest point; a cube: a region of one point). An imprecise policy aims near neither; the summary
says how many candidates aim within ``NEAR_M`` of each.
"""

from __future__ import annotations

from collections.abc import Callable, Iterable, Iterator
from dataclasses import dataclass

import numpy as np
from scipy.stats import ttest_1samp

from lerobot_sdn.envs.kinematics import right_grasp_points
from lerobot_sdn.envs.scripted_expert import DECOY_REGION, object_poses
from lerobot_sdn.envs.two_cubes import cube_pose, other_cube, target_cube

APPROACH_STEPS = 150
"""Replanning steps before this env step are classified: the expert's right gripper closes at its grasp point
over steps 130-170, so until then a candidate's lowest point says where it is going to grasp."""

NEAR_M = 0.05
"""An aim point this close (in x, y) to the target or to the other mode's place is *near* it. From the second
replanning step (``NEAR_FROM_STEP``) on, the expert's own chunks aim within 1.2 cm of their target and at least
9.9 cm from the other (TransferCube and its decoys, seeds 0-196), so a candidate near neither is not one of the
demonstrated motions. The two cubes are at least 10 cm apart in y (``two_cubes.BLUE_REGION``), so no aim point
is near both."""

Region = tuple[tuple[float, float], tuple[float, float]]
"""An axis-aligned rectangle ``((x_low, x_high), (y_low, y_high))`` in the table's plane (m)."""

DECOY_LABELS = ("cube", "decoy")
"""Names of the target and of the other mode in the decoy experiment's summary."""

TWO_CUBE_LABELS = ("target", "other_cube")
"""The same on the two-cube task."""

NEAR_FROM_STEP = 32
"""The first replanning step whose candidates are counted for ``near``: the expert's chunk from step 0 ends before
its descent does, up to 9 cm short of its target."""

AIM_STEPS_FILE = "aim_steps.jsonl"
"""A run's (or a part's) :class:`StepModes`, one line each, as ``run.py modes`` keeps them beside the recorded
candidates: a few hundred bytes a step where the candidates take megabytes, so a committed part keeps these and
its modes can be summarised on a machine that never had its candidates."""


def aim_points(chunks: np.ndarray) -> np.ndarray:
    """``(..., 3)`` the right gripper's grasp point at the lowest step of each chunk of joint-space actions
    ``(..., L, 14)`` (in the environment's units, after the policy's postprocessor)."""
    points = right_grasp_points(chunks)  # (..., L, 3)
    lowest = points[..., 2].argmin(axis=-1)
    return np.take_along_axis(points, lowest[..., None, None], axis=-2)[..., 0, :]


def point_region(xy: np.ndarray) -> Region:
    """The region of one point (x, y): a cube's place as a second mode."""
    x, y = (float(v) for v in xy[:2])
    return (x, x), (y, y)


def mode_places(task_name: str, seed: int) -> tuple[np.ndarray, Region]:
    """Where episode ``seed`` of ``task_name`` puts the target, ``(x, y)``, and the other mode's place: the decoy
    region on ``transfer_cube``, the cube that is not the target on a two-cube task."""
    poses = object_poses(task_name, seed)
    if task_name == "transfer_cube":
        return poses[:2], DECOY_REGION
    target = target_cube(task_name, seed)
    return cube_pose(poses, target)[:2], point_region(cube_pose(poses, other_cube(target)))


def distance_to_region(xy: np.ndarray, region: Region = DECOY_REGION) -> np.ndarray:
    """Distance in the plane from points ``(..., 2)`` to the nearest point of an axis-aligned rectangle
    ``((x_low, x_high), (y_low, y_high))`` (0 inside)."""
    (x_low, x_high), (y_low, y_high) = region
    dx = np.maximum(np.maximum(x_low - xy[..., 0], xy[..., 0] - x_high), 0.0)
    dy = np.maximum(np.maximum(y_low - xy[..., 1], xy[..., 1] - y_high), 0.0)
    return np.hypot(dx, dy)


def aim_distances(aims: np.ndarray, target_xy: np.ndarray, other: Region = DECOY_REGION
                  ) -> tuple[np.ndarray, np.ndarray]:
    """Distances in the plane from each aim point ``(..., 3)`` to the target at ``target_xy`` ``(2,)`` and to the
    other mode's place ``other``."""
    return np.linalg.norm(aims[..., :2] - np.asarray(target_xy), axis=-1), distance_to_region(aims[..., :2], other)


@dataclass
class StepModes:
    """The modes of one replanning step's candidates in one environment.

    Attributes:
        episode: episode index within the run (its seed is the run's ``--seed`` plus this).
        step: the environment step of the replanning call.
        to_target: ``(N,)`` per candidate, the distance (m, in x and y) from its aim point to the target.
        to_other: ``(N,)`` the same to the other mode's place.
        chosen: the index of the candidate that ran.
    """

    episode: int
    step: int
    to_target: np.ndarray
    to_other: np.ndarray
    chosen: int

    @property
    def grounded(self) -> np.ndarray:
        """``(N,)`` whether each candidate aims nearer to the target than to the other mode's place."""
        return self.to_target < self.to_other

    @property
    def share_all(self) -> float:
        """Grounded share among all candidates (also what a uniform random pick among them is, on average)."""
        return float(self.grounded.mean())

    @property
    def chosen_grounded(self) -> bool:
        return bool(self.grounded[self.chosen])


def steps_to_lines(steps: Iterable[StepModes]) -> Iterator[dict]:
    """:data:`AIM_STEPS_FILE` records of ``steps`` (JSON-ready)."""
    for s in steps:
        yield {"episode": s.episode, "step": s.step, "to_target": s.to_target.tolist(),
               "to_other": s.to_other.tolist(), "chosen": s.chosen}


def steps_from_lines(lines: Iterable[dict]) -> list[StepModes]:
    """The :class:`StepModes` of :data:`AIM_STEPS_FILE` records."""
    return [StepModes(line["episode"], line["step"], np.asarray(line["to_target"]), np.asarray(line["to_other"]),
                      line["chosen"]) for line in lines]


def summarize(steps: list[StepModes], labels: tuple[str, str] = DECOY_LABELS) -> dict[str, float | int]:
    """Grounded shares over the approach steps: among all candidates, among the picks, per step and averaged
    per episode first (episodes weigh equally, whatever their number of steps), with the per-episode paired
    difference picks - all with its 95% interval (normal approximation over episodes) and the two-sided p of a
    one-sample t-test against 0 (both ``None`` from one episode),
    both shares at each replanning step (``by_step``: the first step is where a mode is committed to), and how
    precise the aims are: the shares of all candidates, and of the picks, aiming within ``NEAR_M`` of the target,
    of the other mode's place, or of neither (``near``, keyed by ``labels`` and ``neither``, pooled over the steps
    from ``NEAR_FROM_STEP``; per step in ``by_step``)."""
    steps = [s for s in steps if s.step < APPROACH_STEPS]
    episodes = sorted({s.episode for s in steps})
    per_episode = np.array([[np.mean([s.share_all for s in steps if s.episode == e]),
                             np.mean([s.chosen_grounded for s in steps if s.episode == e])] for e in episodes])
    diffs = per_episode[:, 1] - per_episode[:, 0]
    half = 1.96 * diffs.std(ddof=1) / np.sqrt(len(diffs)) if len(diffs) > 1 else None
    p_value = None
    if len(diffs) > 1:  # a one-sample t-test of the shift against 0; without spread it is exact
        spread = diffs.std(ddof=1) > 0
        p_value = float(ttest_1samp(diffs, 0.0).pvalue) if spread else float(diffs.mean() == 0)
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
        "picked_minus_all_p": p_value,
        "near": {"all": near_shares(counted_for_near, picked=False, labels=labels),
                 "picked": near_shares(counted_for_near, picked=True, labels=labels)},
        "by_step": [{"step": step, "steps": len(group), "share_all": float(np.mean([s.share_all for s in group])),
                     "share_picked": float(np.mean([s.chosen_grounded for s in group])),
                     "near_all": near_shares(group, picked=False, labels=labels)}
                    for step, group in by_step.items()],
    }


def near_shares(steps: list[StepModes], picked: bool, labels: tuple[str, str] = DECOY_LABELS
                ) -> dict[str, float] | None:
    """Shares of the candidates of ``steps`` (only the picks when ``picked``) aiming within ``NEAR_M`` of the
    target, of the other mode's place, and of neither, keyed by ``labels`` and ``neither`` (a candidate can be near
    both of a decoy experiment's); ``None`` without steps."""
    if not steps:
        return None
    to_target = np.concatenate([s.to_target[[s.chosen]] if picked else s.to_target for s in steps])
    to_other = np.concatenate([s.to_other[[s.chosen]] if picked else s.to_other for s in steps])
    return {labels[0]: float(np.mean(to_target < NEAR_M)), labels[1]: float(np.mean(to_other < NEAR_M)),
            "neither": float(np.mean((to_target >= NEAR_M) & (to_other >= NEAR_M)))}


def step_modes(
    lines: Iterable[dict],
    places: Callable[[int], tuple[np.ndarray, Region]],
    to_env_units: Callable[[np.ndarray], np.ndarray],
) -> list[StepModes]:
    """The modes of the recorded replanning steps before ``APPROACH_STEPS``.

    Args:
        lines: ``sdn_candidates.jsonl`` records (``--policy.sdn.record_candidates=true``), each with
            ``episode_ix``, ``step``, ``chosen`` and ``positives`` (N, L, D) in the policy's normalised output space.
        places: an episode's target (its initial x, y) and the other mode's place, from the episode's index
            (:func:`mode_places` of its seed).
        to_env_units: the policy's postprocessor on an ``(N, L, D)`` array (normalised -> joint targets).
    """
    modes = []
    for line in lines:
        if line["step"] >= APPROACH_STEPS:
            continue
        episode = line["episode_ix"]
        chunks = to_env_units(np.asarray(line["positives"], dtype=np.float32))
        to_target, to_other = aim_distances(aim_points(chunks), *places(episode))
        modes.append(StepModes(episode, line["step"], to_target, to_other, int(line["chosen"])))
    return modes
