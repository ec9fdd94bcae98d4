"""Bad input at run time: non-finite observations or candidates stop the step, empty object masks follow the
missing-object rule."""

import pytest
import torch
from test_policies import load, observation

from lerobot_sdn.core.finite import NonFiniteError
from lerobot_sdn.masking.keys import MASKS_MISSING_KEY, mask_key

IMAGE = "observation.images.top"
FLAGS = ("--sdn.enable=true", "--sdn.num_samples=4", "--sdn.knn_k=2", "--sdn.top_m=2")


@pytest.fixture(scope="module")
def pi0(tiny_checkpoints):
    folder = tiny_checkpoints["pi0"]
    policy, cfg = load(folder, *FLAGS)
    return policy, cfg, observation(folder, cfg)


@pytest.mark.parametrize(("key", "value"), [("observation.state", float("nan")), (IMAGE, float("inf"))])
def test_a_non_finite_observation_stops_the_step_naming_it(pi0, key, value):
    policy, _, batch = pi0
    batch = dict(batch)
    batch[key] = batch[key].clone()
    batch[key][1].view(-1)[3] = value
    with pytest.raises(NonFiniteError, match=rf"{key} in environments \[1\]"):
        policy.sdn_step(batch)


def test_non_finite_candidates_are_never_ranked(tiny_checkpoints, pi0):
    _, _, batch = pi0
    policy, _ = load(tiny_checkpoints["pi0"], *FLAGS)
    with torch.no_grad():
        policy.model.action_out_proj.bias[0] = float("nan")  # a diverged model: every candidate is NaN
    with pytest.raises(NonFiniteError, match=r"real observation .*\{0: \[0, 1, 2, 3\], 1: \[0, 1, 2, 3\]\}"):
        policy.sdn_step(dict(batch))
    assert policy.last_sdn_step is None


def test_a_later_round_names_its_candidates_by_their_place_in_the_step():
    from lerobot_sdn.core.finite import check_candidates

    chunks = torch.zeros(2, 4, 3, 2)
    chunks[1, 2, 0, 1] = float("inf")  # environment 1, the third candidate of a round that starts at 8
    check_candidates("real", chunks[:1], first=8)
    with pytest.raises(NonFiniteError, match=r"real observation hold NaN or inf \(environment: candidates \{1: \[10\]\}\)"):
        check_candidates("real", chunks, first=8)


def test_an_empty_supplied_mask_is_a_missing_object(pi0):
    """Environment 0 gets an empty mask: the step is the one the masking step's "not found" flag gives."""
    policy, cfg, batch = pi0
    noise = torch.randn(2, 4, cfg.chunk_size, cfg.max_action_dim, generator=torch.Generator().manual_seed(1))
    flagged = policy.sdn_step({**batch, MASKS_MISSING_KEY: torch.tensor([True, False])}, noise=noise)
    mask = batch[mask_key(IMAGE)].clone()
    mask[0] = 0  # nothing to hide: environment 0's negative would equal its real observation
    batch = {**batch, mask_key(IMAGE): mask}
    step = policy.sdn_step(batch, noise=noise)
    assert torch.equal(step.selection.index, flagged.selection.index)
    assert torch.equal(step.chunk, flagged.chunk)
    grounding = step.selection.grounding
    torch.testing.assert_close(grounding, flagged.selection.grounding, equal_nan=True)
    assert torch.isnan(grounding[0]).all() and not torch.isnan(grounding[1]).any()

    cfg.sdn.masking.on_missing_object = "error"
    try:
        with pytest.raises(RuntimeError, match=r"no object to hide for environments \[0\]"):
            policy.sdn_step(batch)
    finally:
        cfg.sdn.masking.on_missing_object = "smoothness_only"
