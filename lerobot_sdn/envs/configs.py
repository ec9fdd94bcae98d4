"""``--env.type=aloha_fast``: the config and the gym ids, without importing the simulator.

lerobot parses ``--env.*`` before it builds an env, and every command imports the plugin, so registering the
type must not import MuJoCo, dm_control or gym-aloha. The gym ids name their entry point as a string
(``lerobot_sdn.envs.aloha_fast:FastAlohaEnv``), which gymnasium imports when an env is made. The config's
``package_name`` is this module: lerobot's sync envs and the plugin's async workers import it before
``gym.make``, which registers the ids in every process.
"""

from __future__ import annotations

from dataclasses import dataclass

import gymnasium as gym
from lerobot.envs.configs import AlohaEnv, EnvConfig

from lerobot_sdn.envs.scene_shift import SceneShift
from lerobot_sdn.plumbing.errors import SDNConfigError, setting_rule

GYM_NAMESPACE = "lerobot_sdn_aloha_fast"
"""Gym namespace of the fast env ids: ``lerobot_sdn_aloha_fast/AlohaTransferCube-v0``,
``.../AlohaInsertion-v0`` and the two-cube ``.../AlohaTransferCubeDistractor-v0``,
``.../AlohaTransferCubeInstruction-v0``."""

GYM_TASKS = {
    "AlohaTransferCube-v0": "transfer_cube",
    "AlohaInsertion-v0": "insertion",
    "AlohaTransferCubeDistractor-v0": "transfer_cube_distractor",
    "AlohaTransferCubeInstruction-v0": "transfer_cube_instruction",
}
"""Gym id (without namespace) -> task name: gym-aloha's two, and the two-cube tasks of
:mod:`lerobot_sdn.envs.two_cubes`."""

CUBE_PLACEHOLDER = "{cube}"
"""Where ``transfer_cube_instruction``'s instruction names the episode's target cube (``red`` or ``blue``)."""

TASK_DESCRIPTIONS = {
    "transfer_cube": "pick up the cube and hand it to the other arm",
    "insertion": "insert the peg into the socket",
    "transfer_cube_distractor": "transfer the red cube",
    "transfer_cube_instruction": f"transfer the {CUBE_PLACEHOLDER} cube",
}
"""Default natural-language instruction per task (the env's ``task_description``)."""

ENTRY_POINT = "lerobot_sdn.envs.aloha_fast:FastAlohaEnv"

ENTRY_POINTS = {
    "transfer_cube_distractor": "lerobot_sdn.envs.two_cube_env:TwoCubeAlohaEnv",
    "transfer_cube_instruction": "lerobot_sdn.envs.two_cube_env:TwoCubeAlohaEnv",
}
"""Tasks whose env is not :data:`ENTRY_POINT`."""


def check_instruction(task: str, task_description: str | None) -> None:
    """Refuse an instruction for ``transfer_cube_instruction`` that cannot name the episode's cube."""
    needs_cube = task == "transfer_cube_instruction" and task_description is not None
    if needs_cube and CUBE_PLACEHOLDER not in task_description:
        raise SDNConfigError("env.task_description", f"the instruction task names each episode's cube in it, so it "
                             f"needs {CUBE_PLACEHOLDER!r}, got {task_description!r}", "add it or leave the setting out")


CAMERA_ZOOM_RULE = setting_rule(
    "env.camera_zoom", "a finite number of at least 1",
    "leave it out (or 1) for gym-aloha's camera, or give the factor to crop by, e.g. 1.875 for the centre "
    "128x160 of a 240x320 view")

TASK_RULE = setting_rule("env.task", f"one of {', '.join(GYM_TASKS)}", "pick one of them (docs/closed_loop.md, "
                         "section 1), or --env.type=aloha for gym-aloha's own env")

SIZE_RULES = {name: setting_rule(f"env.{name}", "a positive number of pixels",
                                 "leave it out for the default or give the image size in pixels")
              for name in ("observation_height", "observation_width", "visualization_height", "visualization_width")}
"""The image sizes' rules (they are lerobot's fields, which ``aloha_fast`` honours)."""


