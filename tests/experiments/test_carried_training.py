"""Carrying a training run to the next machine: what travels, where it lands, and what the restore refuses.
(That a carried run resumes to the same weights as one resumed in place: tests/experiments/test_closed_loop_smoke.py.)"""

import json
import os
import shutil
import subprocess
import sys
from pathlib import Path

import pytest

from lerobot_sdn.experiments.carried_training import (
    CARRIED_FILE,
    carry_run,
    largest_stats_difference,
    restore_run,
)

RUN_PY = Path(__file__).resolve().parents[2] / "scripts" / "closed_loop" / "run.py"


def fake_run(root: Path, steps=("000001", "000002"), last="000002") -> Path:
    """A lerobot-train output folder as lerobot leaves it: step checkpoints, ``last`` -> one of them, the logs."""
    train = root / "outputs" / "train" / "policy"
    dataset = root / "outputs" / "dataset"
    (dataset / "meta").mkdir(parents=True)
    (dataset / "meta" / "stats.json").write_text('{"action": {"mean": [0.5]}}')
    for step in steps:
        (train / "checkpoints" / step / "pretrained_model").mkdir(parents=True)
        (train / "checkpoints" / step / "training_state").mkdir()
        config = {"output_dir": "outputs/train/policy", "dataset": {"root": "outputs/dataset"}}
        (train / "checkpoints" / step / "pretrained_model" / "train_config.json").write_text(json.dumps(config))
        (train / "checkpoints" / step / "pretrained_model" / "model.safetensors").write_bytes(f"weights {step}".encode())
        (train / "checkpoints" / step / "training_state" / "optimizer_state.safetensors").write_bytes(
            f"adam {step}".encode())
    (train / "checkpoints" / "last").symlink_to(last)
    (train / "run_meta.json").write_text("{}")
    (train.parent / "policy.log").write_text("leg 1")
    (train.parent / "policy.leg2.log").write_text("leg 2")
    (train.parent / "policy_other.log").write_text("another run's log")
    return train


@pytest.fixture
def in_tmp(tmp_path, monkeypatch):
    monkeypatch.chdir(tmp_path)  # lerobot reads the run's output_dir relative to the working directory
    return tmp_path


def test_the_last_checkpoint_and_the_runs_logs_travel_and_land_where_the_run_lived(in_tmp):
    train = fake_run(in_tmp, last="000001")  # killed before step 2's checkpoint was complete
    summary = carry_run(train, in_tmp / "carried")
    assert summary["step"] == "000001" and summary["run"] == "outputs/train/policy"
    assert sorted(summary["logs"]) == ["policy.leg2.log", "policy.log", "run_meta.json"]
    assert (in_tmp / "carried" / "checkpoint" / "pretrained_model" / "model.safetensors").read_bytes() == (
        b"weights 000001")
    carry_run(train, in_tmp / "carried")  # carried again: replaced, not nested
    assert sorted(p.name for p in (in_tmp / "carried").iterdir()) == [CARRIED_FILE, "checkpoint", "logs"]

    shutil.rmtree(in_tmp / "outputs" / "train")  # the next machine: outputs/ gone, the dataset recorded again
    restored = restore_run(in_tmp / "carried").train_dir
    assert restored == Path("outputs/train/policy")
    assert (restored / "checkpoints" / "last").readlink() == Path("000001")
    assert (restored / "checkpoints" / "last" / "pretrained_model" / "model.safetensors").read_bytes() == b"weights 000001"
    assert (restored / "checkpoints" / "last" / "training_state" / "optimizer_state.safetensors").read_bytes() == (
        b"adam 000001")
    assert (in_tmp / "outputs" / "train" / "policy.leg2.log").read_text() == "leg 2"
    assert (restored / "run_meta.json").exists() and not (in_tmp / "outputs" / "train" / "policy_other.log").exists()


def test_a_file_over_the_limit_travels_in_parts_no_larger_than_it_and_is_whole_again_after_the_restore(in_tmp):
    train = fake_run(in_tmp)
    carry_run(train, in_tmp / "carried", max_file_bytes=5)  # "weights 000002": 14 bytes in parts of 5, 5, 4
    model = in_tmp / "carried" / "checkpoint" / "pretrained_model"
    parts = sorted(p.name for p in model.glob("model.safetensors*"))
    assert parts == ["model.safetensors.part000", "model.safetensors.part001", "model.safetensors.part002"]
    assert [(model / name).stat().st_size for name in parts] == [5, 5, 4]
    shutil.rmtree(train)
    restored = restore_run(in_tmp / "carried").train_dir / "checkpoints" / "last"
    assert (restored / "pretrained_model" / "model.safetensors").read_bytes() == b"weights 000002"
    assert (restored / "training_state" / "optimizer_state.safetensors").read_bytes() == b"adam 000002"
    assert not list(restored.rglob("*.part*"))


