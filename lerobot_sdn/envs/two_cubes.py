"""Two-cube TransferCube: gym-aloha's red cube and a blue cube of the same size and physics, on one table.

The scene is gym-aloha's ``bimanual_viperx_transfer_cube.xml`` (or its end-effector twin for the scripted
expert) with a copy of its red cube's body attached at load time through ``mujoco.MjSpec``: every joint,
inertia, contact and friction parameter is the red cube's, only the names (``blue_box``) and the colour
differ. The blue body comes after the red one, so ``qpos[16:23]`` is still the red cube (as in gym-aloha) and
``qpos[23:30]`` the blue one.

Poses (:func:`cube_poses`): the red cube is where gym-aloha's ``sample_box_pose(seed)`` puts it (x 0-0.2 m, y
0.4-0.6 m), so every seed places it as in TransferCube; the blue cube is uniform in a region beyond it
(:data:`BLUE_REGION`, y 0.7-0.85 m), drawn from a generator of its own seeded with ``(BLUE_STREAM, seed)``.
The regions are disjoint and 10 cm apart in y, so the cubes never overlap and no pose is ever redrawn: the two
poses are independent (rejecting overlaps within one shared region would correlate them, -0.3 at an 8 cm
separation).

Success (:func:`transfer_stage`) is gym-aloha's TransferCube reward rule, applied to one named cube: 4 when
the left gripper holds it off the table. Which cube is the target is the task's (:data:`TWO_CUBE_TASKS`):
always red for ``transfer_cube_distractor``; drawn per seed (:func:`instructed_cube`) for
``transfer_cube_instruction``. Handing over the other cube is ``wrong_object``.
"""

from __future__ import annotations

from collections.abc import Iterable

import mujoco
import numpy as np
from gym_aloha.constants import ASSETS_DIR, START_ARM_POSE
from gym_aloha.tasks.sim import BOX_POSE, TransferCubeTask
from gym_aloha.utils import sample_box_pose

CUBES = ("red", "blue")
"""The cubes, in ``qpos`` (and mask label) order."""

CUBE_BODIES = {"red": "box", "blue": "blue_box"}
"""MuJoCo body of each cube (the red one is gym-aloha's)."""

CUBE_GEOMS = {"red": "red_box", "blue": "blue_box"}
"""MuJoCo geom of each cube, the names gym-aloha's reward rule looks for in contacts."""

CUBE_QPOS = {"red": slice(16, 23), "blue": slice(23, 30)}
"""Where each cube's free-joint pose sits in ``qpos`` (after the 16 robot joints)."""

BLUE_RGBA = (0.0, 0.2, 1.0, 1.0)
"""Colour of the blue cube (gym-aloha's red cube is ``1 0 0 1``)."""

CUBE_Z = 0.05
"""Height (m) of both cubes' centres at reset: gym-aloha's ``sample_box_pose`` z (the cube resting on the
table)."""

BLUE_PREFIX = "blue_"
"""Prefix of the copied body's names before they are set (MuJoCo needs unique names while attaching)."""

RED_REGION = ((0.0, 0.2), (0.4, 0.6))
"""x and y ranges (m) of the red cube: gym-aloha's ``sample_box_pose``."""

BLUE_REGION = ((0.0, 0.2), (0.7, 0.85))
"""x and y ranges (m) of the blue cube: the red region's x range, 10 cm beyond it in y (room for the open
gripper, whose fingers open up to 5.7 cm each side of its centre), and 15 cm deep, so that the centre crop
(128x160) of a 240x320 top camera sees the whole cube (at y = 0.9 it would touch the crop's edge)."""

BLUE_STREAM = 20_260_523
"""Entropy mixed with the episode seed for the blue cube's pose, so it comes from a generator of its own."""

TARGET_STREAM = 20_260_524
"""Entropy mixed with the episode seed for the instructed cube of ``transfer_cube_instruction``."""

