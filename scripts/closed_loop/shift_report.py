#!/usr/bin/env python
"""Issue #27's pre-registered analysis (docs/closed_loop_protocol_shifts.md): the gauge's level per shift by the
rule of section 3, then each shift's tests and the readings section 5 fixed in advance.

    python scripts/closed_loop/shift_report.py [--results docs/closed_loop_results] [--out REPORT.md]

The gauge is ``dp_tc200_shift_gauge_s5000/<shift>_<level>`` (``base`` on the tuning seeds 5000-5099) next to the
unshifted ``dp_tc200/tune/rule_020000/base`` on the same seeds; the comparison is
``dp_tc200_shift_<shift>_s60000/<arm>`` (``base``, ``sdn_full``, ``sdn_smoothness`` on 60000-60199), read against the
unshifted main result ``dp_tc200_s10000/<arm>``. A gauge waits for all four levels, a shift's comparison for all
three arms with the protocol's number of episodes, run at the level its gauge chose; nothing of an incomplete
piece is printed but what it waits for.
"""

from __future__ import annotations

import math
import sys
from dataclasses import dataclass, replace
from pathlib import Path

from lerobot_sdn.evaluation.parts import run_flag
from lerobot_sdn.reporting.paired import paired_values, success_pairs
from lerobot_sdn.reporting.protocol import (
    ALPHA,
    above,
    complete_run,
    holm,
    report_main,
    success_line,
    success_rate,
)
from lerobot_sdn.reporting.runs import Run
from lerobot_sdn.reporting.statistics import paired_difference
from lerobot_sdn.reporting.tables import paired_report

SHIFTS = ("light_shift", "table_shift")
LEVELS = (1, 2, 3, 4)
GAUGE_EPISODES = 100
BAND = (3, 9)
"""Base successes out of 100 that rule 1 takes as "clearly lowered but not zero"."""
NEAR_ZERO = (1, 2)
"""Rule 2's fallback band."""
ARMS = ("base", "sdn_full", "sdn_smoothness")
EPISODES = 200
MAIN = "dp_tc200_s10000"
"""The unshifted main result: base and sdn_full on 300 seeds, sdn_smoothness on 100 of them."""
Z = 1.96


@dataclass(frozen=True)
class LevelChoice:
    """The gauge rule's outcome for one shift.

    Attributes:
        level: the level chosen, or under rule 4 the half level still to gauge.
        rule: the rule of the protocol's section 3 that decided (1-4).
        note: what the choice means, in words.
    """

    level: float
    rule: int
    note: str


def choose_level(successes: dict[int, int]) -> LevelChoice:
    """The protocol's section-3 rule on ``successes`` (level -> base successes of 100: level 0, the unshifted
    scene, and every level 1-4)."""
    for low, high, rule in ((*BAND, 1), (*NEAR_ZERO, 2)):
        qualifying = [level for level in LEVELS if low <= successes[level] <= high]
        if qualifying:
            return LevelChoice(min(qualifying), rule, f"the mildest level with {low}-{high} of 100")
    if all(successes[level] >= 10 for level in LEVELS):
        return LevelChoice(4, 3, "every level leaves at least 10 of 100: level 4, the shift did not reach the band")
    # every level is now either >= 10 or 0: the curve jumps to zero with no level in between
    first_zero = min(level for level in LEVELS if successes[level] == 0)
    milder = first_zero - 1
    fallback = (f"level {milder}" if milder else "level 0, the unshifted scene, so no level: a deviation decides")
    return LevelChoice(first_zero - 0.5, 4, f"the curve jumps from {successes[milder]} of 100 (level {milder}) to 0 "
                                            f"(level {first_zero}): gauge level {first_zero - 0.5} on the same "
                                            f"seeds; it is chosen when rules 1-2 take it, otherwise {fallback}")


def successes(run: Run) -> int:
    return sum(task.n_successes for task in run.tasks)


