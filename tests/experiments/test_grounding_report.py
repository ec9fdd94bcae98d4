"""Issue #23's report script: Holm's adjustment by hand, the protocol's readings on hand-built arms, and a
question left out until its arms are complete."""

import json
from pathlib import Path

import grounding_report  # scripts/closed_loop/ (tests/conftest.py)
import pytest

from lerobot_sdn.evaluation.episodes import EpisodeMetrics, aggregate, episode_rows


def write_arm(results: Path, folder: str, arm: str, successes: list[bool],
              wrong_objects: list[bool] | None = None) -> None:
    """A merged arm as run.py merge writes it: per-episode success (and wrong_object on a two-cube task)."""
    wrong_objects = wrong_objects or [None] * len(successes)
    episodes = [EpisodeMetrics(n_steps=10, jerk_rms=0.1, jerk_rms_per_s3=None, atv=0.1, atv_per_s=None,
                               success=s, wrong_object=w) for s, w in zip(successes, wrong_objects, strict=True)]
    overall = aggregate(episodes, None)
    overall["run"] = {"policy_type": "diffusion", "method": "sdn", "num_candidates": 8, "adaptive": False}
    metrics = {"successes": successes, "max_rewards": [4.0 * s for s in successes],
               "sdn_metrics": {"per_episode": episode_rows(episodes), "aggregated": overall}}
    info = {"per_task": [{"task_group": "aloha", "task_id": 0, "metrics": metrics}],
            "overall": {"avg_max_reward": 4.0 * sum(successes) / len(successes), "sdn_metrics": overall}}
    (results / folder / arm).mkdir(parents=True)
    (results / folder / arm / "eval_info.json").write_text(json.dumps(info))


def test_holm_by_hand():
    # sorted 0.01, 0.03, 0.04 -> 3 x 0.01, 2 x 0.03, max(0.06, 0.04): monotone
    assert grounding_report.holm([0.04, 0.01, 0.03]) == pytest.approx([0.06, 0.03, 0.06])
    assert grounding_report.holm([0.5, 0.9]) == pytest.approx([1.0, 1.0])


def test_b_reads_object_grounding_only_when_the_cube_mask_beats_the_sham(tmp_path):
    n = 200
    base = [i < 40 for i in range(n)]  # 20%
    real = [i < 120 for i in range(n)]  # 60%: wins 80 seeds over base, none lost
    write_arm(tmp_path, "dp_tc200_s41000", "base", base)
    write_arm(tmp_path, "dp_tc200_s41000", "sdn_grounding", real)
    write_arm(tmp_path, "dp_tc200_s41000", "sdn_grounding_sham", [i < 60 for i in range(n)])  # 30%
    text = _run(tmp_path)
    b = text.split("## B.")[1].split("## ")[0]
    assert "sdn_grounding vs sdn_grounding_sham: +30.0 points" in b and "seeds +60/-0 of 200" in b
    assert "Reading: the object matters for stage 1" in b
    assert "## C. Does stage 1 at 10 steps need object information at all?\n\nnot ready: sdn_grounding_state, " \
           "density incomplete or not merged" in text
    assert "## A." in text and "not ready: sdn_full_ddim50, sdn_smoothness_ddim50, sdn_grounding_ddim50" in text


def test_b_reads_no_object_grounding_when_the_sham_does_as_well(tmp_path):
    n = 200
    write_arm(tmp_path, "dp_tc200_s41000", "base", [i < 40 for i in range(n)])
    write_arm(tmp_path, "dp_tc200_s41000", "sdn_grounding", [i < 120 for i in range(n)])
    write_arm(tmp_path, "dp_tc200_s41000", "sdn_grounding_sham", [i < 118 or i == 150 for i in range(n)])
    b = _run(tmp_path).split("## B.")[1].split("## ")[0]
    assert "Reading: stage 1's gain at 10 steps is not object grounding" in b


def test_a_reads_the_primary_and_pairs_stage_1_alone_with_both_on_its_100_seeds(tmp_path):
    n = 300
    write_arm(tmp_path, "dp_tc200_s40000", "sdn_smoothness_ddim50", [i < 210 for i in range(n)])  # 70%
    write_arm(tmp_path, "dp_tc200_s40000", "sdn_full_ddim50", [i < 240 for i in range(n)])  # 80%: +30/-0
    # stage 1 alone on the first 100 seeds, where stage 2 alone and both stages succeed on all 100
    write_arm(tmp_path, "dp_tc200_s40000", "sdn_grounding_ddim50", [i < 90 for i in range(100)])
    a = _run(tmp_path).split("## A.")[1].split("## ")[0]
    assert "Primary A: sdn_full_ddim50 vs sdn_smoothness_ddim50: +10.0 points" in a and "seeds +30/-0 of 300" in a
    assert "Reading: stage 1 adds success to stage 2 at 50 steps." in a
    for other in ("sdn_smoothness_ddim50", "sdn_full_ddim50"):
        assert (f"Secondary, descriptive: sdn_grounding_ddim50 vs {other}: -10.0 points" in a
                and "seeds +0/-10 of 100" in a)
        # Wilson by hand: 90/100 0.8852 -+ 0.0596, 100/100 0.9815 -+ 0.0185
        assert (f"On the 100 seeds both ran: sdn_grounding_ddim50 90/100 (90.0% [82.6, 94.5]), "
                f"{other} 100/100 (100.0% [96.3, 100.0])." in a)


def test_d_states_both_arms_on_the_seeds_both_ran(tmp_path):
    write_arm(tmp_path, "dp_tc200_s41000", "base", [i < 30 or i >= 150 for i in range(200)])  # 30/100 on 0-99
    write_arm(tmp_path, "dp_tc200_s41000", "masked_input", [i < 3 for i in range(100)])
    d = _run(tmp_path).split("## D.")[1]
    # Wilson by hand: 3/100 0.0470 -+ 0.0367, 30/100 0.3073 -+ 0.0891
    assert "On the 100 seeds both ran: masked_input 3/100 (3.0% [1.0, 8.5]), base 30/100 (30.0% [21.9, 39.6])." in d
    assert "masked_input vs base: -27.0 points" in d and "seeds +0/-27 of 100" in d


def test_an_arm_short_of_the_protocols_episodes_is_not_analysed(tmp_path):
    write_arm(tmp_path, "dp_tc200_s41000", "base", [True] * 100)  # 100 of its 200 seeds
    write_arm(tmp_path, "dp_tc200_s41000", "masked_input", [False] * 100)
    d = _run(tmp_path).split("## D.")[1]
    assert "not ready: base incomplete or not merged" in d and "McNemar" not in d


def _run(results: Path) -> str:
    out = results / "report.md"
    assert grounding_report.main(["--results", str(results), "--out", str(out)]) == 0
    return out.read_text()