TWO_CUBE_TASKS = ("transfer_cube_distractor", "transfer_cube_instruction")
"""gym-aloha-style task names of the two-cube scene: red target always, and target named per seed."""

GeomPair = tuple[str, str]


def other_cube(cube: str) -> str:
    """The cube that is not ``cube``."""
    if cube not in CUBES:
        raise ValueError(f"unknown cube {cube!r}; known: {CUBES}")
    return CUBES[1 - CUBES.index(cube)]


def two_cube_spec(xml_name: str = "bimanual_viperx_transfer_cube.xml") -> mujoco.MjSpec:
    """gym-aloha's ``xml_name`` (a TransferCube model) with a blue copy of its red cube's body.

    The copy is attached from a second parse of the same file (MuJoCo copies the attached body with all its
    children and parameters); the keyframe MuJoCo extends for the new joint gets the blue cube's default pose.
    """
    path = str(ASSETS_DIR / xml_name)
    spec = mujoco.MjSpec.from_file(path)
    donor = mujoco.MjSpec.from_file(path)
    body = spec.worldbody.add_frame().attach_body(donor.body(CUBE_BODIES["red"]), BLUE_PREFIX, "")
    body.name = CUBE_BODIES["blue"]
    (geom,) = body.geoms
    geom.name = CUBE_GEOMS["blue"]
    geom.rgba = np.array(BLUE_RGBA)
    (joint,) = body.joints
    joint.name = "blue_box_joint"
    (x_low, x_high), (y_low, y_high) = BLUE_REGION
    body.pos = np.array([(x_low + x_high) / 2, (y_low + y_high) / 2, CUBE_Z])
    for key in spec.keys:
        qpos = np.array(key.qpos)
        qpos[CUBE_QPOS["blue"]] = [*body.pos, 1.0, 0.0, 0.0, 0.0]
        key.qpos = qpos
    return spec


def two_cube_model(xml_name: str = "bimanual_viperx_transfer_cube.xml") -> mujoco.MjModel:
    """The compiled :func:`two_cube_spec`."""
    return two_cube_spec(xml_name).compile()


def blue_pose(seed: int) -> np.ndarray:
    """The blue cube's pose (x, y, z, quaternion) for episode ``seed``: uniform in :data:`BLUE_REGION` at
    :data:`CUBE_Z`, upright (as gym-aloha's red cube), from numpy's PCG64 seeded with ``(BLUE_STREAM,
    seed)``."""
    rng = np.random.default_rng((BLUE_STREAM, seed))
    (x_low, x_high), (y_low, y_high) = BLUE_REGION
    return np.array([rng.uniform(x_low, x_high), rng.uniform(y_low, y_high), CUBE_Z, 1.0, 0.0, 0.0, 0.0])


def cube_poses(seed: int) -> np.ndarray:
    """Both cubes' poses ``(14,)`` for episode ``seed`` in :data:`CUBES` order (what reset writes to
    ``qpos[16:30]``)."""
    return np.concatenate([sample_box_pose(seed), blue_pose(seed)])


def cube_pose(poses: np.ndarray, cube: str) -> np.ndarray:
    """One cube's pose ``(7,)`` out of :func:`cube_poses`."""
    index = CUBES.index(cube)
    return np.asarray(poses)[7 * index : 7 * index + 7]


def instructed_cube(seed: int) -> str:
    """The target of ``transfer_cube_instruction`` episode ``seed``: red or blue with probability 1/2, from
    numpy's PCG64 seeded with ``(TARGET_STREAM, seed)`` (independent of both poses)."""
    return CUBES[int(np.random.default_rng((TARGET_STREAM, seed)).integers(2))]


def target_cube(task_name: str, seed: int) -> str:
    """The cube to transfer in episode ``seed`` of a two-cube task."""
    if task_name == "transfer_cube_distractor":
        return "red"
    if task_name == "transfer_cube_instruction":
        return instructed_cube(seed)
    raise ValueError(f"unknown two-cube task {task_name!r}; known: {TWO_CUBE_TASKS}")


