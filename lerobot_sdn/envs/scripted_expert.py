"""Scripted expert for gym-aloha TransferCube and Insertion (ACT's recipe, written for this project).

1. Plan end-effector waypoints from the objects' sampled poses (the same ``sample_box_pose(seed)`` /
   ``sample_insertion_pose(seed)`` that gym-aloha's ``reset(seed)`` uses).
2. Drive the two grippers through them in gym-aloha's mocap end-effector model (physics only, no rendering)
   and record the arm joint angles: that is the joint trajectory.
3. The joint trajectory, with the planned gripper openings, is the action sequence for the official joint-space
   env (``gym_aloha/AlohaTransferCube-v0`` / ``AlohaInsertion-v0``); success is judged there.

Decoy demonstrations (:func:`decoy_target`, ``plan_poses`` of :func:`joint_trajectory`) run the same reach,
grasp and hand-over motion aimed at a location drawn independently of the cube, while the cube stays where
gym-aloha put it: a policy trained on a mix of both has an object-independent mode by construction.

On the two-cube tasks (:mod:`lerobot_sdn.envs.two_cubes`) the same motion hands over either cube
(:func:`planned_poses` with ``cube``): the target by default, the other cube for a wrong-object demonstration.

MuJoCo 3 note: with gym-aloha's weld constraint (``solimp=".25 .25 0.001"``) the gripper lags its mocap target
by centimetres and grasps fail; the mocap model is compiled with the stiffer ``WELD_SOLIMP`` (tracking error of
a few mm). Only step 2 uses the mocap model; the judged replay runs in the unmodified joint model.
"""

from __future__ import annotations

from dataclasses import dataclass

import mujoco
import numpy as np
from gym_aloha.constants import (
    ASSETS_DIR,
    DT,
    PUPPET_GRIPPER_POSITION_CLOSE,
    START_ARM_POSE,
    unnormalize_puppet_gripper_position,
)
from gym_aloha.tasks.sim import BOX_POSE
from gym_aloha.utils import sample_box_pose, sample_insertion_pose

from lerobot_sdn.envs.aloha_fast import make_joint_env
from lerobot_sdn.envs.two_cubes import (
    CUBES,
    TWO_CUBE_TASKS,
    cube_pose,
    cube_poses,
    target_cube,
    two_cube_spec,
)

EPISODE_STEPS = 400
"""Control steps per episode (lerobot's ``aloha`` ``episode_length``)."""

WELD_SOLIMP = (0.9, 0.95, 0.001, 0.5, 2.0)
"""Impedance of the mocap-to-gripper welds under MuJoCo 3 (gym-aloha's XML has ``.25 .25 0.001``)."""

GRIPPER_OPEN = 1.0
GRIPPER_CLOSED = 0.0

DECOY_REGION = ((0.0, 0.2), (0.7, 0.8))
"""x and y ranges (m) of decoy grasp targets: the cube's x range (gym-aloha draws the cube in x 0-0.2, y 0.4-0.6),
10 cm past the far edge of its y range; the expert reaches and grasps there (a cube placed there is handed
over), and the 240x320 camera's centre crop sees it."""

DECOY_STREAM = 20_261_214
"""Entropy mixed with the episode seed for decoy targets, so they come from a generator of their own."""

# Poses of the grippers at START_ARM_POSE (gym-aloha's ``initialize_robots`` puts the mocaps there).
_START_XYZ = {"left": np.array([-0.31718881, 0.5, 0.29525084]), "right": np.array([0.31718881, 0.49999888, 0.29525084])}
_START_QUAT = np.array([1.0, 0.0, 0.0, 0.0])


@dataclass(frozen=True)
class Waypoint:
    """Where one gripper should be at control step ``step``; linear interpolation in between."""

    step: int
    """Control step at which the gripper reaches this pose."""

    xyz: tuple[float, float, float]
    """Gripper position in the world frame (m)."""

    quat: tuple[float, float, float, float]
    """Gripper orientation, unit quaternion (w, x, y, z)."""

    gripper: float
    """Normalised gripper opening: 0 closed, 1 open (gym-aloha's action convention)."""


