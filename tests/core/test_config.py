"""SDNConfig rejects bad combinations at config time, naming the field."""

import pytest

from lerobot_sdn.core.config import SDNConfig


@pytest.mark.parametrize(
    ("kwargs", "field"),
    [
        ({"num_samples": 6, "knn_k": 6}, "sdn.knn_k"),
        ({"num_samples": 4, "top_m": 5, "knn_k": 2}, "sdn.top_m"),
        ({"num_samples": 1}, "sdn.num_samples"),
        ({"stages": "both"}, "sdn.stages"),
        ({"score": "mine"}, "sdn.score"),
        ({"corruption": "blur"}, "sdn.corruption"),
        ({"mask_pad_px": -1}, "sdn.mask_pad_px"),
        ({"grounding_horizon": 0}, "sdn.grounding_horizon"),
    ],
)
def test_invalid_settings_name_the_field(kwargs, field):
    with pytest.raises(ValueError, match=field):
        SDNConfig(**kwargs)


def test_ablations_relax_what_they_do_not_use():
    SDNConfig(stages="smoothness", num_samples=1)  # no kNN, no shortlist
    SDNConfig(stages="grounding", num_samples=4, knn_k=3, top_m=10)  # top_m unused


def test_horizons_default_to_executed_steps_and_whole_chunk():
    assert SDNConfig().horizons(chunk_size=50, n_action_steps=10) == (10, 50)
    assert SDNConfig(smoothness_horizon=20).horizons(50, 10) == (10, 20)
    assert SDNConfig().horizons(chunk_size=50, n_action_steps=50) == (50, 50)


@pytest.mark.parametrize(
    ("kwargs", "field"),
    [
        ({"grounding_horizon": 60}, "sdn.grounding_horizon"),
        ({"smoothness_horizon": 60}, "sdn.smoothness_horizon"),
        ({"smoothness_horizon": 10}, "sdn.smoothness_horizon"),  # not longer than the 10 executed steps
        ({"smoothness_horizon": 3}, "sdn.smoothness_horizon"),  # JerkRMS needs four steps
    ],
)
def test_horizons_beyond_the_chunk_fail(kwargs, field):
    with pytest.raises(ValueError, match=field):
        SDNConfig(**kwargs).horizons(chunk_size=50, n_action_steps=10)


@pytest.mark.parametrize(
    ("kwargs", "field", "hint"),
    [
        ({"adaptive": True, "method": "pcd"}, "sdn.adaptive", "method='sdn'"),
        ({"adaptive": True, "num_samples": 12, "adaptive_round": 5}, "sdn.adaptive_round", r"\[1, 2, 3, 4, 6, 12\]"),
        ({"adaptive": True, "num_samples": 12, "adaptive_round": 24}, "sdn.adaptive_round", "must divide"),
        ({"adaptive_round": 0}, "sdn.adaptive_round", "at least 1"),
        ({"adaptive_patience": 0}, "sdn.adaptive_patience", "at least 1"),
    ],
)
def test_invalid_adaptive_settings_name_the_field_and_the_range(kwargs, field, hint):
    with pytest.raises(ValueError, match=f"{field}: .*{hint}"):
        SDNConfig(**kwargs)


def test_adaptive_round_need_not_divide_num_samples_while_adaptive_is_off():
    SDNConfig(num_samples=6, knn_k=3)  # the default round 4 is only read with adaptive=true


def test_fewest_candidates_is_what_the_selection_accepts():
    assert SDNConfig(num_samples=12, knn_k=6, top_m=3).fewest_candidates == 7  # 6 neighbours besides itself
    assert SDNConfig(num_samples=12, knn_k=2, top_m=5).fewest_candidates == 5  # stage 2 needs top_m
    assert SDNConfig(stages="grounding", knn_k=2, top_m=5).fewest_candidates == 3  # no stage 2
    assert SDNConfig(stages="smoothness", top_m=5).fewest_candidates == 1


def test_adaptive_settings_that_cannot_stop_early_say_so(caplog):
    # knn_k=6: the selection runs from 7 candidates, rounds of 4 first compare at 8 and could settle at 12
    assert SDNConfig(adaptive=True, num_samples=12, adaptive_round=4).adaptive_earliest_stop == 12
    assert "every step samples all num_samples=12" in caplog.text
    caplog.clear()
    assert SDNConfig(adaptive=True, num_samples=24, adaptive_round=4).adaptive_earliest_stop == 12
    assert SDNConfig(adaptive=True, num_samples=12, adaptive_round=2).adaptive_earliest_stop == 10
    assert caplog.text == ""
