#!/usr/bin/env python
"""Issue #23's contaminated-demonstrations tests (docs/closed_loop_protocol_contaminated.md, section 7), once every
arm is complete: the two primaries with Holm's adjustment and the readings fixed in advance, then the secondary
tables.

    python scripts/closed_loop/contaminated_report.py [--results docs/closed_loop_results] [--out REPORT.md]

Each arm is the merged folder ``dp_tcd200_wrong30_s70000/<arm>`` (``run.py merge`` of its parts); the SDN arms also
hold their ``cube_modes.json`` (``run.py modes``). While an arm or a mode summary is missing, or an arm has another
number of episodes than the protocol's, the report says what is not ready and analyses nothing (the stopping
rule).
"""

from __future__ import annotations

import json
import statistics
import sys
from pathlib import Path

from lerobot_sdn.reporting.paired import paired_values, success_pairs
from lerobot_sdn.reporting.protocol import (
    ALPHA,
    above,
    common_seed_success,
    complete_run,
    holm,
    report_main,
    success_line,
)
from lerobot_sdn.reporting.runs import Run
from lerobot_sdn.reporting.tables import paired_report

FOLDER = "dp_tcd200_wrong30_s70000"
ARMS = {"base": 200, "sdn_full": 200, "sdn_grounding": 200, "sdn_smoothness": 200, "masked_input": 100}
"""Arm -> episodes (the protocol's section 5)."""

MODED_ARMS = ("sdn_grounding", "sdn_full", "sdn_smoothness")
MODES_FILE = "cube_modes.json"
DP_TC200_DIAGNOSTIC = "dp_tc200_s41000"
"""dp_tc200's own ``base`` (200 seeds) and ``masked_input`` (100) of issue #23's question D: the same measure on a
policy that does look at its cube."""


def shift_line(arm: str, modes: dict) -> str:
    low, high = modes["picked_minus_all_ci95"]
    return (f"{arm}: target share {modes['share_picked_episodes']:.3f} among the picks vs "
            f"{modes['share_all_episodes']:.3f} among all candidates, shift {modes['picked_minus_all']:+.3f} "
            f"[{low:+.3f}, {high:+.3f}] over {modes['episodes']} episodes, t-test p = {modes['picked_minus_all_p']:.3g}")


def primaries(runs: dict[str, Run], modes: dict[str, dict]) -> list[str]:
    """The two primary tests, Holm-adjusted together, with the readings the protocol fixed."""
    shift, full, smooth = modes["sdn_grounding"], runs["sdn_full"], runs["sdn_smoothness"]
    p_shift, p_success = holm([shift["picked_minus_all_p"], success_pairs(full, smooth).p_value])
    low, high = shift["picked_minus_all_ci95"]
    # the protocol reads the interval, at the family-wise level of the two primaries: an unadjusted interval that
    # excludes 0 with a Holm-adjusted p above ALPHA is no detected shift
    if p_shift < ALPHA and low > 0:
        verdict = "stage 1 picks the target's mode more often than the candidates offer it"
    elif p_shift < ALPHA and high < 0:
        verdict = "stage 1 picks the target's mode less often than the candidates offer it"
    else:
        verdict = "no shift of the picks towards either cube is detected at the family-wise level"
    if above(full, smooth, p_success):
        added = "stage 1 adds success to stage 2"
    elif above(smooth, full, p_success):
        added = "stage 2 alone succeeds more than both stages"
    else:
        added = "no difference in success detected at this sample size (the interval says how large one could be)"
    return [f"Primary 1: {shift_line('sdn_grounding', shift)}, Holm-adjusted p = {p_shift:.3g}. Reading: {verdict}.",
            f"Primary 2: {success_line(full, smooth, p_success)}. Reading: {added}."]