def rotated(quat: np.ndarray, axis: tuple[float, float, float], degrees: float) -> tuple[float, ...]:
    """``quat`` followed by a rotation of ``degrees`` about ``axis`` (in the rotated frame)."""
    turn = np.zeros(4)
    mujoco.mju_axisAngle2Quat(turn, np.asarray(axis, dtype=np.float64), np.deg2rad(degrees))
    out = np.zeros(4)
    mujoco.mju_mulQuat(out, np.asarray(quat, dtype=np.float64), turn)
    return tuple(out)


def pose_at(waypoints: list[Waypoint], step: int) -> tuple[np.ndarray, np.ndarray, float]:
    """Interpolated (xyz, unit quat, gripper) of a gripper at ``step`` (held after the last waypoint)."""
    if step <= waypoints[0].step:
        first = waypoints[0]
        return np.array(first.xyz), np.array(first.quat), first.gripper
    for before, after in zip(waypoints, waypoints[1:], strict=False):
        if before.step <= step <= after.step:
            frac = (step - before.step) / (after.step - before.step)
            xyz = (1 - frac) * np.array(before.xyz) + frac * np.array(after.xyz)
            quat = (1 - frac) * np.array(before.quat) + frac * np.array(after.quat)
            gripper = (1 - frac) * before.gripper + frac * after.gripper
            return xyz, quat / np.linalg.norm(quat), gripper
    last = waypoints[-1]
    return np.array(last.xyz), np.array(last.quat), last.gripper


def _path(side: str, quat: tuple[float, ...], stops: list[tuple[int, np.ndarray, float]]) -> list[Waypoint]:
    """Waypoints of one gripper: from its start pose (closed) through ``stops`` (step, xyz, gripper) at a fixed
    orientation, then held until the end of the episode."""
    start = Waypoint(0, tuple(_START_XYZ[side]), tuple(_START_QUAT), GRIPPER_CLOSED)
    moves = [Waypoint(step, tuple(xyz), quat, gripper) for step, xyz, gripper in stops]
    return [start, *moves, Waypoint(EPISODE_STEPS, moves[-1].xyz, quat, moves[-1].gripper)]


def transfer_cube_plan(cube_xyz: np.ndarray) -> dict[str, list[Waypoint]]:
    """The right gripper picks the cube up and brings it to a meeting point above the table centre; the left
    gripper takes it there; the right one lets go and backs off."""
    meet = np.array([0.0, 0.5, 0.25])
    grasp = cube_xyz + [0, 0, -0.015]
    receive = meet + [0.02, 0, -0.02]
    o, c = GRIPPER_OPEN, GRIPPER_CLOSED
    right = [(90, cube_xyz + [0, 0, 0.08], o), (130, grasp, o), (170, grasp, c), (200, meet + [0.05, 0, 0], c),
             (220, meet, c), (310, meet, o), (360, meet + [0.1, 0, 0], o)]
    left = [(100, meet + [-0.1, 0, -0.02], o), (260, receive, o), (310, receive, c),
            (360, meet + [-0.1, 0, -0.02], c)]
    return {
        "right": _path("right", rotated(_START_QUAT, (0, 1, 0), -60), right),  # tilted down towards the cube
        "left": _path("left", rotated(_START_QUAT, (1, 0, 0), 90), left),  # fingers across the cube's grip
    }


def _lift_and_join(object_xyz: np.ndarray, joint_xyz: np.ndarray, outward: float) -> list[tuple]:
    """Stops that grasp an object, lift it to ``outward`` metres beside ``joint_xyz`` and push it halfway in."""
    grasp = object_xyz + [0, 0, -0.03]
    o, c = GRIPPER_OPEN, GRIPPER_CLOSED
    return [(120, object_xyz + [0, 0, 0.08], o), (170, grasp, o), (220, grasp, c),
            (285, joint_xyz + [outward, 0, 0], c), (340, joint_xyz + [outward / 2, 0, 0], c)]


def insertion_plan(peg_xyz: np.ndarray, socket_xyz: np.ndarray) -> dict[str, list[Waypoint]]:
    """Each gripper lifts its object (right: peg, left: socket); they meet above the table centre and the peg
    is pushed into the socket."""
    meet = np.array([0.0, 0.5, 0.15])
    peg_lift = np.array([0, 0, 0.00715])  # the peg is held below its centre: raise it to the socket's axis
    return {
        "left": _path("left", rotated(_START_QUAT, (0, 1, 0), 60), _lift_and_join(socket_xyz, meet, -0.1)),
        "right": _path("right", rotated(_START_QUAT, (0, 1, 0), -60), _lift_and_join(peg_xyz, meet + peg_lift, 0.1)),
    }


