"""Ground-truth object masks from MuJoCo for gym-aloha: ``--env.type=aloha_sdn`` (or ``aloha_fast_sdn``).

lerobot-eval runs envs in a (possibly asynchronous) vector env, so the masking step in the policy
preprocessor cannot reach the simulator. The env therefore renders, next to every camera image, a label image
from MuJoCo's segmentation render at the same camera and resolution: 0 = anything else, 1..K = the task
objects, 255 = the robot. It travels in the observation as ``sdn_segmentation.<camera>`` (uint8 (1, H, W)),
which lerobot's ``preprocess_observation`` passes through as ``observation.sdn_segmentation.<camera>``; the
masking step with ``--policy.sdn.masking.source=simulator`` turns it into the final masks. Next to them,
``sdn_object_roles`` (uint8 (K,)) gives each object's role this episode (``masking.keys.OBJECT_ROLES``:
the two-cube tasks' target and distractor; every object of gym-aloha's own tasks is a target), which
``--policy.sdn.masking.objects`` selects from.
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from dataclasses import dataclass
from functools import partial
from typing import Any

import gymnasium as gym
import numpy as np
from lerobot.envs.configs import AlohaEnv, EnvConfig

from lerobot_sdn.envs.configs import AlohaFastEnv
from lerobot_sdn.envs.vector import make_env, vector_env
from lerobot_sdn.masking.keys import OBJECT_ROLES, ROBOT_LABEL, ROLES_FIELD, SEGMENTATION_FIELD
from lerobot_sdn.plumbing.errors import SDNConfigError

ALOHA_TASK_OBJECTS: dict[str, tuple[str, ...]] = {
    "insertion": ("peg", "socket"),
    "transfer_cube": ("box",),
    "transfer_cube_distractor": ("box", "blue_box"),
    "transfer_cube_instruction": ("box", "blue_box"),
}
"""MuJoCo bodies of each gym-aloha task's objects; all geoms of a body belong to its object (the socket is
``socket-1..4`` and the ``pin`` inside it, the peg ``red_peg``, the cubes ``red_box`` and ``blue_box``)."""

ALOHA_ROBOT_PREFIX = "vx300s_"
"""Name prefix of the root bodies of the two ViperX arms."""

_MJOBJ_GEOM = 5
"""``mujoco.mjtObj.mjOBJ_GEOM``: the object type of geom pixels in a segmentation render."""


def label_image(
    geom_ids: np.ndarray, object_geoms: Sequence[Sequence[int]], robot_geoms: Sequence[int]
) -> np.ndarray:
    """uint8 labels ``(H, W)`` from a map of geom ids ``(H, W)`` (-1 for no geom): ``k + 1`` for the geoms of
    object ``k``, ``ROBOT_LABEL`` for robot geoms, 0 elsewhere."""
    if len(object_geoms) >= ROBOT_LABEL:
        raise ValueError(f"at most {ROBOT_LABEL - 1} objects fit in a label image, got {len(object_geoms)}")
    labels = np.zeros(geom_ids.shape, dtype=np.uint8)
    labels[np.isin(geom_ids, np.asarray(robot_geoms, dtype=np.int64))] = ROBOT_LABEL
    for index, geoms in enumerate(object_geoms):
        labels[np.isin(geom_ids, np.asarray(geoms, dtype=np.int64))] = index + 1
    return labels


def geoms_of_bodies(model: Any, bodies: Sequence[str]) -> list[list[int]]:
    """Geom ids of each named MuJoCo body (``model`` is a dm_control/mujoco model)."""
    groups = []
    for body in bodies:
        body_id = model.name2id(body, "body")
        groups.append([g for g in range(model.ngeom) if int(model.geom_bodyid[g]) == body_id])
    return groups


def robot_geoms(model: Any, prefix: str = ALOHA_ROBOT_PREFIX) -> list[int]:
    """Geom ids whose root body's name starts with ``prefix``."""
    return [
        g
        for g in range(model.ngeom)
        if model.id2name(int(model.body_rootid[model.geom_bodyid[g]]), "body").startswith(prefix)
    ]


class AlohaLabelRenderer:
    """Label images (:func:`label_image`: task objects 1..K, robot ``ROBOT_LABEL``) of a gym-aloha task at named
    cameras, rendered from the current state of its dm_control ``physics``.

    One ``mujoco.Renderer`` per camera, kept for the renderer's life, with its own GL context, instead of
    dm_control's ``Physics.render(segmentation=True)``: that path builds a new camera and scene for every call and
    shares the GL context with the camera images, and under Mesa's llvmpipe it corrupted the heap once every 55
    to 199 episodes (docs/closed_loop.md, "Looking for the crash"). Both run MuJoCo's same segmentation pass on
    the same state, so the labels are the same pixel for pixel (a test compares them).
    """

    def __init__(self, physics: Any, task: str, cameras: Mapping[str, tuple[int, int]]) -> None:
        """``cameras``: camera name -> (height, width) of its label image."""
        import mujoco  # here, not at the top: every lerobot command imports the plugin, and only envs need MuJoCo

        if task not in ALOHA_TASK_OBJECTS:
            raise ValueError(
                f"no task objects known for gym-aloha task {task!r}; known: {sorted(ALOHA_TASK_OBJECTS)}"
            )
        self._physics = physics
        model = physics.model
        self._object_geoms = geoms_of_bodies(model, ALOHA_TASK_OBJECTS[task])
        self._robot_geoms = robot_geoms(model)
        self._renderers = {}
        for camera, (height, width) in cameras.items():
            renderer = mujoco.Renderer(model.ptr, height=height, width=width)
            renderer.enable_segmentation_rendering()
            self._renderers[camera] = renderer

    def __call__(self, camera: str) -> np.ndarray:
        """The uint8 label image ``(H, W)`` of ``camera`` for the physics' current state."""
        renderer = self._renderers[camera]
        renderer.update_scene(self._physics.data.ptr, camera=camera)
        render = renderer.render()
        geom_ids = np.where(render[..., 1] == _MJOBJ_GEOM, render[..., 0], -1)
        return label_image(geom_ids, self._object_geoms, self._robot_geoms)

    def close(self) -> None:
        """Frees the GL contexts (idempotent)."""
        for renderer in self._renderers.values():
            renderer.close()


