"""Scene shifts (``--env.light_shift`` / ``--env.table_shift``): off, the env is today's bit for bit; on, the image
changes the way the level says while the physics and the simulator masks stay the same."""

from itertools import pairwise

import numpy as np
import pytest
from dm_control import mujoco
from gym_aloha.constants import ASSETS_DIR
from lerobot.envs.factory import make_env

from lerobot_sdn.envs.aloha_fast import FastAlohaEnv
from lerobot_sdn.envs.configs import AlohaFastEnv
from lerobot_sdn.envs.scene_shift import LIGHTING_LEVELS, TABLE_LEVELS, SceneShift, turned_and_lowered
from lerobot_sdn.envs.scripted_expert import joint_trajectory
from lerobot_sdn.masking.keys import ROBOT_LABEL, SEGMENTATION_FIELD
from lerobot_sdn.masking.simulator.labels import AlohaFastSdnEnv, make_segmented_aloha
from lerobot_sdn.plumbing.errors import SDNConfigError

SIZE = {"observation_height": 96, "observation_width": 128}
SHIFTS = [{"light_shift": level} for level in LIGHTING_LEVELS] + [{"table_shift": level} for level in TABLE_LEVELS]
SHIFT_IDS = [f"{name}={level}" for shift in SHIFTS for name, level in shift.items()]


EXPERT_STEPS = 260
"""Seed 7's expert grasps the cube (reward 1 at step 153), lifts it (2) and hands it over (4 at step 210): the
physics compared under a shift has contacts, not only free arm motion."""


def _state(env) -> np.ndarray:
    data = env._env.physics.data  # the dm_control env is only reachable there
    return np.concatenate([data.qpos, data.qvel, data.ctrl, data.act])


def _physics_step(env, action: np.ndarray) -> float:
    """The env's step without its render: what dm_control's ``Environment.step`` does to the physics."""
    dm_env = env._env
    dm_env.task.before_step(action, dm_env.physics)
    dm_env.physics.step(dm_env._n_sub_steps)
    dm_env.task.after_step(dm_env.physics)
    return dm_env.task.get_reward(dm_env.physics)


def _rollout(env, rendered_steps: int = 3) -> tuple[list[np.ndarray], list[np.ndarray], list[float]]:
    """States and rewards of seed 7 under its expert's first ``EXPERT_STEPS`` actions, and the ``top`` images of
    the reset and the first ``rendered_steps`` steps (the later ones step the physics only, which is cheaper)."""
    observation, _ = env.reset(seed=7)
    states, images, rewards = [_state(env)], [observation["pixels"]["top"]], []
    for step, action in enumerate(joint_trajectory("transfer_cube", 7)[:EXPERT_STEPS]):
        if step < rendered_steps:
            observation, reward, *_ = env.step(action)
            images.append(observation["pixels"]["top"])
        else:
            reward = _physics_step(env, action)
        states.append(_state(env))
        rewards.append(reward)
    return states, images, rewards


@pytest.fixture(scope="module")
def unshifted():
    return _rollout(FastAlohaEnv(task="transfer_cube", obs_type="pixels_agent_pos", **SIZE))


def test_turned_and_lowered_by_hand():
    down_45 = np.array([[1.0, 0.0, -1.0]]) / np.sqrt(2)  # azimuth 0, 45 degrees below the horizon
    np.testing.assert_allclose(turned_and_lowered(down_45, 90.0, 15.0), [[0.0, np.cos(np.pi / 6), -0.5]],
                               atol=1e-12)
    np.testing.assert_allclose(turned_and_lowered(down_45, 0.0, 0.0), down_45, atol=1e-12)
    with pytest.raises(ValueError, match="horizon"):
        turned_and_lowered(down_45, 0.0, 45.0)


@pytest.mark.parametrize("task, xml", [("transfer_cube", "bimanual_viperx_transfer_cube.xml"),
                                       ("insertion", "bimanual_viperx_insertion.xml")])
@pytest.mark.parametrize("flags", [{}, {"light_shift": 0, "table_shift": 0}], ids=["defaults", "zeros"])
def test_no_shift_renders_gym_alohas_scene_bit_for_bit(task, xml, flags):
    """Level 0 is today's env: gym-aloha's XML without the shadow map, rendered here from the env's state."""
    env = FastAlohaEnv(task=task, obs_type="pixels_agent_pos", **SIZE, **flags)
    reference = mujoco.Physics.from_xml_path(str(ASSETS_DIR / xml))
    reference.model.vis.quality.shadowsize = 0
    model = env._env.physics.model
    for name in ("light_diffuse", "light_specular", "light_ambient", "light_dir", "light_pos", "geom_rgba"):
        np.testing.assert_array_equal(getattr(model, name), getattr(reference.model, name), err_msg=name)
    for name in ("ambient", "diffuse", "specular"):
        np.testing.assert_array_equal(getattr(model.vis.headlight, name), getattr(reference.model.vis.headlight, name))
    rng = np.random.default_rng(0)
    image = env.reset(seed=7)[0]["pixels"]["top"]
    for step in range(4):
        if step:
            image = env.step(rng.uniform(-0.3, 0.3, size=14).astype(np.float32))[0]["pixels"]["top"]
        with reference.reset_context():
            reference.data.qpos[:] = env._env.physics.data.qpos
            reference.data.qvel[:] = env._env.physics.data.qvel
        np.testing.assert_array_equal(image, reference.render(SIZE["observation_height"], SIZE["observation_width"],
                                                              camera_id="top"))


