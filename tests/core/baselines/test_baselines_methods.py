"""``--policy.sdn.method``: configuration and the best-of-N random control."""

import sys
from pathlib import Path

import pytest
import torch

from lerobot_sdn.core.config import SDNConfig
from lerobot_sdn.core.methods import METHODS, RandomPick

sys.path.insert(0, str(Path(__file__).resolve().parents[2]))  # tests/: reuse the policy-test helpers
from test_policies import load, observation


def test_every_configurable_method_has_an_implementation():
    from lerobot_sdn.core.config import METHODS as CONFIGURABLE

    assert set(CONFIGURABLE) == set(METHODS)


@pytest.mark.parametrize(
    ("method", "candidates", "negatives"),
    [
        ("sdn", 5, True),
        ("cfg", 1, False),
        ("wng", 1, False),
        ("acg", 1, False),
        ("pcd", 5, True),
        ("best_of_n_random", 5, False),
    ],
)
def test_candidates_and_negatives_per_method(method, candidates, negatives):
    sdn = SDNConfig(enable=True, method=method, num_samples=5, knn_k=2, top_m=2)
    assert (sdn.num_candidates, sdn.uses_negatives) == (candidates, negatives)
    assert sdn.uses_grounding == (method == "sdn")


@pytest.mark.parametrize(
    ("kwargs", "field"),
    [
        ({"method": "beam"}, "sdn.method"),
        ({"method": "pcd", "num_samples": 1}, "sdn.num_samples"),
        ({"cfg": {"weight": -1.0}}, "sdn.cfg.weight"),
        ({"wng": {"noise_std": 0.0}}, "sdn.wng.noise_std"),
        ({"acg": {"layers": [1, 1]}}, "sdn.acg.layers"),
        ({"pcd": {"keep_threshold": 1.5}}, "sdn.pcd.keep_threshold"),
    ],
)
def test_bad_settings_name_the_field(kwargs, field):
    from lerobot_sdn.core.baselines.config import (
        GuidanceConfig,
        LayerGuidanceConfig,
        PCDConfig,
        WhiteNoiseGuidanceConfig,
    )

    types = {
        "cfg": GuidanceConfig,
        "wng": WhiteNoiseGuidanceConfig,
        "acg": LayerGuidanceConfig,
        "pcd": PCDConfig,
    }
    kwargs = {k: types[k](**v) if k in types else v for k, v in kwargs.items()}
    with pytest.raises(ValueError, match=field.replace(".", r"\.")):
        SDNConfig(**kwargs)


def test_sdn_only_settings_do_not_constrain_the_baselines():
    SDNConfig(method="pcd", num_samples=3)  # knn_k=6, top_m=3 would not fit N=3, but PCD uses neither


def test_best_of_n_random_draws_the_pick_from_the_seeded_generator(tiny_checkpoints):
    folder = tiny_checkpoints["pi0"]
    policy, cfg = load(
        folder, "--sdn.enable=true", "--sdn.method=best_of_n_random", "--sdn.num_samples=4", "--sdn.seed=3"
    )
    noise = torch.randn(2, 4, cfg.chunk_size, cfg.max_action_dim)
    with torch.no_grad():
        chunk = policy.predict_action_chunk(observation(folder, cfg), noise=noise)
    step = policy.last_sdn_step
    expected = torch.randint(4, (2,), generator=torch.Generator().manual_seed(3))
    assert torch.equal(step.selection.index, expected)
    assert torch.equal(chunk, step.positives[torch.arange(2), expected])
    assert step.negatives is None and step.selection.grounding.isnan().all()


def test_random_pick_reaches_every_candidate():
    positives = torch.arange(6.0).view(1, 6, 1, 1).expand(300, 6, 4, 1)
    choice = RandomPick().choose(
        positives,
        None,
        SDNConfig(method="best_of_n_random", num_samples=6),
        (4, 4),
        torch.Generator().manual_seed(0),
    )
    counts = torch.bincount(choice.selection.index, minlength=6)
    assert counts.min() > 25  # about 50 each of 300
    assert torch.equal(choice.chunk[:, 0, 0], choice.selection.index.float())
