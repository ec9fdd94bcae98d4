"""Issue #23's contaminated-demonstrations report: the two primaries Holm-adjusted together and read as the
protocol fixed, on hand-built arms and mode summaries; nothing analysed while a piece is missing."""

import json
import shutil
from pathlib import Path

import contaminated_report  # scripts/closed_loop/ (tests/conftest.py)
from test_grounding_report import write_arm  # tests/experiments/

FOLDER = "dp_tcd200_wrong30_s70000"


def write_modes(results: Path, arm: str, shift: float, low: float, high: float, p: float) -> None:
    near = {"target": 0.6, "other_cube": 0.3, "neither": 0.1}
    summary = {"episodes": 200, "share_all_episodes": 0.6, "share_picked_episodes": 0.6 + shift,
               "picked_minus_all": shift, "picked_minus_all_ci95": [low, high], "picked_minus_all_p": p,
               "near": {"all": near, "picked": near}}
    (results / FOLDER / arm / "cube_modes.json").write_text(json.dumps(summary))


def write_all(results: Path, grounding_p: float) -> None:
    n = 200
    write_arm(results, FOLDER, "base", [i < 40 for i in range(n)], [40 <= i < 100 for i in range(n)])
    # sdn_full wins 20 seeds over sdn_smoothness and loses none: exact McNemar p = 2 / 2**20
    write_arm(results, FOLDER, "sdn_full", [i < 100 for i in range(n)], [100 <= i < 120 for i in range(n)])
    write_arm(results, FOLDER, "sdn_smoothness", [i < 80 for i in range(n)], [80 <= i < 130 for i in range(n)])
    write_arm(results, FOLDER, "sdn_grounding", [i < 90 for i in range(n)], [90 <= i < 110 for i in range(n)])
    write_arm(results, FOLDER, "masked_input", [i < 10 for i in range(100)], [False] * 100)
    write_modes(results, "sdn_grounding", 0.12, 0.08, 0.16, grounding_p)
    write_modes(results, "sdn_full", 0.10, 0.05, 0.15, 0.001)
    write_modes(results, "sdn_smoothness", 0.01, -0.03, 0.05, 0.6)


def test_primaries_are_holm_adjusted_together_and_read_as_fixed(tmp_path):
    write_all(tmp_path, grounding_p=0.03)
    text = run_report(tmp_path)
    primary_1, primary_2 = text.split("\n")[2:4]
    # Holm over (0.03, 2/2^20): the smaller doubled, the larger kept (0.03)
    assert primary_1 == ("Primary 1: sdn_grounding: target share 0.720 among the picks vs 0.600 among all candidates, "
                         "shift +0.120 [+0.080, +0.160] over 200 episodes, t-test p = 0.03, Holm-adjusted p = 0.03. "
                         "Reading: stage 1 picks the target's mode more often than the candidates offer it.")
    assert primary_2.startswith("Primary 2: sdn_full vs sdn_smoothness: +10.0 points")
    assert f"seeds +20/-0 of 200, exact McNemar p = {2 / 2**20:.3g}, Holm-adjusted p = {4 / 2**20:.3g}" in primary_2
    assert primary_2.endswith("Reading: stage 1 adds success to stage 2.")
    assert "| sdn_smoothness | 0.600 / 0.300 / 0.100 | 0.600 / 0.300 / 0.100 |" in text
    # wrong objects: base on seeds 40-99, sdn_full on 100-119 (Wilson by hand: 0.1075 -+ 0.0419); they never share
    # a seed, so sdn_full has 20 extra and base 60
    assert "base: wrong object 60/200, 30.0% [24.1, 36.7]" in text
    assert "sdn_full: wrong object 20/200, 10.0% [6.6, 14.9]; vs base +20/-60 of 200 seeds" in text
    assert "masked_input vs base: -30.0 points" in text
    # the 100-seed diagnostic next to base on its own 100 seeds, where base has 40 (Wilson by hand: 0.1148 -+ 0.0596,
    # 0.4037 -+ 0.0943), not base's 40/200 over all its seeds
    assert ("On the 100 seeds both ran: masked_input 10/100 (10.0% [5.5, 17.4]), base 40/100 (40.0% [30.9, 49.8])."
            in text)