def episodes(run: Run) -> int:
    return sum(task.n_episodes for task in run.tasks)


def gauge(results: Path, shift: str) -> tuple[list[str], float | None]:
    """The gauge's lines for ``shift`` and the level it chose (``None`` while it waits or under rule 4)."""
    unshifted = complete_run(results / "dp_tc200/tune/rule_020000/base", GAUGE_EPISODES, "unshifted")
    runs = {level: complete_run(results / f"dp_tc200_shift_gauge_s5000/{shift}_{level}", GAUGE_EPISODES,
                                f"{shift}={level}") for level in LEVELS}
    missing = [f"{shift}_{level}" for level, run in runs.items() if run is None]
    if unshifted is None:
        missing.insert(0, "dp_tc200/tune/rule_020000/base")
    if missing:
        return [f"not ready: {', '.join(missing)} incomplete or not merged"], None
    lines = ["| level | base on seeds 5000-5099 |", "| --- | --- |"]
    lines += [f"| {name} | {success_rate(successes(run), GAUGE_EPISODES)} |"
              for name, run in (("0 (unshifted)", unshifted), *runs.items())]
    choice = choose_level({0: successes(unshifted)} | {level: successes(run) for level, run in runs.items()})
    lines += ["", f"Chosen by rule {choice.rule} ({choice.note}): {shift}={choice.level:g}."]
    if choice.rule == 4:
        return lines, None
    chosen = runs[int(choice.level)]
    lines.append(f"Against the unshifted run on the same seeds: {success_line(chosen, unshifted)}.")
    return lines, choice.level


@dataclass(frozen=True)
class Gain:
    """A paired success difference (shares) with its standard error."""

    mean: float
    se: float

    @classmethod
    def of(cls, arm: Run, reference: Run) -> Gain:
        mean, low, high = paired_difference(*paired_values(arm, reference, "success"))
        return cls(mean, (high - low) / (2 * Z))


def gain_reading(primary_p: float, gain: Gain, unshifted: Gain) -> tuple[str, str]:
    """The difference of SDN's gain under the shift and unshifted (independent seeds) and section 5's reading."""
    delta, half = gain.mean - unshifted.mean, Z * math.hypot(gain.se, unshifted.se)
    interval = f"{100 * delta:+.1f} points [{100 * (delta - half):+.1f}, {100 * (delta + half):+.1f}]"
    if primary_p >= ALPHA and abs(gain.mean) <= Z * gain.se:
        verdict = "vanishes"
    elif delta - half > 0:
        verdict = "grows"
    elif delta + half < 0:
        verdict = "shrinks"
    elif primary_p < ALPHA:
        verdict = "holds"
    else:
        verdict = "is inconclusive at this sample size"
    return interval, verdict


def comparison(results: Path, shift: str, level: float | None) -> tuple[list[str], dict[str, Run] | None]:
    """The comparison's tables and descriptive lines for ``shift`` (its tests are read with both shifts')."""
    folder = results / f"dp_tc200_shift_{shift}_s60000"
    runs = {arm: complete_run(folder / arm, EPISODES, arm) for arm in ARMS}
    missing = [arm for arm, run in runs.items() if run is None]
    if missing or level is None:
        waits = ", ".join(missing) + (" incomplete or not merged" if missing else "")
        return [f"not ready: {waits or 'the gauge has not chosen a level'}"], None
    ran_at = {arm: run_flag(run.folder, f"--env.{shift}") for arm, run in runs.items()}
    wrong = [f"{arm} ran at {value}" for arm, value in ran_at.items() if float(value) != level]
    if wrong:
        raise SystemExit(f"{folder}: {', '.join(wrong)} but the gauge chose {shift}={level:g}; "
                         "re-run those arms at the chosen level")
    base = runs["base"]
    return [paired_report(list(runs.values()), base), "",
            f"{success_line(runs['sdn_smoothness'], base)} (stage 2 alone vs the policy alone, descriptive)."], runs


