"""``--env.camera_zoom``: zoom 1 is today's camera bit for bit; zoom z at h x w renders exactly the centre h x w
crop of a z-times-larger render, images and simulator masks alike, and leaves the physics alone."""

import numpy as np
import pytest
from lerobot.envs.factory import make_env

from lerobot_sdn.envs.aloha_fast import FastAlohaEnv
from lerobot_sdn.envs.configs import AlohaFastEnv
from lerobot_sdn.envs.scripted_expert import joint_trajectory
from lerobot_sdn.envs.two_cube_env import TwoCubeAlohaEnv
from lerobot_sdn.masking.keys import ROBOT_LABEL, SEGMENTATION_FIELD
from lerobot_sdn.masking.simulator.labels import AlohaFastSdnEnv, make_segmented_aloha
from lerobot_sdn.plumbing.errors import SDNConfigError

TASK = "transfer_cube_instruction"


def _run(height: int, width: int, steps: int = 2, **zoom) -> tuple[list[np.ndarray], list[np.ndarray]]:
    """``top`` images and full states of seed 5 (blue named) under its expert's first ``steps`` actions."""
    env = TwoCubeAlohaEnv(TASK, obs_type="pixels_agent_pos", observation_height=height, observation_width=width,
                          task_description="transfer the {cube} cube", **zoom)
    observation, _ = env.reset(seed=5)
    images, states = [observation["pixels"]["top"]], []
    for action in joint_trajectory(TASK, 5)[:steps]:
        observation, *_ = env.step(action)
        images.append(observation["pixels"]["top"])
        data = env._env.physics.data  # the dm_control env is only reachable there
        states.append(np.concatenate([data.qpos, data.qvel, data.ctrl]))
    env.close()
    return images, states


def _centre(image: np.ndarray, height: int, width: int) -> np.ndarray:
    top, left = (image.shape[0] - height) // 2, (image.shape[1] - width) // 2
    return image[top:top + height, left:left + width]


def test_zoom_one_is_the_camera_of_today_bit_for_bit():
    default, zoom_one = _run(48, 64), _run(48, 64, camera_zoom=1.0)
    for a, b in zip(default[0] + default[1], zoom_one[0] + zoom_one[1], strict=True):
        np.testing.assert_array_equal(a, b)


@pytest.mark.parametrize(("large", "small", "zoom"), [((96, 128), (48, 64), 2.0), ((240, 320), (128, 160), 1.875)])
def test_a_zoomed_render_is_the_centre_crop_of_a_larger_one_and_the_physics_is_untouched(large, small, zoom):
    wide_images, wide_states = _run(*large)
    zoomed_images, zoomed_states = _run(*small, camera_zoom=zoom)
    for wide, zoomed in zip(wide_images, zoomed_images, strict=True):
        np.testing.assert_array_equal(zoomed, _centre(wide, *small))
    assert np.abs(zoomed_images[0].astype(int) - _run(*small)[0][0]).mean() > 20  # the view did change
    for a, b in zip(wide_states, zoomed_states, strict=True):
        np.testing.assert_array_equal(a, b)


def _labels(height: int, width: int, **zoom) -> np.ndarray:
    config = AlohaFastSdnEnv(task="AlohaTransferCubeInstruction-v0", observation_height=height,
                             observation_width=width, **zoom)
    env = make_segmented_aloha(config.package_name, config.gym_id, config.gym_kwargs, True)
    try:
        return env.reset(seed=5)[0][f"{SEGMENTATION_FIELD}.top"][0]
    finally:
        env.close()


def test_simulator_masks_come_from_the_zoomed_camera():
    wide, zoomed = _labels(96, 128), _labels(48, 64, camera_zoom=2.0)
    assert {1, 2, ROBOT_LABEL} <= set(np.unique(zoomed).tolist())  # both cubes and the robot are in view
    np.testing.assert_array_equal(zoomed, _centre(wide, 48, 64))


def test_the_env_config_passes_the_zoom_to_lerobots_envs():
    config = AlohaFastEnv(task="AlohaTransferCubeInstruction-v0", observation_height=48, observation_width=64,
                          camera_zoom=2.0)
    vector = make_env(config, n_envs=1, use_async_envs=False)["aloha_fast"][0]
    try:
        image = vector.reset(seed=[5])[0]["pixels"]["top"][0]
    finally:
        vector.close()
    np.testing.assert_array_equal(image, _run(48, 64, steps=0, camera_zoom=2.0)[0][0])


@pytest.mark.parametrize("value", [0.5, 0, -2.0, float("nan"), float("inf"), True, "2"])
def test_a_zoom_below_one_or_not_a_number_is_refused_naming_the_field(value):
    message = rf"env\.camera_zoom: must be a finite number of at least 1, got {value!r}; leave it out"
    with pytest.raises(SDNConfigError, match=message):
        AlohaFastEnv(task="AlohaTransferCube-v0", camera_zoom=value)
    with pytest.raises(SDNConfigError, match=message):
        FastAlohaEnv(task="transfer_cube", camera_zoom=value)
