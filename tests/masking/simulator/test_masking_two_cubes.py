"""Per-object simulator masks on the two-cube tasks (``--policy.sdn.masking.objects``), checked against the
cubes' pixels in dm_control's own segmentation render."""

from __future__ import annotations

import numpy as np
import pytest
import torch
from lerobot.envs.utils import preprocess_observation
from lerobot.processor import TransitionKey

from lerobot_sdn.masking import MaskingConfig, ObjectMaskingStep
from lerobot_sdn.masking.geometry import boxes_to_mask, masks_to_boxes
from lerobot_sdn.masking.keys import ROLES_KEY, SEGMENTATION_PREFIX
from lerobot_sdn.masking.simulator.labels import AlohaFastSdnEnv
from lerobot_sdn.masking.simulator.source import SimulatorSource
from lerobot_sdn.plumbing.errors import SDNConfigError

HEIGHT, WIDTH = 96, 128


def _geom_pixels(physics, names: set[str]) -> torch.Tensor:
    """(H, W) bool: pixels of the top camera showing a geom named in ``names`` (dm_control's render)."""
    model = physics.model
    render = physics.render(height=HEIGHT, width=WIDTH, camera_id="top", segmentation=True)
    geoms = np.where(render[..., 1] == 5, render[..., 0], -1)
    ids = [model.name2id(name, "geom") for name in names]
    return torch.from_numpy(np.isin(geoms, ids))


def _masks(batch: dict, objects: list[str], mask_type: str) -> tuple[torch.Tensor, dict]:
    step = ObjectMaskingStep(masking=MaskingConfig(source="simulator", mask_type=mask_type, objects=objects),
                             mask_pad_px=0, replan_every=1)
    out = step({TransitionKey.OBSERVATION: batch, TransitionKey.COMPLEMENTARY_DATA: {"task": ["t"]}})
    observation = out[TransitionKey.OBSERVATION]
    return observation["observation.sdn_masks.top"][0, 0].bool(), observation


@pytest.fixture(scope="module")
def scenes():
    """Per (task, seed): the first observation batch and each cube's pixels."""
    out = {}
    for task, seed in (("AlohaTransferCubeDistractor-v0", 0), ("AlohaTransferCubeInstruction-v0", 1)):
        config = AlohaFastSdnEnv(task=task, observation_height=HEIGHT, observation_width=WIDTH,
                                 episode_length=5)
        vector = config.create_envs(n_envs=1)[config.type][0]
        try:
            observation, _ = vector.reset(seed=seed)
            physics = vector.envs[0].unwrapped._env.physics  # noqa: SLF001
            pixels = {cube: _geom_pixels(physics, {f"{cube}_box"}) for cube in ("red", "blue")}
            robot = torch.from_numpy(observation["sdn_segmentation.top"][0, 0] == 255)
            instruction = vector.call("task_description")[0]
            out[task] = (preprocess_observation(observation), pixels, robot, instruction)
        finally:
            vector.close()
    return out


@pytest.mark.parametrize(
    ("task", "objects", "cubes"),
    [
        ("AlohaTransferCubeDistractor-v0", ["target"], {"red"}),
        ("AlohaTransferCubeDistractor-v0", ["distractor"], {"blue"}),
        ("AlohaTransferCubeDistractor-v0", ["target", "distractor"], {"red", "blue"}),
        ("AlohaTransferCubeInstruction-v0", ["target"], {"blue"}),  # seed 1 names the blue cube
        ("AlohaTransferCubeInstruction-v0", ["distractor"], {"red"}),
    ],
)
def test_each_object_mask_covers_its_own_cube_only(scenes, task, objects, cubes):
    batch, pixels, robot, instruction = scenes[task]
    if task == "AlohaTransferCubeInstruction-v0":
        assert instruction == "transfer the blue cube"
    expected = torch.zeros(HEIGHT, WIDTH, dtype=torch.bool)
    for cube in cubes:
        assert pixels[cube].sum() >= 4  # both cubes are in view (a 4 cm cube covers ~3x3 pixels here)
        expected |= pixels[cube]
    others = torch.zeros_like(expected)
    for cube in {"red", "blue"} - cubes:
        others |= pixels[cube]

    mask, observation = _masks(batch, objects, "segmentation")
    assert torch.equal(mask, expected & ~robot)
    assert not any(key.startswith(SEGMENTATION_PREFIX) for key in observation)  # inputs of the step only

    mask, _ = _masks(batch, objects, "box")
    per_cube = torch.stack([pixels[cube] & ~robot for cube in sorted(cubes)])
    boxes, present = masks_to_boxes(per_cube)
    assert torch.equal(mask, boxes_to_mask(boxes, present, HEIGHT, WIDTH, 0) & ~robot)
    assert not (mask & others).any()


def _labels_and_roles(roles: list[int] | None) -> dict:
    labels = torch.zeros(1, 1, 8, 8)
    labels[0, 0, 1:3, 1:3] = 1
    observation = {"observation.sdn_segmentation.top": labels}
    if roles is not None:
        observation[ROLES_KEY] = torch.tensor([roles], dtype=torch.float32)
    return observation


def test_a_role_the_task_lacks_is_refused_in_one_line_listing_its_objects():
    images = {"observation.images.top": torch.zeros(1, 3, 8, 8)}
    with pytest.raises(SDNConfigError) as caught:  # TransferCube's one cube is a target
        SimulatorSource(("distractor",)).locate(images, None, _labels_and_roles([1]))
    assert str(caught.value) == (
        "sdn.masking.objects: this task has no ['distractor'] object (env 0); its objects: ['target']; "
        "choose among them with --policy.sdn.masking.objects=[...]"
    )
    needs_roles = r"^sdn\.masking\.objects: \['distractor'\] needs the env's object roles"
    with pytest.raises(SDNConfigError, match=needs_roles):
        SimulatorSource(("distractor",)).locate(images, None, _labels_and_roles(None))
    with pytest.raises(ValueError, match="role codes are 1..2"):
        SimulatorSource().locate(images, None, _labels_and_roles([3]))
    # without roles every labelled object is a target, as before the roles existed
    located = SimulatorSource().locate(images, None, _labels_and_roles(None))
    assert located.cameras["top"].masks[0, 0].sum() == 4