def shift_tests(shift: str, runs: dict[str, Run], main: dict[str, Run], primary_p: tuple[float, float],
                secondary_p: tuple[float, float]) -> list[str]:
    """Section 5's tests of one shift (``*_p``: its own p and the Holm-adjusted one over both shifts)."""
    base, full, smooth = runs["base"], runs["sdn_full"], runs["sdn_smoothness"]
    unshifted_gain = Gain.of(main["sdn_full"], main["base"])
    interval, verdict = gain_reading(primary_p[0], Gain.of(full, base), unshifted_gain)
    lines = [
        f"Primary A ({shift}): {success_line(full, base)} (Holm over both shifts: p = {primary_p[1]:.3g}).",
        (f"SDN's gain under {shift} minus its unshifted {100 * unshifted_gain.mean:+.1f} ({MAIN}): {interval}. "
         f"Reading: SDN's gain {verdict} under {shift}."),
        f"Secondary B ({shift}): {success_line(full, smooth)} (Holm over both shifts: p = {secondary_p[1]:.3g}).",
    ]
    unshifted_stage_1 = above(main["sdn_full"], main["sdn_smoothness"])
    if above(full, smooth) and not unshifted_stage_1:
        lines.append(f"Reading: stage 1 matters more under {shift} (full ahead of smoothness there, not unshifted).")
    elif above(full, smooth):
        lines.append(f"Reading: stage 1 adds success under {shift}, as it did unshifted.")
    elif above(smooth, full):
        lines.append(f"Reading: stage 2 alone beats both stages under {shift}.")
    else:
        lines.append(f"Reading: no stage-1 contribution detected under {shift}.")
    for arm in ARMS:
        shifted, unshifted = (successes(run) / episodes(run) for run in (runs[arm], main[arm]))
        lines.append(f"Retention of {arm}: {100 * shifted:.1f}% under {shift} over {100 * unshifted:.1f}% unshifted "
                     f"= {shifted / unshifted:.2f}.")
    return lines


def report(results: Path) -> str:
    main = {arm: complete_run(results / MAIN / arm, 100 if arm == "sdn_smoothness" else 300, arm) for arm in ARMS}
    if any(run is None for run in main.values()):
        return f"not ready: the unshifted main result {MAIN} is missing\n"
    sections, compared = [], {}
    for shift in SHIFTS:
        gauge_lines, level = gauge(results, shift)
        arm_lines, runs = comparison(results, shift, level)
        sections += [f"## Gauge: {shift}", "", *gauge_lines, "", f"## Comparison: {shift}", "", *arm_lines, ""]
        if runs is not None:
            compared[shift] = runs
    if len(compared) < len(SHIFTS):
        return "\n".join(sections)  # each shift's tests are Holm-adjusted over both: they wait for both
    own = {shift: [success_pairs(runs["sdn_full"], runs[reference]).p_value for reference in ("base", "sdn_smoothness")]
           for shift, runs in compared.items()}
    primary, secondary = (holm([p[test] for p in own.values()]) for test in (0, 1))
    sections += ["## Tests", ""]
    for i, (shift, runs) in enumerate(compared.items()):
        sections += [*shift_tests(shift, runs, main, (own[shift][0], primary[i]), (own[shift][1], secondary[i])), ""]
    light, table = (compared[shift] for shift in SHIFTS)
    sections += ["## Lighting vs table, paired on the same seeds (descriptive)", ""]
    for arm in ARMS:
        lit, tabled = replace(light[arm], label=f"{arm} light"), replace(table[arm], label=f"{arm} table")
        sections.append(f"{arm}: {success_line(lit, tabled)}.")
    return "\n".join(sections) + "\n"


def main(argv: list[str] | None = None) -> int:
    return report_main(report, __doc__, argv)


if __name__ == "__main__":
    sys.exit(main())