@pytest.mark.parametrize("shift", SHIFTS, ids=SHIFT_IDS)
def test_a_shift_changes_the_image_and_not_the_physics(shift, unshifted):
    states, images, rewards = _rollout(FastAlohaEnv(task="transfer_cube", obs_type="pixels_agent_pos", **SIZE,
                                                    **shift))
    base_states, base_images, base_rewards = unshifted
    for state, base_state in zip(states, base_states, strict=True):
        np.testing.assert_array_equal(state, base_state)
    assert rewards == base_rewards and max(base_rewards) == 4
    for image, base_image in zip(images, base_images, strict=True):
        assert np.abs(image.astype(int) - base_image).mean() > 1.0  # of 255, over all pixels


def _first_image(**shift) -> np.ndarray:
    env = FastAlohaEnv(task="transfer_cube", obs_type="pixels_agent_pos", **SIZE, **shift)
    return env.reset(seed=7)[0]["pixels"]["top"].astype(float)


def test_levels_go_the_documented_way():
    """Lighting: each level darker overall, and warmer (red over blue) than the one before. Table: each level
    brighter and browner (red over blue) than the one before, as its colour nears the pale wood."""
    lit = [_first_image(light_shift=level) for level in (0, *LIGHTING_LEVELS)]
    assert all(a.mean() > b.mean() for a, b in pairwise(lit))
    warmth = [image[..., 0].sum() / image[..., 2].sum() for image in lit]
    assert all(a < b for a, b in pairwise(warmth))
    tables = [_first_image(table_shift=level) for level in (0, *TABLE_LEVELS)]
    assert all(a.mean() < b.mean() for a, b in pairwise(tables))
    browness = [(image[..., 0] - image[..., 2]).mean() for image in tables]
    assert all(a < b for a, b in pairwise(browness))


def _labels(gym_kwargs: dict, steps: int = 5) -> list[np.ndarray]:
    config = AlohaFastSdnEnv(task="AlohaTransferCube-v0", **SIZE)
    env = make_segmented_aloha(config.package_name, config.gym_id, {**config.gym_kwargs, **gym_kwargs}, True)
    key = f"{SEGMENTATION_FIELD}.top"
    rng = np.random.default_rng(1)
    try:
        labels = [env.reset(seed=3)[0][key]]
        for _ in range(steps):
            labels.append(env.step(rng.uniform(-0.3, 0.3, size=14).astype(np.float32))[0][key])
    finally:
        env.close()
    return labels


@pytest.fixture(scope="module")
def unshifted_labels():
    labels = _labels({})
    assert set(np.unique(labels[0])) == {0, 1, ROBOT_LABEL}  # the cube, the robot, the rest
    return labels


@pytest.mark.parametrize("shift", [*SHIFTS, {"light_shift": 4, "table_shift": 4}],
                         ids=[*SHIFT_IDS, "both=4"])
def test_simulator_masks_are_the_same_under_every_shift(shift, unshifted_labels):
    for labels, base in zip(_labels(shift), unshifted_labels, strict=True):
        np.testing.assert_array_equal(labels, base)


def test_the_env_config_passes_the_shift_to_the_env():
    config = AlohaFastEnv(task="AlohaTransferCube-v0", light_shift=2, table_shift=3, **SIZE)
    assert config.gym_kwargs["light_shift"] == 2 and config.gym_kwargs["table_shift"] == 3
    vector = make_env(config, n_envs=1, use_async_envs=False)["aloha_fast"][0]
    try:
        image = vector.reset(seed=[7])[0]["pixels"]["top"][0]
    finally:
        vector.close()
    np.testing.assert_array_equal(image, _first_image(light_shift=2, table_shift=3))


@pytest.mark.parametrize("field, value", [("light_shift", 5), ("table_shift", -1), ("light_shift", True),
                                          ("table_shift", "2")])
def test_a_level_that_does_not_exist_is_refused_naming_the_field_and_the_levels(field, value):
    message = rf"env\.{field}: must be one of 0, 1, 2, 3, 4, got {value!r}; leave it out"
    with pytest.raises(SDNConfigError, match=message):
        SceneShift(**{field.removesuffix("_shift"): value})
    with pytest.raises(SDNConfigError, match=message):
        AlohaFastEnv(task="AlohaTransferCube-v0", **{field: value})
    with pytest.raises(SDNConfigError, match=message):
        FastAlohaEnv(task="transfer_cube", **{field: value})


def test_the_strip_shows_every_level_of_each_shift_in_its_own_row():
    import importlib.util
    from pathlib import Path

    path = Path(__file__).resolve().parents[2] / "scripts/closed_loop/shift_strip.py"
    spec = importlib.util.spec_from_file_location("shift_strip", path)
    shift_strip = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(shift_strip)
    height, width, bar = 24, 32, shift_strip.LABEL_HEIGHT
    sheet = np.asarray(shift_strip.strip(7, height, width))
    assert sheet.shape == (2 * (height + bar), 5 * width, 3)
    for row, name in enumerate(("light_shift", "table_shift")):
        for column, level in enumerate((0, 1, 2, 3, 4)):
            tile = sheet[row * (height + bar) + bar:(row + 1) * (height + bar), column * width:(column + 1) * width]
            expected = FastAlohaEnv(task="transfer_cube", obs_type="pixels_agent_pos", observation_height=height,
                                    observation_width=width, **{name: level}).reset(seed=7)[0]["pixels"]["top"]
            np.testing.assert_array_equal(tile, expected)
