"""Ground-truth masks from a real gym-aloha render (MUJOCO_GL=egl), checked against the geoms'
segmentation ids of dm_control's own segmentation render."""

from __future__ import annotations

import pickle
from functools import partial

import numpy as np
import pytest
import torch
from lerobot.envs.configs import EnvConfig
from lerobot.envs.utils import preprocess_observation
from lerobot.processor import TransitionKey

from lerobot_sdn.masking import MASKS_MISSING_KEY, MaskingConfig, ObjectMaskingStep
from lerobot_sdn.masking.geometry import boxes_to_mask, dilate, masks_to_boxes
from lerobot_sdn.masking.simulator.labels import (
    AlohaFastSdnEnv,
    AlohaLabelRenderer,
    AlohaSdnEnv,
    label_image,
    make_segmented_aloha,
)

pytest.importorskip("gym_aloha")


def test_label_image():
    geom_ids = np.array([[-1, 0, 3], [4, 7, 9]])
    labels = label_image(geom_ids, object_geoms=[[3], [4, 9]], robot_geoms=[7])
    assert labels.tolist() == [[0, 0, 1], [2, 255, 2]] and labels.dtype == np.uint8


def test_registered_env_types():
    assert EnvConfig.get_choice_class("aloha_sdn") is AlohaSdnEnv
    assert EnvConfig.get_choice_class("aloha_fast_sdn") is AlohaFastSdnEnv
    config = AlohaSdnEnv(task="AlohaTransferCube-v0")
    assert config.type == "aloha_sdn" and config.gym_id == "gym_aloha/AlohaTransferCube-v0"
    for config_class in (AlohaSdnEnv, AlohaFastSdnEnv):
        with pytest.raises(ValueError, match="pixels_agent_pos"):
            config_class(obs_type="pixels")


def _expected_labels(physics, object_geom_names, height, width):
    """Labels from MuJoCo's segmentation render, named by geom, computed independently of the wrapper."""
    model = physics.model
    render = physics.render(height=height, width=width, camera_id="top", segmentation=True)
    names = np.array([""] + [model.id2name(g, "geom") for g in range(model.ngeom)])
    geom_names = names[np.where(render[..., 1] == 5, render[..., 0], -1) + 1]
    labels = np.zeros(geom_names.shape, dtype=np.uint8)
    labels[np.char.startswith(geom_names, "vx300s_")] = 255
    for index, group in enumerate(object_geom_names):
        labels[np.isin(geom_names, group)] = index + 1
    return labels


def test_label_renderer_refuses_a_task_without_known_objects():
    from lerobot_sdn.envs.aloha_fast import load_physics_without_shadows

    physics = load_physics_without_shadows("bimanual_viperx_transfer_cube.xml")
    with pytest.raises(ValueError, match="no task objects known for gym-aloha task 'stack_cubes'; known: "):
        AlohaLabelRenderer(physics, "stack_cubes", {"top": (48, 64)})


INSERTION = [["red_peg"], ["socket-1", "socket-2", "socket-3", "socket-4", "pin"]]


@pytest.mark.parametrize(
    ("config", "objects"),
    [
        (AlohaSdnEnv(task="AlohaInsertion-v0", episode_length=5), INSERTION),
        (AlohaSdnEnv(task="AlohaTransferCube-v0", episode_length=5), [["red_box"]]),
        (
            AlohaFastSdnEnv(
                task="AlohaInsertion-v0", episode_length=5, observation_height=240, observation_width=320
            ),
            INSERTION,
        ),
    ],
    ids=["insertion", "transfer_cube", "fast_insertion_240x320"],
)
def test_aloha_labels_and_masks_match_the_object_geoms(config, objects):
    height, width = config.observation_height, config.observation_width
    vector = config.create_envs(n_envs=1)[config.type][0]
    try:
        observation, _ = vector.reset(seed=0)
        physics = vector.envs[0].unwrapped._env.physics
        labels = observation["sdn_segmentation.top"]
        assert observation["pixels"]["top"].shape == (1, height, width, 3)
        assert labels.shape == (1, 1, height, width) and labels.dtype == np.uint8
        expected = _expected_labels(physics, objects, height, width)
        np.testing.assert_array_equal(labels[0, 0], expected)
        for index in range(len(objects)):
            assert (expected == index + 1).sum() > 10  # every object is visible from the top camera
        assert (expected == 255).sum() > 2_000
        # The object pixels are where the camera image shows the red peg / cube.
        rgb = observation["pixels"]["top"][0].astype(int)
        red = expected == 1
        assert (rgb[red, 0] - rgb[red, 1:].max(axis=1)).mean() > 50

        batch = preprocess_observation(observation)
        assert batch["observation.sdn_segmentation.top"].shape == (1, 1, height, width)
        transition = {
            TransitionKey.OBSERVATION: batch,
            TransitionKey.COMPLEMENTARY_DATA: {"task": ["insertion"]},
        }
        objects_mask = torch.from_numpy((expected > 0) & (expected < 255))
        robot = torch.from_numpy(expected == 255)
        for mask_type in ("segmentation", "box"):
            step = ObjectMaskingStep(
                masking=MaskingConfig(source="simulator", mask_type=mask_type), mask_pad_px=3, replan_every=1
            )
            out = step(transition)[TransitionKey.OBSERVATION]
            mask = out["observation.sdn_masks.top"][0, 0].bool()
            assert out[MASKS_MISSING_KEY].tolist() == [False]
            assert not (mask & robot).any()
            assert (mask | robot)[objects_mask].all()  # every object pixel is hidden
            if mask_type == "segmentation":
                assert torch.equal(mask, dilate(objects_mask, 3) & ~robot)
            else:
                per_object = torch.stack([torch.from_numpy(expected == i + 1) for i in range(len(objects))])
                boxes, present = masks_to_boxes(per_object)
                assert torch.equal(mask, boxes_to_mask(boxes, present, height, width, 3) & ~robot)

        # The labels follow the state step after step (the arms move, so the robot's pixels change).
        actions = np.random.default_rng(0).uniform(-0.5, 0.5, size=(3, 1, 14)).astype(np.float32)
        previous = labels[0, 0]
        for action in actions:
            observation, *_ = vector.step(action)
            labels = observation["sdn_segmentation.top"]
            assert labels.shape == (1, 1, height, width)
            np.testing.assert_array_equal(labels[0, 0], _expected_labels(physics, objects, height, width))
            assert (labels[0, 0] != previous).any()
            previous = labels[0, 0]
        assert vector.call("task")[0] in ("insertion", "transfer_cube")
    finally:
        vector.close()


@pytest.mark.parametrize("config_class", [AlohaSdnEnv, AlohaFastSdnEnv])
def test_env_factory_pickles_for_async_vector_envs(config_class):
    config = config_class()
    factory = partial(
        make_segmented_aloha,
        config.package_name,
        config.gym_id,
        config.gym_kwargs,
        config.disable_env_checker,
    )
    assert pickle.loads(pickle.dumps(factory)).args == factory.args
