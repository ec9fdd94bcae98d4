"""What lerobot-eval's envs give the policy, checked against the policy before the first episode.

- Camera sizes: a policy that does not resize its images (``resizes_images``: Diffusion Policy without
  ``resize_shape``) must get them at the size it was trained on. Another size runs without a word, SDN on or
  off, and the policy sees another part of the scene (a centre crop of a larger image), which makes its
  success meaningless, or fails mid-episode in its encoder.
- Simulator masks: ``--policy.sdn.masking.source=simulator`` reads the label images an env publishes beside
  its cameras (``sdn_segmentation.<camera>``); without them the first step would fail.

Both are read from the envs' observation spaces, which say what the envs render (not always what their config
says: gym-aloha's ``aloha`` renders 480x640 whatever ``--env.observation_height`` is), with the keys that
lerobot's ``preprocess_observation`` and the preprocessor's rename step give them. The checks only read: on
valid inputs lerobot-eval runs as before.
"""

from __future__ import annotations

from typing import Any

import gymnasium as gym
from lerobot.utils.constants import OBS_IMAGE, OBS_IMAGES, OBS_STR

from lerobot_sdn.masking.keys import IMAGE_PREFIX, SEGMENTATION_FIELD, camera_name, segmentation_key
from lerobot_sdn.masking.simulator.source import SimulatorSource
from lerobot_sdn.masking.step import ObjectMaskingStep
from lerobot_sdn.plumbing.errors import SDNConfigError


def observation_shapes(env: gym.vector.VectorEnv, preprocessor: Any) -> dict[str, tuple[int, ...]]:
    """Key -> shape of one env's camera images ``(C, H, W)`` and label images ``(1, H, W)``, as the policy
    preprocessor's steps after its rename step see them."""
    space = env.single_observation_space
    spaces = space.spaces if isinstance(space, gym.spaces.Dict) else {}
    pixels = spaces.get("pixels")
    if isinstance(pixels, gym.spaces.Dict):
        images = {f"{OBS_IMAGES}.{camera}": camera_space.shape for camera, camera_space in pixels.spaces.items()}
    else:
        images = {} if pixels is None else {OBS_IMAGE: pixels.shape}
    shapes = {key: (shape[2], shape[0], shape[1]) for key, shape in images.items()}  # channels last
    shapes |= {f"{OBS_STR}.{key}": tuple(value.shape) for key, value in spaces.items()
               if key.startswith(f"{SEGMENTATION_FIELD}.")}
    rename = next((step.rename_map for step in getattr(preprocessor, "steps", ())
                   if isinstance(getattr(step, "rename_map", None), dict)), {})
    return {rename.get(key, key): shape for key, shape in shapes.items()}


def check_camera_sizes(policy_config: Any, shapes: dict[str, tuple[int, ...]]) -> None:
    """Raise :class:`SDNConfigError` for a camera whose size is not the one a policy that does not resize its
    images was trained on (its ``input_features``)."""
    if getattr(policy_config, "resizes_images", True):
        return
    for key, feature in policy_config.image_features.items():
        given, trained = shapes.get(key), tuple(feature.shape)
        if given is None or tuple(given) == trained:
            continue
        _, height, width = trained
        raise SDNConfigError(
            key, f"the env renders {_size(given)} images, and this {policy_config.type} checkpoint takes "
            f"{_size(trained)} and does not resize them (it would see another part of the scene, or fail)",
            f"pass --env.observation_height={height} --env.observation_width={width} (to an env that renders that "
            f"size, such as --env.type=aloha_fast), or evaluate a checkpoint trained at {given[1]}x{given[2]}")


def check_simulator_masks(preprocessor: Any, shapes: dict[str, tuple[int, ...]]) -> None:
    """Raise :class:`SDNConfigError` when the preprocessor's masking step reads simulator label images that the
    env does not publish for every camera."""
    steps = [step for step in getattr(preprocessor, "steps", ()) if isinstance(step, ObjectMaskingStep)]
    sources = [step.source for step in steps if isinstance(step.source, SimulatorSource)]
    if not sources:
        return
    cameras = [camera_name(key) for key in shapes if key.startswith(IMAGE_PREFIX)]
    missing = [camera for camera in cameras if segmentation_key(camera) not in shapes]
    if missing:
        raise SDNConfigError(
            "sdn.masking.source", f"{sources[0].name!r} reads the segmentation render that the env publishes beside each "
            f"camera ({SEGMENTATION_FIELD}.<camera>), and this env publishes none for {missing}",
            "use an env that renders it (--env.type=aloha_fast_sdn or aloha_sdn), or take the masks from "
            "--policy.sdn.masking.source=grounded_sam2|observation")


def check_env_inputs(envs: dict[str, dict[int, gym.vector.VectorEnv]], policy_config: Any, preprocessor: Any) -> None:
    """Every check above, on every env of lerobot-eval's ``envs`` (task group -> task id -> vector env)."""
    for tasks in envs.values():
        for env in tasks.values():
            shapes = observation_shapes(env, preprocessor)
            check_camera_sizes(policy_config, shapes)
            check_simulator_masks(preprocessor, shapes)


def _size(shape: tuple[int, ...]) -> str:
    return "x".join(str(d) for d in shape)
