"""A lerobot-train run carried from one machine to the next in the repository.

A training run here takes longer than a session, and a session's ``outputs/`` may be gone on the next machine.
``carry_run`` copies the run's last checkpoint (weights, optimizer, schedule, RNG: everything ``--resume=true``
reads) and its logs into a folder that is committed; ``restore_run`` puts them back where the run's own config
says the run lives, so that ``run.py resume`` goes on from that step. The dataset is not carried: it is
re-recorded from the committed recording's seeds, and the restore refuses a dataset whose statistics differ
from the carried run's by more than ``STATS_RTOL`` (a recording redone from the same seeds on another CPU gives a
``stats.json`` that differs in its last digits, and another recording differs by far more). Files over
``MAX_FILE_BYTES`` (the optimizer's moments: twice the weights) travel in numbered parts, under the 100 MB a file
that Git hosts such as GitHub accept.
"""

from __future__ import annotations

import json
import shutil
from pathlib import Path
from typing import NamedTuple

import numpy as np
from lerobot.utils.constants import CHECKPOINTS_DIR, LAST_CHECKPOINT_LINK, PRETRAINED_MODEL_DIR

from lerobot_sdn.evaluation import parts

CARRIED_FILE = "carried.json"
"""What a carried folder holds, besides ``checkpoint/`` and ``logs/``: the step, the run's folder, the dataset
statistics (``STATS_KEY``)."""

STATS_KEY = "dataset_stats"

STATS_RTOL = 1e-4
"""Largest relative difference between a re-recorded dataset's statistics and the carried run's that the restore
takes for the same recording."""

TRAIN_CONFIG = "train_config.json"

MAX_FILE_BYTES = 45 * 2**20
"""Largest file a carried folder holds; a larger one becomes ``<name>.part000``, ``<name>.part001``, ..."""

_PART = ".part"


def _split_large_files(root: Path, max_bytes: int) -> None:
    for path in sorted(p for p in root.rglob("*") if p.is_file() and p.stat().st_size > max_bytes):
        with open(path, "rb") as whole:
            index = 0
            while chunk := whole.read(max_bytes):
                path.with_name(f"{path.name}{_PART}{index:03d}").write_bytes(chunk)
                index += 1
        path.unlink()


def _join_split_files(root: Path) -> None:
    for first in sorted(root.rglob(f"*{_PART}000")):
        name = first.name.removesuffix(f"{_PART}000")
        pieces = sorted(first.parent.glob(f"{name}{_PART}[0-9][0-9][0-9]"))
        with open(first.parent / name, "wb") as whole:
            for piece in pieces:
                whole.write(piece.read_bytes())
                piece.unlink()


def _last_checkpoint(train_dir: Path) -> Path:
    last = Path(train_dir) / CHECKPOINTS_DIR / LAST_CHECKPOINT_LINK
    if not (last / PRETRAINED_MODEL_DIR / TRAIN_CONFIG).exists():
        raise FileNotFoundError(f"{last}: no checkpoint to carry; train first (run.py train)")
    return last.resolve()


def _run_logs(train_dir: Path) -> list[Path]:
    """The run's logs (``<run>.log``, ``<run>.leg<N>.log`` beside it) and run_meta files (inside it)."""
    train_dir = Path(train_dir)
    beside = sorted(train_dir.parent.glob(f"{train_dir.name}.log")) + sorted(
        train_dir.parent.glob(f"{train_dir.name}.leg*.log"))
    return beside + sorted(train_dir.glob("run_meta*.json"))


def dataset_stats(dataset_root: Path) -> dict:
    """A dataset's ``meta/stats.json``."""
    return json.loads((Path(dataset_root) / "meta" / "stats.json").read_text())


def largest_stats_difference(stats: dict, reference: dict) -> tuple[str, float]:
    """The statistic of ``stats`` farthest from ``reference``'s and that distance: the largest absolute difference
    over its entries relative to the reference's largest magnitude (``inf`` where a statistic is missing from
    either or has another shape)."""
    worst = ("", 0.0)
    for name in sorted({*stats, *reference}):
        for stat in sorted({*stats.get(name, {}), *reference.get(name, {})}):
            try:
                value, expected = np.asarray(stats[name][stat], float), np.asarray(reference[name][stat], float)
            except KeyError:
                return f"{name}.{stat}", float("inf")
            if value.shape != expected.shape:
                return f"{name}.{stat}", float("inf")
            scale = max(float(np.max(np.abs(expected), initial=0.0)), np.finfo(np.float32).tiny)
            difference = float(np.max(np.abs(value - expected), initial=0.0)) / scale
            if difference > worst[1]:
                worst = (f"{name}.{stat}", difference)
    return worst