def test_the_restore_refuses_a_folder_with_a_checkpoint_and_a_dataset_that_is_not_the_carried_runs(in_tmp):
    train = fake_run(in_tmp)
    carry_run(train, in_tmp / "carried")
    with pytest.raises(ValueError, match="already holds a checkpoint"):
        restore_run(in_tmp / "carried")
    shutil.rmtree(train)
    (in_tmp / "outputs" / "dataset" / "meta" / "stats.json").write_text('{"action": {"mean": [0.25]}}')
    with pytest.raises(ValueError, match=r"differs from the carried run's dataset \(action.mean by 0.5 relative"):
        restore_run(in_tmp / "carried")
    shutil.rmtree(in_tmp / "outputs" / "dataset")
    with pytest.raises(ValueError, match="dataset is missing; record it again"):
        restore_run(in_tmp / "carried")
    assert not train.exists()  # nothing restored by a refused call


def test_the_restore_takes_a_recording_redone_on_another_cpu_whose_statistics_differ_in_their_last_digits(in_tmp):
    train = fake_run(in_tmp)
    carry_run(train, in_tmp / "carried")
    shutil.rmtree(train)
    # float64 noise of a re-recording: 0.5 -> 0.5 + 1e-12 (the carried run's stats.json text no longer matches)
    (in_tmp / "outputs" / "dataset" / "meta" / "stats.json").write_text('{"action": {"mean": [0.500000000001]}}')
    restored = restore_run(in_tmp / "carried")
    assert restored.train_dir == Path("outputs/train/policy")
    assert restored.stats_difference == ("action.mean", pytest.approx(2e-12))


def test_a_carry_without_its_datasets_statistics_is_refused_with_what_to_do(in_tmp):
    train = fake_run(in_tmp)
    carry_run(train, in_tmp / "carried")
    shutil.rmtree(train)
    summary = json.loads((in_tmp / "carried" / CARRIED_FILE).read_text())
    del summary["dataset_stats"]
    (in_tmp / "carried" / CARRIED_FILE).write_text(json.dumps(summary))
    with pytest.raises(ValueError, match="no dataset_stats .*; train from scratch instead"):
        restore_run(in_tmp / "carried")
    assert not train.exists()


@pytest.mark.parametrize(("stats", "reference", "expected"), [
    ({"a": {"mean": [1.0, 2.0]}}, {"a": {"mean": [1.0, 2.0]}}, ("", 0.0)),
    ({"a": {"mean": [1.0, 2.1]}, "b": {"std": [4.0]}}, {"a": {"mean": [1.0, 2.0]}, "b": {"std": [3.0]}},
     ("b.std", 1 / 3)),  # a.mean: |2.1 - 2| / 2 = 0.05; b.std: |4 - 3| / 3, relative to the reference's size
    ({"a": {"mean": [0.0, 1e-9]}}, {"a": {"mean": [0.0, 1.0]}}, ("a.mean", 1.0)),  # scale: the largest entry
    ({"a": {"mean": [1.0]}}, {"a": {"mean": [1.0], "std": [1.0]}}, ("a.std", float("inf"))),
    ({"a": {"mean": [1.0, 1.0]}}, {"a": {"mean": [1.0]}}, ("a.mean", float("inf"))),
])
def test_largest_stats_difference_by_hand(stats, reference, expected):
    name, difference = largest_stats_difference(stats, reference)
    assert name == expected[0] and difference == pytest.approx(expected[1])


@pytest.mark.parametrize(("command", "last_line"), [
    (["carry", "--out", "outputs/train/none", "--to", "carried"],
     "--out: outputs/train/none/checkpoints/last: no checkpoint to carry; train first (run.py train)"),
    (["restore", "--carried", "nowhere"], f"--carried nowhere: no {CARRIED_FILE}; give a folder run.py carry wrote"),
    (["restore", "--carried", "carried"], ("--carried: outputs/train/policy already holds a checkpoint "
                                           "(checkpoints/last); resume it with run.py resume, or remove it to "
                                           "restore carried")),
])
def test_run_py_ends_a_refused_carry_or_restore_with_one_line(in_tmp, command, last_line):
    carry_run(fake_run(in_tmp), in_tmp / "carried")
    done = subprocess.run([sys.executable, str(RUN_PY), *command], capture_output=True, text=True, timeout=120,
                          check=False, cwd=in_tmp, env={**os.environ, "PYTHONPATH": str(RUN_PY.parents[2])})
    assert done.returncode == 1 and "Traceback" not in done.stderr
    assert done.stderr.strip().splitlines()[-1] == last_line
