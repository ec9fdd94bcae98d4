"""Issue #27's report: the gauge rule of the protocol's section 3 on hand-made curves, and section 5's tests and
readings on hand-built arms, with every interval computed by hand."""

import json
import shutil
from pathlib import Path

import pytest
import shift_report  # scripts/closed_loop/ (tests/conftest.py)
from test_grounding_report import write_arm  # tests/experiments/


@pytest.mark.parametrize(("curve", "level", "rule"), [
    ({0: 18, 1: 12, 2: 7, 3: 2, 4: 0}, 2, 1),   # the mildest in 3-9
    ({0: 18, 1: 9, 2: 3, 3: 5, 4: 1}, 1, 1),    # the mildest, not the nearest to the middle
    ({0: 18, 1: 15, 2: 11, 3: 2, 4: 1}, 3, 2),  # nothing in 3-9: the mildest in 1-2
    ({0: 18, 1: 14, 2: 12, 3: 11, 4: 10}, 4, 3),  # never below 10: level 4
    ({0: 18, 1: 14, 2: 0, 3: 0, 4: 0}, 1.5, 4),   # a jump from 14 to 0: the half level between, still to gauge
    ({0: 18, 1: 0, 2: 0, 3: 0, 4: 0}, 0.5, 4),
])
def test_the_gauge_rule(curve, level, rule):
    choice = shift_report.choose_level(curve)
    assert (choice.level, choice.rule) == (level, rule)


def test_a_jump_from_the_unshifted_scene_leaves_the_fallback_to_a_deviation():
    note = shift_report.choose_level({0: 18, 1: 0, 2: 0, 3: 0, 4: 0}).note
    assert "gauge level 0.5" in note and "no level: a deviation decides" in note
    assert "otherwise level 1" in shift_report.choose_level({0: 18, 1: 14, 2: 0, 3: 0, 4: 0}).note


def write_run(results: Path, folder: str, arm: str, successes: list[bool], argv: list[str] | None = None) -> None:
    write_arm(results, folder, arm, successes)
    meta = {"argv": ["lerobot-eval", "--seed=60000", *(argv or [])]}
    (results / folder / arm / "run_meta.json").write_text(json.dumps(meta))


def first(k: int, n: int) -> list[bool]:
    return [i < k for i in range(n)]


def write_gauge(results: Path, shift: str, curve: dict[int, int]) -> None:
    for level, wins in curve.items():
        write_run(results, "dp_tc200_shift_gauge_s5000", f"{shift}_{level}", first(wins, 100))


def write_all(results: Path, table_level: int = 3) -> None:
    write_run(results, "dp_tc200_s10000", "base", first(56, 300))          # 18.7%
    write_run(results, "dp_tc200_s10000", "sdn_full", first(227, 300))     # 75.7%: +57.0, every change a win
    write_run(results, "dp_tc200_s10000", "sdn_smoothness", first(100, 100))  # ties full on its 100 seeds
    write_run(results, "dp_tc200/tune", "rule_020000/base", first(18, 100))
    write_gauge(results, "light_shift", {1: 12, 2: 7, 3: 2, 4: 0})  # rule 1: level 2
    write_gauge(results, "table_shift", {1: 15, 2: 11, 3: 2, 4: 1})  # rule 2: level 3
    light = "dp_tc200_shift_light_shift_s60000"
    for arm, wins in (("base", 20), ("sdn_full", 80), ("sdn_smoothness", 40)):
        write_run(results, light, arm, first(wins, 200), ["--env.light_shift=2"])
    table = "dp_tc200_shift_table_shift_s60000"
    for arm, wins in (("base", 20), ("sdn_full", 130), ("sdn_smoothness", 130)):
        write_run(results, table, arm, first(wins, 200), [f"--env.table_shift={table_level}"])