@dataclass(frozen=True)
class ExpertTask:
    """One gym-aloha task as the expert sees it."""

    mocap_xml: str
    """gym-aloha's end-effector (mocap) model of the task."""

    object_qpos: slice
    """Where the objects' free-joint poses sit in ``qpos`` (after the 16 robot joints)."""


EXPERT_TASKS = {
    "transfer_cube": ExpertTask("bimanual_viperx_end_effector_transfer_cube.xml", slice(16, 23)),
    "insertion": ExpertTask("bimanual_viperx_end_effector_insertion.xml", slice(16, 30)),
    **{
        task: ExpertTask("bimanual_viperx_end_effector_transfer_cube.xml", slice(16, 30))
        for task in TWO_CUBE_TASKS
    },
}
"""gym-aloha task name -> what the expert needs to know about it."""


def object_poses(task_name: str, seed: int) -> np.ndarray:
    """The objects' initial poses that gym-aloha's ``reset(seed)`` puts in ``BOX_POSE``."""
    if task_name == "transfer_cube":
        return sample_box_pose(seed)
    if task_name in TWO_CUBE_TASKS:
        return cube_poses(seed)
    return np.concatenate(sample_insertion_pose(seed))


def planned_poses(task_name: str, seed: int, cube: str | None = None) -> np.ndarray:
    """What the expert plans for in episode ``seed`` (as :func:`plan` takes it): the objects' poses, or on a
    two-cube task the pose of ``cube`` (default: the episode's target)."""
    poses = object_poses(task_name, seed)
    if task_name not in TWO_CUBE_TASKS:
        if cube is not None:
            raise ValueError(f"scripted expert: {task_name!r} has one way to succeed; a cube is chosen on "
                             f"{TWO_CUBE_TASKS} only")
        return poses
    return cube_pose(poses, target_cube(task_name, seed) if cube is None else cube)


def decoy_target(seed: int) -> np.ndarray:
    """A decoy pose (x, y, z, quaternion) for the TransferCube episode ``seed``, uniform in ``DECOY_REGION``
    at the cube's height. It is drawn from its own generator (numpy's PCG64 seeded with ``(DECOY_STREAM,
    seed)``), not from gym-aloha's ``RandomState(seed)`` that places the cube, so it is independent of the
    cube's pose."""
    rng = np.random.default_rng((DECOY_STREAM, seed))
    (x_low, x_high), (y_low, y_high) = DECOY_REGION
    cube_z = sample_box_pose(seed)[2]
    return np.array([rng.uniform(x_low, x_high), rng.uniform(y_low, y_high), cube_z, 1.0, 0.0, 0.0, 0.0])


def plan(task_name: str, poses: np.ndarray) -> dict[str, list[Waypoint]]:
    """Waypoints of both grippers for objects at ``poses`` (as :func:`planned_poses`: on a TransferCube task,
    the pose of the cube to hand over)."""
    if task_name == "insertion":
        return insertion_plan(poses[:3], poses[7:10])
    return transfer_cube_plan(poses[:3])


def load_mocap_model(task_name: str) -> mujoco.MjModel:
    """gym-aloha's mocap model of ``task_name`` (with the blue cube on the two-cube tasks) with the stiffer
    welds (``WELD_SOLIMP``)."""
    mocap_xml = EXPERT_TASKS[task_name].mocap_xml
    if task_name in TWO_CUBE_TASKS:
        spec = two_cube_spec(mocap_xml)
    else:
        spec = mujoco.MjSpec.from_file(str(ASSETS_DIR / mocap_xml))
    for weld in spec.equalities:
        weld.solimp = np.array(WELD_SOLIMP)
    return spec.compile()


