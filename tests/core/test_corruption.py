"""Negative observations: what each corruption changes, and the errors for missing inputs."""

import pytest
import torch

from lerobot_sdn.core.corruption import negative_observation, stack_observations
from lerobot_sdn.masking.keys import mask_key

IMAGE = "observation.images.top"


def batch(b=2, h=4, w=5):
    return {
        IMAGE: torch.rand(b, 3, h, w) * 0.5 + 0.5,  # strictly positive, so zeros mark what was filled
        "observation.state": torch.randn(b, 14),
        "observation.language.tokens": torch.randint(1, 50, (b, 6)),
        "observation.language.attention_mask": torch.ones(b, 6, dtype=torch.bool),
        "task": ["insertion"] * b,
    }


def test_mask_zero_fills_exactly_the_masked_pixels():
    obs = batch()
    mask = torch.zeros(2, 1, 4, 5)
    mask[0, 0, 1:3, 2:4] = 1
    mask[1, 0, 0, 0] = 1
    obs[mask_key(IMAGE)] = mask
    neg = negative_observation(obs, "mask", [IMAGE])
    assert torch.equal(neg[IMAGE] == 0, mask.bool().expand(-1, 3, -1, -1))
    assert torch.equal(neg[IMAGE][mask.expand(-1, 3, -1, -1) == 0], obs[IMAGE][mask.expand(-1, 3, -1, -1) == 0])
    assert neg["observation.state"] is obs["observation.state"]
    assert obs[IMAGE].min() > 0  # the input is left alone


def test_mask_accepts_unbatched_channel_and_checks_shape():
    obs = batch()
    obs[mask_key(IMAGE)] = torch.ones(2, 4, 5)
    assert negative_observation(obs, "mask", [IMAGE])[IMAGE].abs().sum() == 0
    obs[mask_key(IMAGE)] = torch.ones(2, 1, 8, 10)
    with pytest.raises(ValueError, match="observation.sdn_masks.top has shape"):
        negative_observation(obs, "mask", [IMAGE])


def test_missing_masks_name_the_key_to_add():
    with pytest.raises(KeyError, match="observation.sdn_masks.top"):
        negative_observation(batch(), "mask", [IMAGE])


def test_text_hides_all_instruction_tokens_and_state_zeroes_the_state():
    obs = batch()
    text = negative_observation(obs, "text", [IMAGE])
    assert not text["observation.language.attention_mask"].any()
    assert torch.equal(text["observation.language.tokens"], obs["observation.language.tokens"])
    state = negative_observation(obs, "state", [IMAGE])
    assert state["observation.state"].abs().sum() == 0
    assert state[IMAGE] is obs[IMAGE]


def test_stack_observations_puts_the_second_after_the_first():
    a, b = batch(), batch()
    stacked = stack_observations(a, b)
    assert torch.equal(stacked[IMAGE], torch.cat([a[IMAGE], b[IMAGE]]))
    assert stacked["task"] == ["insertion"] * 4


def test_mask_key_rejects_non_image_keys():
    with pytest.raises(ValueError, match="not a camera key"):
        mask_key("observation.state")


def test_a_combined_corruption_hides_every_part_in_one_negative():
    obs = batch()
    mask = torch.zeros(2, 1, 4, 5)
    mask[:, 0, 0, 1] = 1
    obs[mask_key(IMAGE)] = mask
    neg = negative_observation(obs, "mask+text", [IMAGE])
    expected_image = obs[IMAGE].clone()
    expected_image[:, :, 0, 1] = 0
    assert torch.equal(neg[IMAGE], expected_image)
    assert torch.equal(neg["observation.language.attention_mask"], torch.zeros(2, 6, dtype=torch.bool))
    assert neg["observation.state"] is obs["observation.state"]  # not a part: untouched
    assert obs["observation.language.attention_mask"].all() and obs[IMAGE].min() > 0
