"""Where gym-aloha's right gripper would grasp, for joint-space actions (forward kinematics, no dynamics).

The scripted TransferCube expert grasps with the right gripper; its planned grasp point (the cube's centre
1.5 cm down) sits at a fixed place in the gripper link's frame, :data:`RIGHT_GRASP_POINT_IN_LINK`, measured
from the expert's own grasps (spread under 0.5 mm over seeds). Putting an action's right-arm joints into the
model and reading that point tells where a chunk of actions is aiming.
"""

from __future__ import annotations

import functools

import mujoco
import numpy as np
from gym_aloha.constants import ASSETS_DIR

RIGHT_GRIPPER_LINK = "vx300s_right/gripper_link"
"""The body the expert's right mocap target is welded to."""

RIGHT_GRASP_POINT_IN_LINK = np.array([0.134, 0.0, 0.0])
"""The expert's grasp point in :data:`RIGHT_GRIPPER_LINK`'s frame (m): between the fingertips."""

RIGHT_ARM_ACTIONS = slice(7, 13)
"""The right arm's six joint targets in gym-aloha's 14-d action (its gripper is index 13)."""

RIGHT_ARM_QPOS = slice(8, 14)
"""The same joints in the model's ``qpos`` (after the left arm's six joints and two fingers)."""


@functools.cache
def _model() -> mujoco.MjModel:
    return mujoco.MjModel.from_xml_path(str(ASSETS_DIR / "bimanual_viperx_transfer_cube.xml"))


def right_grasp_points(actions: np.ndarray) -> np.ndarray:
    """World positions ``(..., 3)`` of the right gripper's grasp point for joint-space actions ``(..., 14)``."""
    model = _model()
    data = mujoco.MjData(model)
    link = model.body(RIGHT_GRIPPER_LINK).id
    flat = np.asarray(actions, dtype=np.float64).reshape(-1, actions.shape[-1])
    points = np.empty((len(flat), 3))
    for row, action in enumerate(flat):
        data.qpos[RIGHT_ARM_QPOS] = action[RIGHT_ARM_ACTIONS]
        mujoco.mj_kinematics(model, data)
        points[row] = data.xpos[link] + data.xmat[link].reshape(3, 3) @ RIGHT_GRASP_POINT_IN_LINK
    return points.reshape(*actions.shape[:-1], 3)