def wrong_object_lines(runs: dict[str, Run]) -> list[str]:
    lines = []
    for arm, run in runs.items():
        rates = run.overall  # the merge's aggregate: n_wrong_object, pc_wrong_object and its Wilson interval
        low, high = rates["pc_wrong_object_ci95"]
        line = (f"{arm}: wrong object {rates['n_wrong_object']}/{rates['n_episodes']}, {rates['pc_wrong_object']:.1f}% "
                f"[{low:.1f}, {high:.1f}]")
        if arm != "base":
            pairs = success_pairs(run, runs["base"], outcome="wrong_object")
            line += f"; vs base +{pairs.won}/-{pairs.lost} of {pairs.pairs} seeds, exact McNemar p = {pairs.p_value:.3g}"
        lines.append(line)
    return lines


def near_table(modes: dict[str, dict]) -> list[str]:
    rows = ["| arm | candidates near target / other cube / neither | picks near target / other cube / neither |",
            "|---|---|---|"]
    for arm, summary in modes.items():
        cells = [" / ".join(f"{summary['near'][who][k]:.3f}" for k in ("target", "other_cube", "neither"))
                 for who in ("all", "picked")]
        rows.append(f"| {arm} | {cells[0]} | {cells[1]} |")
    return rows


def input_sensitivity(policy: str, masked: Run, base: Run) -> str:
    """Exploratory, added after the runs: how far hiding the target moves the policy's own run. Both arms draw
    the same noises on the same seed, so a policy that ignores the hidden pixels repeats its run."""
    hidden, shown = paired_values(masked, base, "jerk_rms")
    moved = [abs(a - b) for a, b in zip(hidden, shown, strict=True)]
    return (f"{policy}: per-seed |JerkRMS with the target hidden - without|, median {statistics.median(moved):.5f}, "
            f"largest {max(moved):.4f}, over {len(moved)} seeds (mean JerkRMS without: {statistics.fmean(shown):.3f})")


def report(results: Path) -> str:
    folder = results / FOLDER
    runs = {arm: complete_run(folder / arm, episodes, arm) for arm, episodes in ARMS.items()}
    modes = {arm: json.loads((folder / arm / MODES_FILE).read_text()) for arm in MODED_ARMS
             if (folder / arm / MODES_FILE).is_file()}
    missing = [arm for arm, run in runs.items() if run is None]
    missing += [f"{arm}/{MODES_FILE}" for arm in MODED_ARMS if arm not in modes]
    if missing:
        return f"not ready: {', '.join(missing)} incomplete or not merged\n"
    base = runs["base"]
    compared = [run for arm, run in runs.items() if arm != "masked_input"]
    sections = [
        "## Primary tests (Holm-adjusted together)", "", *primaries(runs, modes), "",
        "## Where the candidates aim (secondary)", "", *(shift_line(arm, modes[arm]) for arm in MODED_ARMS[1:]), "",
        *near_table(modes), "",
        "## Every arm paired with the policy alone", "", paired_report(compared, base), "",
        "## Wrong object", "", *wrong_object_lines({arm: runs[arm] for arm in ARMS if arm != "masked_input"}), "",
        "## Does the policy look at the target cube? (seeds 70000-70099)", "",
        paired_report([base, runs["masked_input"]], base), "", common_seed_success(runs["masked_input"], base) + ".",
        success_line(runs["masked_input"], base) + ".", "",
        "## Exploratory, not pre-registered: does hiding the target move the policy at all?", "",
        input_sensitivity("dp_tcd200_wrong30", runs["masked_input"], base),
    ]
    dp_tc200 = [complete_run(results / DP_TC200_DIAGNOSTIC / arm, episodes, arm)
                for arm, episodes in (("masked_input", 100), ("base", 200))]
    if None not in dp_tc200:
        sections.append(input_sensitivity("dp_tc200 (question D)", *dp_tc200))
    return "\n".join(sections) + "\n"


def main(argv: list[str] | None = None) -> int:
    return report_main(report, __doc__, argv)


if __name__ == "__main__":
    sys.exit(main())
