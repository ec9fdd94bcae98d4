"""lerobot-eval's envs against the policy before the first episode (lerobot_sdn.evaluation.run_inputs), on observation
spaces as the envs declare them; the commands themselves are run in tests/plumbing/test_startup_checks.py."""

from types import SimpleNamespace

import gymnasium as gym
import numpy as np
import pytest
from lerobot.configs.types import FeatureType, PolicyFeature
from lerobot.processor import RenameObservationsProcessorStep

from lerobot_sdn.evaluation.run_inputs import check_env_inputs, observation_shapes
from lerobot_sdn.masking import MaskingConfig
from lerobot_sdn.masking.step import ObjectMaskingStep
from lerobot_sdn.plumbing.errors import SDNConfigError
from lerobot_sdn.policies import DiffusionConfig, PI0Config


def camera(height, width, channels=3):
    return gym.spaces.Box(0, 255, (height, width, channels), np.uint8)


def vector_env(cameras, labels=()):
    """What lerobot-eval's vector env declares: gym-aloha's pixels dict, state, and label images."""
    spaces = {"pixels": gym.spaces.Dict(cameras), "agent_pos": gym.spaces.Box(-1, 1, (14,))}
    spaces |= {f"sdn_segmentation.{name}": gym.spaces.Box(0, 255, (1, *cameras[name].shape[:2]), np.uint8)
               for name in labels}
    return SimpleNamespace(single_observation_space=gym.spaces.Dict(spaces))


def features(**cameras):
    inputs = {f"observation.images.{name}": PolicyFeature(FeatureType.VISUAL, shape)
              for name, shape in cameras.items()}
    return {"input_features": {**inputs, "observation.state": PolicyFeature(FeatureType.STATE, (14,))},
            "output_features": {"action": PolicyFeature(FeatureType.ACTION, (14,))}}


def preprocessor(*steps):
    return SimpleNamespace(steps=list(steps))


def rename(rename_map):
    return RenameObservationsProcessorStep(rename_map=rename_map)


def test_the_shapes_are_named_as_the_policy_preprocessor_sees_them():
    env = vector_env({"top": camera(480, 640), "left": camera(240, 320)}, labels=["top"])
    renamed = preprocessor(rename({"observation.images.left": "observation.images.cam"}))
    assert observation_shapes(env, renamed) == {"observation.images.top": (3, 480, 640),
                                                "observation.images.cam": (3, 240, 320),
                                                "observation.sdn_segmentation.top": (1, 480, 640)}


def test_a_diffusion_policy_refuses_another_camera_size_naming_the_flags_to_pass():
    policy = DiffusionConfig(**features(top=(3, 240, 320)), crop_shape=(128, 160))
    with pytest.raises(SDNConfigError) as caught:
        check_env_inputs({"aloha": {0: vector_env({"top": camera(480, 640)})}}, policy, preprocessor())
    assert caught.value.line() == (
        "observation.images.top: the env renders 3x480x640 images, and this diffusion checkpoint takes 3x240x320 "
        "and does not resize them (it would see another part of the scene, or fail); pass "
        "--env.observation_height=240 --env.observation_width=320 (to an env that renders that size, such as "
        "--env.type=aloha_fast), or evaluate a checkpoint trained at 480x640")
    check_env_inputs({"aloha": {0: vector_env({"top": camera(240, 320)})}}, policy, preprocessor())


def test_the_rename_map_decides_which_camera_a_policy_feature_is():
    policy = DiffusionConfig(**features(cam=(3, 96, 128)))
    env = vector_env({"top": camera(480, 640), "wrist": camera(96, 128)})
    renamed = preprocessor(rename({"observation.images.wrist": "observation.images.cam"}))
    check_env_inputs({"aloha": {0: env}}, policy, renamed)
    with pytest.raises(SDNConfigError, match="^observation.images.cam: the env renders 3x480x640"):
        swapped = rename({"observation.images.top": "observation.images.cam",
                          "observation.images.wrist": "observation.images.x"})
        check_env_inputs({"aloha": {0: env}}, policy, preprocessor(swapped))


@pytest.mark.parametrize("policy", [
    DiffusionConfig(**features(top=(3, 96, 128)), resize_shape=(96, 128)),  # resizes, then crops
    PI0Config(**features(top=(3, 96, 128))),
], ids=["diffusion with resize_shape", "pi0"])
def test_a_policy_that_resizes_its_images_takes_any_camera_size(policy):
    check_env_inputs({"aloha": {0: vector_env({"top": camera(480, 640)})}}, policy, preprocessor())


def test_simulator_masks_need_the_label_images_of_every_camera():
    policy = PI0Config(**features(top=(3, 96, 128)))
    masking = preprocessor(ObjectMaskingStep(masking=MaskingConfig(source="simulator"), replan_every=1))
    both = {"top": camera(96, 128), "wrist": camera(96, 128)}
    check_env_inputs({"a": {0: vector_env(both, labels=["top", "wrist"])}}, policy, masking)
    with pytest.raises(SDNConfigError) as caught:
        check_env_inputs({"a": {0: vector_env(both, labels=["top"])}}, policy, masking)
    assert caught.value.line() == (
        "sdn.masking.source: 'simulator' reads the segmentation render that the env publishes beside each camera "
        "(sdn_segmentation.<camera>), and this env publishes none for ['wrist']; use an env that renders it "
        "(--env.type=aloha_fast_sdn or aloha_sdn), or take the masks from "
        "--policy.sdn.masking.source=grounded_sam2|observation")
    check_env_inputs({"a": {0: vector_env(both)}}, policy, preprocessor())  # no masking step: no labels needed
