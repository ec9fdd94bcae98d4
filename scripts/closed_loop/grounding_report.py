#!/usr/bin/env python
"""Issue #23's pre-registered tests (docs/closed_loop_protocol_grounding.md, section 4), once a question's arms
are complete: the paired tables and the reading the protocol fixed in advance.

    python scripts/closed_loop/grounding_report.py [--results docs/closed_loop_results] [--out REPORT.md]

Each arm is the merged folder ``dp_tc200_s40000/<arm>`` or ``dp_tc200_s41000/<arm>`` (``run.py merge`` of its
parts). A question whose arms are not all there with the protocol's number of episodes is listed as not ready
and not analysed (the protocol's stopping rule): nothing of it is printed.
"""

from __future__ import annotations

import sys
from pathlib import Path

from lerobot_sdn.reporting.paired import success_pairs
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

ARMS = {  # arm -> (results folder, episodes), the protocol's section 3
    "sdn_full_ddim50": ("dp_tc200_s40000", 300),
    "sdn_smoothness_ddim50": ("dp_tc200_s40000", 300),
    "sdn_grounding_ddim50": ("dp_tc200_s40000", 100),
    "base": ("dp_tc200_s41000", 200),
    "sdn_grounding": ("dp_tc200_s41000", 200),
    "sdn_grounding_sham": ("dp_tc200_s41000", 200),
    "sdn_grounding_state": ("dp_tc200_s41000", 200),
    "density": ("dp_tc200_s41000", 200),
    "masked_input": ("dp_tc200_s41000", 100),
}

QUESTIONS = {  # question -> (its arms, the reference of its table)
    "A. Does stage 1 add success to stage 2 at 50 DDIM steps?":
        (["sdn_full_ddim50", "sdn_smoothness_ddim50", "sdn_grounding_ddim50"], "sdn_smoothness_ddim50"),
    "B. Is what stage 1 needs at 10 steps the object, or any hidden region?":
        (["sdn_grounding", "sdn_grounding_sham", "base"], "sdn_grounding"),
    "C. Does stage 1 at 10 steps need object information at all?":
        (["sdn_grounding", "sdn_grounding_state", "density", "base"], "sdn_grounding"),
    "Every 10-step arm paired with the policy alone":
        (["base", "sdn_grounding", "sdn_grounding_sham", "sdn_grounding_state", "density"], "base"),
    "D. Does the policy look at the cube? (descriptive, seeds 41000-41099)": (["base", "masked_input"], "base"),
}


def complete_arm(results: Path, arm: str) -> Run | None:
    folder, episodes = ARMS[arm]
    return complete_run(results / folder / arm, episodes, arm)


def reading(question: str, runs: dict[str, Run]) -> list[str]:
    """The protocol's tests of ``question`` and the reading it fixed for their outcome."""
    if question.startswith("A."):
        full, smooth = runs["sdn_full_ddim50"], runs["sdn_smoothness_ddim50"]
        grounding = runs["sdn_grounding_ddim50"]
        verdict = ("stage 1 adds success to stage 2 at 50 steps" if above(full, smooth) else
                   "stage 2 beats both stages at 50 steps" if above(smooth, full) else
                   "no difference detected at this sample size (the interval says how large one could be)")
        return [f"Primary A: {success_line(full, smooth)}. Reading: {verdict}.",
                # the protocol's secondary: stage 1 alone against both, on the 100 seeds it ran (descriptive)
                *(f"Secondary, descriptive: {success_line(grounding, other)}. "
                  f"{common_seed_success(grounding, other)}." for other in (smooth, full))]
    if question.startswith("B."):
        real, sham, base = runs["sdn_grounding"], runs["sdn_grounding_sham"], runs["base"]
        if above(real, sham):
            verdict = "the object matters for stage 1 (the cube's mask beats the sham)"
        elif above(sham, base):
            verdict = "stage 1's gain at 10 steps is not object grounding (the sham does it too, above base)"
        else:
            verdict = "inconclusive at this sample size"
        return [f"Primary B: {success_line(real, sham)}.", f"Sham vs base: {success_line(sham, base)}.",
                f"Reading: {verdict}."]
    if question.startswith("C."):
        real, base = runs["sdn_grounding"], runs["base"]
        controls = [runs["sdn_grounding_state"], runs["density"]]
        versus_real = [success_pairs(control, real) for control in controls]
        adjusted = holm([pairs.p_value for pairs in versus_real])
        lines = []
        for control, pairs, p in zip(controls, versus_real, adjusted, strict=True):
            lines.append(f"{success_line(control, real, p)}; vs base: {success_line(control, base)}.")
            below = pairs.lost > pairs.won and p < ALPHA
            if not below and above(control, base):
                lines.append(f"Reading for {control.label}: stage 1's gain is reproducible without object information.")
            if above(control, real, p):
                lines.append(f"Reading for {control.label}: object information does not help stage 1 here.")
        return lines
    if question.startswith("D."):
        masked, base = runs["masked_input"], runs["base"]
        return [f"{common_seed_success(masked, base)}.", f"{success_line(masked, base)}."]
    return []


def report(results: Path) -> str:
    """Every question's tables and readings, or what it still waits for."""
    sections = []
    for question, (arms, reference) in QUESTIONS.items():
        runs = {arm: complete_arm(results, arm) for arm in arms}
        missing = [arm for arm, run in runs.items() if run is None]
        if missing:
            sections.append(f"## {question}\n\nnot ready: {', '.join(missing)} incomplete or not merged\n")
            continue
        ordered = [runs[arm] for arm in arms]
        body = [paired_report(ordered, runs[reference]), "", *reading(question, runs)]
        sections.append(f"## {question}\n\n" + "\n".join(body) + "\n")
    return "\n".join(sections)


def main(argv: list[str] | None = None) -> int:
    return report_main(report, __doc__, argv)


if __name__ == "__main__":
    sys.exit(main())
