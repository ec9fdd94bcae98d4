"""gym-aloha with cheap rendering: ``--env.type=aloha_fast``.

Stock gym-aloha renders three 640x480 cameras (top, angle, front_close) on every step, returns only ``top``,
and its ``scene.xml`` asks for a 4096-pixel shadow map, which on a CPU rasteriser (llvmpipe) costs ~95 ms per
render at any resolution: about 4 steps/s. This variant changes rendering only:

* it renders only the cameras the observation returns (``top``);
* it renders no shadow map (``shadowsize = 0``), so images lack shadows;
* it renders at ``--env.observation_height/width``, which lerobot's ``aloha`` config declares but never passes
  to gym-aloha (stock observations are always 480x640);
* with ``--env.light_shift`` / ``--env.table_shift`` it renders a shifted scene: other lighting, another table
  colour (:mod:`lerobot_sdn.envs.scene_shift`);
* with ``--env.camera_zoom=z`` its camera sees the centre 1/z of gym-aloha's view, in height and width
  (:func:`zoom_cameras`): at ``h x w`` that is the centre ``h x w`` crop of a ``z h x z w`` render, so a policy
  that takes no crop of its own (SmolVLA) sees what a cropping one (the Diffusion Policy's ``crop_shape``) does,
  at the resolution of the larger render, and the simulator's masks come from the same camera.

The physics (XML model, control, reset, reward) is gym-aloha's own, so a state trajectory is bit-identical to
the stock env's for the same seed and actions. The env is built inside ``gym.make`` from a gym id that
:mod:`lerobot_sdn.envs.configs` registers without importing this module (which imports the simulator).
"""

from __future__ import annotations

import collections
import math

from dm_control import mujoco
from dm_control.mujoco.wrapper import MjModel
from dm_control.rl import control
from gym_aloha.constants import ASSETS_DIR, DT
from gym_aloha.env import AlohaEnv as GymAlohaEnv
from gym_aloha.tasks.sim import InsertionTask, TransferCubeTask

from lerobot_sdn.envs.configs import (  # noqa: F401 - AlohaFastEnv: its config
    TASK_DESCRIPTIONS,
    AlohaFastEnv,
    check_camera_zoom,
)
from lerobot_sdn.envs.scene_shift import SceneShift
from lerobot_sdn.envs.two_cubes import TwoCubeTransferTask, two_cube_model

OBSERVED_CAMERAS = ("top",)
"""The cameras gym-aloha's observations return (``_format_raw_obs`` reads ``images["top"]`` only)."""


class _ObservedCamerasOnly:
    """Task mixin: ``get_observation`` renders only ``cameras`` (none: physics only) at ``height x width``."""

    def __init__(self, height: int, width: int, cameras: tuple[str, ...] = OBSERVED_CAMERAS) -> None:
        super().__init__()
        self.height = height
        self.width = width
        self.cameras = cameras

    def get_observation(self, physics):
        observation = collections.OrderedDict()
        observation["qpos"] = self.get_qpos(physics)
        observation["qvel"] = self.get_qvel(physics)
        observation["env_state"] = self.get_env_state(physics)
        observation["images"] = {
            camera: physics.render(height=self.height, width=self.width, camera_id=camera)
            for camera in self.cameras
        }
        return observation


class FastTransferCubeTask(_ObservedCamerasOnly, TransferCubeTask):
    """gym-aloha's ``TransferCubeTask`` rendering only the observed cameras."""


class FastInsertionTask(_ObservedCamerasOnly, InsertionTask):
    """gym-aloha's ``InsertionTask`` rendering only the observed cameras."""


class FastTwoCubeTask(_ObservedCamerasOnly, TwoCubeTransferTask):
    """The two-cube TransferCube task (:mod:`lerobot_sdn.envs.two_cubes`), rendering only the observed
    cameras."""


TWO_CUBE_XML = "two_cubes:bimanual_viperx_transfer_cube.xml"
"""Name of the two-cube model, derived at load time from gym-aloha's TransferCube XML (no file of its own)."""