def test_a_shift_interval_across_zero_reads_no_shift(tmp_path):
    write_all(tmp_path, grounding_p=0.03)
    write_modes(tmp_path, "sdn_grounding", 0.01, -0.02, 0.04, 0.5)
    assert ("Reading: no shift of the picks towards either cube is detected at the family-wise level."
            in contaminated_report.report(tmp_path))


def test_a_shift_significant_alone_but_not_after_holm_reads_no_shift(tmp_path):
    write_all(tmp_path, grounding_p=0.03)
    # the success primary made null: sdn_smoothness as sdn_full, so McNemar p = 1 and Holm doubles 0.03 to 0.06
    shutil.rmtree(tmp_path / FOLDER / "sdn_smoothness")
    write_arm(tmp_path, FOLDER, "sdn_smoothness", [i < 100 for i in range(200)], [100 <= i < 120 for i in range(200)])
    write_modes(tmp_path, "sdn_smoothness", 0.01, -0.03, 0.05, 0.6)
    primary_1 = contaminated_report.report(tmp_path).split("\n")[2]
    assert "shift +0.120 [+0.080, +0.160] over 200 episodes, t-test p = 0.03, Holm-adjusted p = 0.06." in primary_1
    assert primary_1.endswith("Reading: no shift of the picks towards either cube is detected at the family-wise level.")


def test_nothing_is_analysed_while_an_arm_or_a_mode_summary_is_missing(tmp_path):
    write_all(tmp_path, grounding_p=0.03)
    (tmp_path / FOLDER / "sdn_full" / "cube_modes.json").unlink()
    assert contaminated_report.report(tmp_path) == "not ready: sdn_full/cube_modes.json incomplete or not merged\n"
    write_arm(tmp_path, "other", "x", [True])  # unrelated folder: ignored
    short = tmp_path / "short"
    write_all(short, grounding_p=0.03)
    write_arm(short, FOLDER, "base_short", [True] * 10)
    (short / FOLDER / "base").rename(short / FOLDER / "base_full")
    (short / FOLDER / "base_short").rename(short / FOLDER / "base")  # 10 of the protocol's 200 episodes
    assert contaminated_report.report(short).startswith("not ready: base incomplete")


def run_report(results: Path) -> str:
    """The script's command line, as the docs run it."""
    out = results / "report.md"
    assert contaminated_report.main(["--results", str(results), "--out", str(out)]) == 0
    return out.read_text()


def set_jerk(results: Path, folder: str, arm: str, jerks: list[float]) -> None:
    info_file = results / folder / arm / "eval_info.json"
    info = json.loads(info_file.read_text())
    for row, jerk in zip(info["per_task"][0]["metrics"]["sdn_metrics"]["per_episode"], jerks, strict=True):
        row["jerk_rms"] = jerk
    info_file.write_text(json.dumps(info))


def test_the_exploratory_input_sensitivity_pairs_seeds_and_adds_dp_tc200_when_its_arms_are_there(tmp_path):
    write_all(tmp_path, grounding_p=0.03)
    # hiding the target moves seed i's JerkRMS by 0.001 * i: |differences| 0, 0.001, ..., 0.099, median 0.0495
    set_jerk(tmp_path, FOLDER, "masked_input", [0.1 + 0.001 * i for i in range(100)])
    text = contaminated_report.report(tmp_path)
    assert text.endswith("dp_tcd200_wrong30: per-seed |JerkRMS with the target hidden - without|, median 0.04950, "
                         "largest 0.0990, over 100 seeds (mean JerkRMS without: 0.100)\n")
    assert "dp_tc200 (question D)" not in text
    write_arm(tmp_path, "dp_tc200_s41000", "base", [False] * 200)
    write_arm(tmp_path, "dp_tc200_s41000", "masked_input", [False] * 100)  # the same JerkRMS on every seed
    set_jerk(tmp_path, "dp_tc200_s41000", "base", [0.3] * 200)
    assert contaminated_report.report(tmp_path).endswith(
        "dp_tc200 (question D): per-seed |JerkRMS with the target hidden - without|, median 0.20000, largest 0.2000, "
        "over 100 seeds (mean JerkRMS without: 0.300)\n")