def joint_trajectory(
    task_name: str, seed: int, model: mujoco.MjModel | None = None, plan_poses: np.ndarray | None = None
) -> np.ndarray:
    """Actions ``(EPISODE_STEPS, 14)`` for the joint-space env reset with ``seed``: per step, the arm joints
    the mocap model reached and the planned gripper openings (gym-aloha's action layout).

    The grippers' waypoints are planned for objects at ``plan_poses`` (default: :func:`planned_poses`; a decoy
    target or the other cube of a two-cube task aims the motion elsewhere), while the objects stay where
    ``seed`` puts them."""
    if task_name not in EXPERT_TASKS:
        raise ValueError(f"scripted expert: unknown task {task_name!r}; known: {sorted(EXPERT_TASKS)}")
    model = model if model is not None else load_mocap_model(task_name)
    data = mujoco.MjData(model)
    poses = object_poses(task_name, seed)
    waypoints = plan(task_name, planned_poses(task_name, seed) if plan_poses is None else plan_poses)
    data.qpos[:16] = START_ARM_POSE
    data.qpos[EXPERT_TASKS[task_name].object_qpos] = poses
    for index, side in enumerate(("left", "right")):
        data.mocap_pos[index] = _START_XYZ[side]
        data.mocap_quat[index] = _START_QUAT
    data.ctrl[:] = [PUPPET_GRIPPER_POSITION_CLOSE, -PUPPET_GRIPPER_POSITION_CLOSE] * 2
    mujoco.mj_forward(model, data)
    substeps = round(DT / model.opt.timestep)
    actions = np.zeros((EPISODE_STEPS, 14))
    for step in range(EPISODE_STEPS):
        grippers = []
        for index, side in enumerate(("left", "right")):
            xyz, quat, gripper = pose_at(waypoints[side], step)
            data.mocap_pos[index] = xyz
            data.mocap_quat[index] = quat
            grippers.append(gripper)
        opening = [unnormalize_puppet_gripper_position(g) for g in grippers]
        data.ctrl[:] = [opening[0], -opening[0], opening[1], -opening[1]]
        mujoco.mj_step(model, data, nstep=substeps)
        actions[step, :6] = data.qpos[:6]
        actions[step, 6] = grippers[0]
        actions[step, 7:13] = data.qpos[8:14]
        actions[step, 13] = grippers[1]
    return actions


def _joint_env_reset(task_name: str, seed: int):
    """The official joint-space physics (no rendering) reset as gym-aloha's ``reset(seed)`` resets it."""
    env = make_joint_env(task_name, height=1, width=1, cameras=())
    if task_name in TWO_CUBE_TASKS:
        env.task.target = target_cube(task_name, seed)
    BOX_POSE[0] = object_poses(task_name, seed)  # what gym-aloha's reset(seed) does before env.reset()
    env.reset()
    return env


def replay_rewards(task_name: str, seed: int, actions: np.ndarray) -> np.ndarray:
    """Rewards (0..4) of ``actions`` replayed in the official joint-space physics reset with ``seed`` (no
    rendering); on a two-cube task, the target cube's."""
    env = _joint_env_reset(task_name, seed)
    return np.array([env.step(action).reward for action in actions])


def replay_cube_stages(task_name: str, seed: int, actions: np.ndarray) -> dict[str, np.ndarray]:
    """Each cube's transfer stage (0..4, ``two_cubes.transfer_stage``) per step of ``actions`` replayed on a
    two-cube task as :func:`replay_rewards` replays them."""
    env = _joint_env_reset(task_name, seed)
    stages = []
    for action in actions:
        env.step(action)
        stages.append(env.task.stages)
    return {cube: np.array([step[cube] for step in stages]) for cube in CUBES}


def first_transfer(stages: dict[str, np.ndarray]) -> str | None:
    """The cube handed over first (stage 4; the gym env's episode ends there), ``None`` if neither is."""
    steps = {cube: np.flatnonzero(stage == 4) for cube, stage in stages.items()}
    done = {cube: hits[0] for cube, hits in steps.items() if len(hits)}
    return min(done, key=done.get) if done else None


def hands_over(task_name: str, seed: int, actions: np.ndarray, cube: str | None = None) -> bool:
    """Whether ``actions`` replayed in the joint env reach the full reward (4, gym-aloha's ``is_success``); on
    a two-cube task, whether they hand over ``cube`` (default: the target) before the other one."""
    if task_name not in TWO_CUBE_TASKS:
        return bool((replay_rewards(task_name, seed, actions) == 4).any())
    wanted = target_cube(task_name, seed) if cube is None else cube
    return first_transfer(replay_cube_stages(task_name, seed, actions)) == wanted


def expert_succeeds(task_name: str, seed: int, cube: str | None = None) -> bool:
    """Whether the scripted expert's episode ``seed`` :func:`hands_over` ``cube`` (default: the target)."""
    actions = joint_trajectory(task_name, seed, plan_poses=planned_poses(task_name, seed, cube))
    return hands_over(task_name, seed, actions, cube)