def check_camera_zoom(zoom: object) -> float:
    """``zoom`` as a float; the one-line error unless it is a finite number of at least 1."""
    if isinstance(zoom, bool) or not isinstance(zoom, int | float) or not 1 <= zoom < float("inf"):
        raise CAMERA_ZOOM_RULE.refuse(zoom)
    return float(zoom)


def register_gym_ids() -> None:
    """Register ``GYM_NAMESPACE/<gym id>`` for every task of :data:`GYM_TASKS` (idempotent)."""
    for gym_name, task in GYM_TASKS.items():
        gym_id = f"{GYM_NAMESPACE}/{gym_name}"
        if gym_id not in gym.registry:
            gym.register(
                id=gym_id,
                entry_point=ENTRY_POINTS.get(task, ENTRY_POINT),
                max_episode_steps=300,  # as gym-aloha; lerobot passes its own episode_length
                nondeterministic=True,
                kwargs={"obs_type": "pixels", "task": task},
            )


register_gym_ids()


@EnvConfig.register_subclass("aloha_fast")
@dataclass
class AlohaFastEnv(AlohaEnv):
    """lerobot's ``aloha`` env config on the fast-rendering env; ``observation_height/width`` take effect.

    Same tasks (``--env.task=AlohaTransferCube-v0|AlohaInsertion-v0``), features, fps and episode length as
    ``--env.type=aloha``, and the two-cube tasks ``AlohaTransferCubeDistractor-v0`` (red target, blue
    distractor) and ``AlohaTransferCubeInstruction-v0`` (the target named per episode), see
    ``docs/closed_loop.md``.
    """

    visualization_height: int = 480
    """Height of ``env.render()`` frames (lerobot-eval's videos); gym-aloha's default."""

    visualization_width: int = 640
    """Width of ``env.render()`` frames (lerobot-eval's videos); gym-aloha's default."""

    task_description: str | None = None
    """Instruction given to language-conditioned policies; ``None``: ``TASK_DESCRIPTIONS`` of the task. For
    ``AlohaTransferCubeInstruction-v0`` it must contain ``{cube}``, which each episode replaces by its
    target."""

    light_shift: int = 0
    """Lighting shift level, 0-4 (:mod:`lerobot_sdn.envs.scene_shift`): the lights dimmed, tinted warm, turned and
    lowered by fixed amounts per level; 0: the training scene."""

    table_shift: int = 0
    """Table colour shift level, 0-4 (:mod:`lerobot_sdn.envs.scene_shift`): the table's dark grey moved toward a
    pale wood by a quarter per level; 0: the training scene."""

    camera_zoom: float = 1.0
    """At least 1: the camera sees the centre ``1 / camera_zoom`` of gym-aloha's view in height and width, the
    centre ``observation_height x observation_width`` crop of a render ``camera_zoom`` times larger
    (``aloha_fast.zoom_cameras``); 1: gym-aloha's camera. E.g. 1.875 at 128x160 is the centre crop of a
    240x320 camera that the Diffusion Policy here takes (``crop_shape``), for a policy without a crop of its
    own."""

    def __post_init__(self) -> None:
        if self.task not in GYM_TASKS:
            raise TASK_RULE.refuse(self.task)
        for name, rule in SIZE_RULES.items():
            if getattr(self, name) <= 0:
                raise rule.refuse(getattr(self, name))
        check_instruction(GYM_TASKS[self.task], self.task_description)
        SceneShift(self.light_shift, self.table_shift)  # refuses a level that does not exist
        check_camera_zoom(self.camera_zoom)
        super().__post_init__()

    @property
    def package_name(self) -> str:
        return __name__

    @property
    def gym_id(self) -> str:
        return f"{GYM_NAMESPACE}/{self.task}"

    @property
    def gym_kwargs(self) -> dict:
        return {
            **super().gym_kwargs,
            "observation_height": self.observation_height,
            "observation_width": self.observation_width,
            "visualization_height": self.visualization_height,
            "visualization_width": self.visualization_width,
            "task_description": self.task_description,
            "light_shift": self.light_shift,
            "table_shift": self.table_shift,
            "camera_zoom": self.camera_zoom,
        }