_TASKS = {
    "transfer_cube": ("bimanual_viperx_transfer_cube.xml", FastTransferCubeTask),
    "insertion": ("bimanual_viperx_insertion.xml", FastInsertionTask),
    "transfer_cube_distractor": (TWO_CUBE_XML, FastTwoCubeTask),
    "transfer_cube_instruction": (TWO_CUBE_XML, FastTwoCubeTask),
}


def load_physics_without_shadows(xml_name: str) -> mujoco.Physics:
    """A gym-aloha MuJoCo model (an XML of its assets, or :data:`TWO_CUBE_XML`) whose renders skip the shadow
    map.

    ``shadowsize`` is read when the first render context is made, so it is set before any render.
    """
    if xml_name == TWO_CUBE_XML:
        physics = mujoco.Physics.from_model(MjModel(two_cube_model()))
    else:
        physics = mujoco.Physics.from_xml_path(str(ASSETS_DIR / xml_name))
    physics.model.vis.quality.shadowsize = 0
    return physics


def zoom_cameras(model, zoom: float, cameras: tuple[str, ...] = OBSERVED_CAMERAS) -> None:
    """Narrow ``cameras``' vertical field of view in ``model`` (a dm_control ``Physics.model``) so that they see
    the centre ``1 / zoom`` of their view in each direction. MuJoCo derives the horizontal field from the render's
    aspect ratio, so for the same ``h x w`` both shrink by ``zoom``: every pixel's ray is that of the matching
    pixel of the centre crop of a ``zoom h x zoom w`` render. Zoom 1 writes nothing."""
    if zoom == 1:
        return
    for camera in cameras:
        index = model.name2id(camera, "camera")
        half = math.radians(model.cam_fovy[index]) / 2
        model.cam_fovy[index] = math.degrees(2 * math.atan(math.tan(half) / zoom))


def make_joint_env(
    task_name: str, height: int, width: int, cameras: tuple[str, ...] = OBSERVED_CAMERAS
) -> control.Environment:
    """gym-aloha's joint-space dm_control env for ``task_name`` (a key of ``_TASKS``), rendering only
    ``cameras`` at ``height x width``, without shadows. Reset reads gym-aloha's global ``BOX_POSE``."""
    if task_name not in _TASKS:
        raise ValueError(f"aloha_fast: unknown gym-aloha task {task_name!r}; known: {sorted(_TASKS)}")
    xml_name, task_cls = _TASKS[task_name]
    # Same arguments as gym-aloha: the time limit is lerobot's StepCounter / max_episode_steps.
    return control.Environment(
        load_physics_without_shadows(xml_name),
        task_cls(height=height, width=width, cameras=cameras),
        float("inf"),
        control_timestep=DT,
        n_sub_steps=None,
        flat_observation=False,
    )


class FastAlohaEnv(GymAlohaEnv):
    """gym-aloha's ``AlohaEnv`` with the fast rendering described in the module docstring.

    It also has a ``task_description`` (the instruction lerobot-eval hands language-conditioned policies as
    ``task``): gym-aloha has none, so lerobot-eval sends an empty string, and in an async vector env its
    attribute probe raises inside the worker, which shuts the worker down and fails the first step.

    ``light_shift`` / ``table_shift`` shift the scene it renders (:mod:`lerobot_sdn.envs.scene_shift`),
    ``camera_zoom`` narrows its camera (:func:`zoom_cameras`).
    """

    def __init__(self, task: str, *args, task_description: str | None = None, light_shift: int = 0,
                 table_shift: int = 0, camera_zoom: float = 1.0, **kwargs) -> None:
        self.scene_shift = SceneShift(light_shift, table_shift)  # before the parent's __init__ builds the task
        self.camera_zoom = check_camera_zoom(camera_zoom)
        super().__init__(task, *args, **kwargs)
        self.task_description = task_description if task_description is not None else TASK_DESCRIPTIONS[task]

    def _make_env_task(self, task_name: str) -> control.Environment:
        env = make_joint_env(task_name, self.observation_height, self.observation_width)
        self.scene_shift.apply(env.physics.model)
        zoom_cameras(env.physics.model, self.camera_zoom)
        return env
