"""SDN's per-step diagnostics beside a recorded dataset: ``<dataset root>/sdn/steps.jsonl``.

One JSON line per replanning step, written while the episode runs. The dataset itself stays exactly what
lerobot records (the executed actions); this file says, for each chunk the robot executed, which of the N
candidates SDN chose and why. Steps are tied to the dataset by episode and frame index.
"""

from __future__ import annotations

import json
from dataclasses import asdict, dataclass
from pathlib import Path

from lerobot_sdn.core.step import SDNStep, StepRecord

STEPS_FILE = Path("sdn") / "steps.jsonl"
"""Where the steps go, relative to the dataset root."""


@dataclass(kw_only=True)
class SDNStepRecord(StepRecord):
    """One SDN replanning step of a recorded episode: the step's record, where it happened in the dataset, and
    the chunk that ran."""

    episode_index: int
    """The dataset episode that was being recorded when the step finished."""

    attempt: int
    """0 for the first recording of that episode, one more each time it was discarded and recorded again
    (only the last attempt is in the dataset)."""

    frame_index: int
    """Frames of that episode recorded when the step finished. With the sync engine the chunk's first action
    is exactly this frame's action; with RTC the chunk joins the action queue about ``inference_delay``
    frames later, blended with the previous chunk's leftover."""

    wall_time: float
    """``time.time()`` when the step finished."""

    chunk: list[list[float]]
    """The chosen chunk ``(chunk_size, action_dim)`` as the policy produced it, before its postprocessor
    (so in the policy's normalised action space)."""


def step_record(step: SDNStep, *, episode_index: int, attempt: int, frame_index: int,
                wall_time: float) -> SDNStepRecord:
    """The record of a one-robot ``step`` (batch of one) at a position of the dataset."""
    if step.chunk.shape[0] != 1:
        raise ValueError(f"a recorded step drives one robot: expected a batch of 1, got {step.chunk.shape[0]}")
    return SDNStepRecord(**asdict(step.record(0)), episode_index=episode_index, attempt=attempt,
                         frame_index=frame_index, wall_time=wall_time, chunk=step.chunk[0].float().cpu().tolist())


def record_line(record: SDNStepRecord) -> str:
    """One line of the steps file."""
    return json.dumps(record.to_json(), allow_nan=False) + "\n"


def load_sdn_steps(dataset_root: str | Path) -> list[SDNStepRecord]:
    """The steps of the episodes the dataset holds, in recording order.

    The file also holds the steps of what the dataset did not keep: discarded attempts at an episode (lerobot's
    re-record key) and an episode that was never saved. Only the last attempt of each saved episode is returned.
    """
    root = Path(dataset_root)
    saved_episodes = json.loads((root / "meta" / "info.json").read_text())["total_episodes"]
    records = [SDNStepRecord(**json.loads(line)) for line in (root / STEPS_FILE).read_text().splitlines()]
    last_attempt: dict[int, int] = {}
    for record in records:
        last_attempt[record.episode_index] = max(record.attempt, last_attempt.get(record.episode_index, 0))
    return [record for record in records
            if record.episode_index < saved_episodes and record.attempt == last_attempt[record.episode_index]]