def transfer_stage(contacts: Iterable[GeomPair], cube_geom: str) -> int:
    """gym-aloha's TransferCube reward for the cube ``cube_geom`` from the contacts (pairs of geom names,
    either order): 1 touched by the right fingers, 2 and lifted off the table, 3 touched by the left fingers,
    4 and off the table (handed over: success)."""
    touching = {frozenset(pair) for pair in contacts}
    left = frozenset((cube_geom, "vx300s_left/10_left_gripper_finger")) in touching
    right = frozenset((cube_geom, "vx300s_right/10_right_gripper_finger")) in touching
    on_table = frozenset((cube_geom, "table")) in touching
    if left:
        return 3 if on_table else 4
    if right:
        return 1 if on_table else 2
    return 0


LIFTED_STAGES = (2, 4)
"""The :func:`transfer_stage` values of a cube held off the table by a gripper."""


def contact_pairs(physics) -> list[GeomPair]:
    """Geom-name pairs of a dm_control ``physics``' current contacts."""
    model = physics.model
    return [
        (model.id2name(contact.geom1, "geom"), model.id2name(contact.geom2, "geom"))
        for contact in physics.data.contact[: physics.data.ncon]
    ]


class TwoCubeTransferTask(TransferCubeTask):
    """gym-aloha's TransferCube task on the two-cube scene: reset puts ``BOX_POSE[0]`` (both cubes, as
    :func:`cube_poses`) in ``qpos[16:30]``; the reward is :func:`transfer_stage` of :attr:`target`; the other
    cube's stage is kept in :attr:`stages` for ``wrong_object``, and the cube lifted first in
    :attr:`first_lifted` (which cube the policy went for, whatever the episode's outcome)."""

    def __init__(self, random=None) -> None:
        super().__init__(random=random)
        self.target = "red"
        """The cube whose transfer is the success (set before each reset)."""
        self.stages = dict.fromkeys(CUBES, 0)
        """Each cube's :func:`transfer_stage` at the last reward."""
        self.first_lifted: tuple[str, ...] = ()
        """The cubes held off the table (stage 2 or 4) at the first reward that saw one so: one cube, or both
        when they were lifted at the same step (then neither was chosen); empty before."""

    def initialize_episode(self, physics) -> None:
        # TransferCubeTask writes BOX_POSE[0] to the last 7 qpos (the blue cube here): write both cubes
        # instead, with gym-aloha's own arm reset, then run the base task's initialisation as TransferCubeTask
        # does.
        with physics.reset_context():
            physics.named.data.qpos[:16] = START_ARM_POSE
            np.copyto(physics.data.ctrl, START_ARM_POSE)
            if BOX_POSE[0] is None or len(BOX_POSE[0]) != 14:
                raise ValueError("two-cube reset needs BOX_POSE[0] = cube_poses(seed) (14 values)")
            physics.named.data.qpos[16:30] = BOX_POSE[0]
        self.stages = dict.fromkeys(CUBES, 0)
        self.first_lifted = ()
        super(TransferCubeTask, self).initialize_episode(physics)

    def get_reward(self, physics) -> int:
        contacts = contact_pairs(physics)
        self.stages = {cube: transfer_stage(contacts, CUBE_GEOMS[cube]) for cube in CUBES}
        if not self.first_lifted:
            self.first_lifted = tuple(cube for cube in CUBES if self.stages[cube] in LIFTED_STAGES)
        return self.stages[self.target]

    @property
    def wrong_object(self) -> bool:
        """Whether the last reward saw the non-target cube handed over."""
        return self.stages[other_cube(self.target)] == 4

    @property
    def target_lifted_first(self) -> bool:
        """Whether the first cube lifted this episode was the target."""
        return self.first_lifted == (self.target,)

    @property
    def other_lifted_first(self) -> bool:
        """Whether the first cube lifted this episode was the other cube."""
        return self.first_lifted == (other_cube(self.target),)