def carry_run(train_dir: Path, carried: Path, max_file_bytes: int = MAX_FILE_BYTES) -> dict:
    """Copy ``train_dir``'s last checkpoint and logs into ``carried`` (replacing what it held; files over
    ``max_file_bytes`` in parts); return what ``CARRIED_FILE`` says. Safe while the run trains on: ``last`` moves
    only once a checkpoint is complete."""
    checkpoint = _last_checkpoint(train_dir)
    config = json.loads((checkpoint / PRETRAINED_MODEL_DIR / TRAIN_CONFIG).read_text())
    staging = Path(f"{carried}.partial")
    shutil.rmtree(staging, ignore_errors=True)
    shutil.copytree(checkpoint, staging / "checkpoint")
    (staging / "logs").mkdir()
    logs = []
    for log in _run_logs(train_dir):
        shutil.copy2(log, staging / "logs" / log.name)
        logs.append(log.name)
    summary = {"step": checkpoint.name, "run": config["output_dir"], "logs": logs, "carried_utc": parts.utc_now(),
               "dataset_root": config["dataset"]["root"],
               STATS_KEY: dataset_stats(config["dataset"]["root"])}
    _split_large_files(staging / "checkpoint", max_file_bytes)
    (staging / CARRIED_FILE).write_text(json.dumps(summary, indent=2) + "\n")
    shutil.rmtree(carried, ignore_errors=True)
    staging.rename(carried)
    return summary


class Restored(NamedTuple):
    """Where ``restore_run`` put a carried run, and how far the re-recorded dataset's statistics are from the
    carried run's (``largest_stats_difference``)."""

    train_dir: Path
    stats_difference: tuple[str, float]


def restore_run(carried: Path) -> Restored:
    """Put a carried run back into the folder its config names (relative to the working directory, as lerobot
    reads it), ``checkpoints/last`` pointing at the carried step. Refuses a folder that already holds a checkpoint
    and a dataset whose statistics differ from the carried run's (ValueError)."""
    carried = Path(carried)
    summary = json.loads((carried / CARRIED_FILE).read_text())
    train_dir = Path(summary["run"])
    if (train_dir / CHECKPOINTS_DIR / LAST_CHECKPOINT_LINK).exists():
        raise ValueError(f"{train_dir} already holds a checkpoint ({CHECKPOINTS_DIR}/{LAST_CHECKPOINT_LINK}); "
                         f"resume it with run.py resume, or remove it to restore {carried}")
    stats = Path(summary["dataset_root"]) / "meta" / "stats.json"
    if not stats.exists():
        raise ValueError(f"{stats}: the carried run's dataset is missing; record it again from its seeds first")
    if STATS_KEY not in summary:
        raise ValueError(f"{carried / CARRIED_FILE}: no {STATS_KEY} (carried by an earlier run.py, which kept only a "
                         "hash that a recording redone on another CPU does not match); train from scratch instead")
    stats_difference = largest_stats_difference(dataset_stats(summary["dataset_root"]), summary[STATS_KEY])
    name, difference = stats_difference
    if difference > STATS_RTOL:
        raise ValueError(f"{stats}: differs from the carried run's dataset ({name} by {difference:.2g} relative, more "
                         f"than {STATS_RTOL:g}: another recording); the run would go on with other data: record it "
                         "again from the committed recording's seeds or start afresh")
    step_dir = train_dir / CHECKPOINTS_DIR / summary["step"]
    shutil.rmtree(train_dir, ignore_errors=True)
    shutil.copytree(carried / "checkpoint", step_dir)
    _join_split_files(step_dir)
    (train_dir / CHECKPOINTS_DIR / LAST_CHECKPOINT_LINK).symlink_to(summary["step"])
    for name in summary["logs"]:
        destination = train_dir / name if name.startswith("run_meta") else train_dir.parent / name
        shutil.copy2(carried / "logs" / name, destination)
    return Restored(train_dir, stats_difference)