def object_role_codes(aloha: Any) -> np.ndarray:
    """uint8 ``(K,)`` role codes (``OBJECT_ROLES`` index + 1) of a gym-aloha env's task objects this episode:
    its ``object_roles`` where it has them (the two-cube tasks), else every object is a target."""
    roles = getattr(aloha, "object_roles", None)
    if roles is None:
        roles = ("target",) * len(ALOHA_TASK_OBJECTS[aloha.task])
    return np.array([OBJECT_ROLES.index(role) + 1 for role in roles], dtype=np.uint8)


class AlohaSegmentation(gym.Wrapper):
    """Adds ``sdn_segmentation.<camera>`` label images and ``sdn_object_roles`` to gym-aloha's
    ``pixels_agent_pos`` observations."""

    def __init__(self, env: gym.Env) -> None:
        super().__init__(env)
        aloha = env.unwrapped
        pixels = env.observation_space["pixels"]
        self._cameras = {camera: space.shape[:2] for camera, space in pixels.spaces.items()}
        # gym-aloha exposes its dm_control env only as a private attribute
        self._labels = AlohaLabelRenderer(aloha._env.physics, aloha.task, self._cameras)  # noqa: SLF001
        self.observation_space = gym.spaces.Dict(
            {
                **env.observation_space.spaces,
                **{
                    f"{SEGMENTATION_FIELD}.{camera}": gym.spaces.Box(0, 255, (1, height, width), np.uint8)
                    for camera, (height, width) in self._cameras.items()
                },
                ROLES_FIELD: gym.spaces.Box(
                    1, len(OBJECT_ROLES), (len(ALOHA_TASK_OBJECTS[aloha.task]),), np.uint8
                ),
            }
        )

    def _with_labels(self, observation: dict) -> dict:
        return {
            **observation,
            **{f"{SEGMENTATION_FIELD}.{camera}": self._labels(camera)[None] for camera in self._cameras},
            ROLES_FIELD: object_role_codes(self.env.unwrapped),
        }

    def reset(self, **kwargs):
        observation, info = self.env.reset(**kwargs)
        return self._with_labels(observation), info

    def step(self, action):
        observation, reward, terminated, truncated, info = self.env.step(action)
        return self._with_labels(observation), reward, terminated, truncated, info

    def close(self) -> None:
        self._labels.close()
        super().close()


def make_segmented_aloha(package: str, gym_id: str, gym_kwargs: dict, disable_env_checker: bool) -> gym.Env:
    """One gym-aloha env with segmentation labels; ``package`` registers ``gym_id`` when imported. A
    module-level function, so async vector envs can pickle it (see :mod:`lerobot_sdn.envs.vector`)."""
    return AlohaSegmentation(make_env(package, gym_id, gym_kwargs, disable_env_checker))


class SegmentedAlohaEnvs:
    """Mixed in before an aloha env config: its envs also publish ``sdn_segmentation.<camera>``."""

    def __post_init__(self) -> None:
        if self.obs_type != "pixels_agent_pos":
            raise SDNConfigError("env.obs_type", f"{self.type} needs 'pixels_agent_pos' (camera images under "
                                 f"'pixels'), got {self.obs_type!r}",
                                 "leave it out (that is its default), or drop the simulator masks with "
                                 "--env.type=aloha or aloha_fast")
        super().__post_init__()

    def create_envs(
        self, n_envs: int, use_async_envs: bool = False
    ) -> dict[str, dict[int, gym.vector.VectorEnv]]:
        make_one = partial(
            make_segmented_aloha, self.package_name, self.gym_id, self.gym_kwargs, self.disable_env_checker
        )
        return {self.type: {0: vector_env(make_one, n_envs, use_async_envs)}}


@EnvConfig.register_subclass("aloha_sdn")
@dataclass
class AlohaSdnEnv(SegmentedAlohaEnvs, AlohaEnv):
    """Stock gym-aloha (``--env.task=AlohaInsertion-v0|AlohaTransferCube-v0``, as ``--env.type=aloha``) whose
    observations also carry the segmentation labels that ``--policy.sdn.masking.source=simulator`` reads."""

    @property
    def package_name(self) -> str:
        return "gym_aloha"


@EnvConfig.register_subclass("aloha_fast_sdn")
@dataclass
class AlohaFastSdnEnv(SegmentedAlohaEnvs, AlohaFastEnv):
    """``--env.type=aloha_fast`` (same physics, cheaper rendering, configurable resolution) with the
    segmentation labels of ``aloha_sdn``."""