def test_the_gauge_chooses_and_the_tests_read_as_fixed(tmp_path):
    write_all(tmp_path)
    text = shift_report.report(tmp_path)
    assert "| 0 (unshifted) | 18/100 (18.0% [11.7, 26.7]) |" in text
    assert "Chosen by rule 1 (the mildest level with 3-9 of 100): light_shift=2." in text
    assert "Against the unshifted run on the same seeds: light_shift=2 vs unshifted: -11.0 points" in text
    assert "Chosen by rule 2 (the mildest level with 1-2 of 100): table_shift=3." in text
    # light: full wins 60 of 200 over base, exact McNemar 2 / 2^60; table: 110 wins, 2 / 2^110, so Holm doubles
    # table's and keeps light's
    assert f"seeds +60/-0 of 200, exact McNemar p = {2 / 2**60:.3g} (Holm over both shifts: p = {2 / 2**60:.3g})" in text
    # per-seed SEs by hand (sample sd of 0/1 differences over sqrt(n)): unshifted 0.57 +- 0.028631, light 0.30 +-
    # 0.032485: -0.27 +- 1.96 * 0.043301 = -0.27 +- 0.0849; table 0.55 +- 0.035266: -0.02 +- 0.0890
    assert ("SDN's gain under light_shift minus its unshifted +57.0 (dp_tc200_s10000): -27.0 points [-35.5, -18.5]. "
            "Reading: SDN's gain shrinks under light_shift.") in text
    assert "minus its unshifted +57.0 (dp_tc200_s10000): -2.0 points [-10.9, +6.9]. Reading: SDN's gain holds" in text
    # stage 1: full beats smoothness by 40 seeds under light (2 / 2^40, Holm 4 / 2^40), ties under table and unshifted
    assert f"+40/-0 of 200, exact McNemar p = {2 / 2**40:.3g} (Holm over both shifts: p = {4 / 2**40:.3g})" in text
    assert "Reading: stage 1 matters more under light_shift" in text
    assert "Reading: no stage-1 contribution detected under table_shift." in text
    assert "Retention of base: 10.0% under light_shift over 18.7% unshifted = 0.54." in text
    assert "sdn_full light vs sdn_full table: -25.0 points" in text and "seeds +0/-50 of 200" in text


def test_a_gain_whose_interval_holds_zero_without_a_rejection_vanishes(tmp_path):
    write_all(tmp_path)
    table = "dp_tc200_shift_table_shift_s60000"
    for arm in ("sdn_full", "sdn_smoothness"):
        shutil.rmtree(tmp_path / table / arm)
        write_run(tmp_path, table, arm, [i < 18 or i == 199 for i in range(200)], ["--env.table_shift=3"])
    assert "Reading: SDN's gain vanishes under table_shift." in shift_report.report(tmp_path)


def test_an_arm_run_at_another_level_than_the_gauge_chose_is_refused(tmp_path):
    write_all(tmp_path, table_level=4)
    with pytest.raises(SystemExit, match=r"base ran at 4, sdn_full ran at 4, sdn_smoothness ran at 4 but the gauge "
                                         r"chose table_shift=3; re-run those arms at the chosen level"):
        shift_report.report(tmp_path)


def test_nothing_is_read_before_the_gauge_and_all_arms_are_complete(tmp_path):
    write_all(tmp_path)
    (tmp_path / "dp_tc200_shift_gauge_s5000/table_shift_4/eval_info.json").unlink()
    (tmp_path / "dp_tc200_shift_light_shift_s60000/sdn_smoothness/eval_info.json").unlink()
    text = shift_report.report(tmp_path)
    assert "## Gauge: table_shift\n\nnot ready: table_shift_4 incomplete or not merged" in text
    assert "## Comparison: table_shift\n\nnot ready: the gauge has not chosen a level" in text
    assert "## Comparison: light_shift\n\nnot ready: sdn_smoothness incomplete or not merged" in text
    assert "## Tests" not in text and "McNemar" not in text.split("## Comparison: light_shift")[1]
