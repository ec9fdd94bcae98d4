"""The closed-loop pipeline at toy sizes: expert demos -> LeRobotDataset -> lerobot-train (reduced SmolVLA from
scratch) -> lerobot-eval on aloha_fast, base and SDN. Same commands as docs/closed_loop.md, so it cannot rot."""

import json
import os
import re
import shutil
import subprocess
import sys
from dataclasses import replace
from pathlib import Path

import numpy as np
import torch
from lerobot.datasets.lerobot_dataset import LeRobotDataset
from record_expert_dataset import STATE_KEY, record_expert_dataset  # scripts/ (tests/conftest.py)
from safetensors.torch import load_file

from lerobot_sdn.experiments.closed_loop import (
    CAMERA_KEY,
    EvalSpec,
    SmolVLAArch,
    TrainSpec,
    eval_command,
    resume_command,
    train_command,
)

SCRIPTS = Path(__file__).resolve().parents[2] / "scripts"
ENV = {**os.environ, "MUJOCO_GL": "egl", "HF_HUB_OFFLINE": "1", "OMP_NUM_THREADS": "1"}
INSTRUCTION = "pick up the cube and hand it to the other arm"


def run(argv: list[str]) -> str:
    done = subprocess.run(argv, env=ENV, capture_output=True, text=True, timeout=300)
    log = done.stdout + done.stderr
    assert done.returncode == 0, log[-4000:]
    return log


def test_demos_train_and_evaluate_with_and_without_sdn(tmp_path):
    summary = record_expert_dataset(tmp_path / "demos", episodes=2, height=24, width=32, first_seed=100_000)
    assert summary.seeds == [100_000, 100_001] and summary.frames == 800 and not summary.skipped_seeds
    dataset = LeRobotDataset("local/aloha_scripted", root=tmp_path / "demos")
    assert dataset.num_episodes == 2 and dataset.meta.tasks.index.tolist() == [INSTRUCTION]
    frame = dataset[0]
    assert frame[CAMERA_KEY].shape == (3, 24, 32) and frame["task"] == INSTRUCTION
    assert np.allclose(frame[STATE_KEY].numpy()[:6], [0, -0.96, 1.16, 0, -0.3, 0], atol=1e-4)  # reset pose

    vlm = tmp_path / "vlm"
    run([sys.executable, str(SCRIPTS / "closed_loop" / "make_smolvla_vlm.py"), "--out", str(vlm), "--instruction",
         INSTRUCTION, "--image-size", "32", "--patch-size", "16", "--vision-hidden", "32", "--vision-layers", "1",
         "--text-hidden", "64", "--text-layers", "2"])
    arch = SmolVLAArch(vlm, num_vlm_layers=2, chunk_size=10, n_action_steps=5, num_steps=2)
    assert arch.image_size == 32  # the definition's, which SmolVLA pads the camera to
    train = TrainSpec(tmp_path / "demos", tmp_path / "train", arch, steps=2, batch_size=2, warmup_steps=1,
                      save_freq=1)
    run(train_command(train))
    checkpoint = tmp_path / "train" / "checkpoints" / "000002" / "pretrained_model"
    assert json.loads((checkpoint / "config.json").read_text())["type"] == "smolvla"

    # A run killed after step 1 and carried to a new machine (outputs/ gone), restored there and resumed, ends with
    # the weights the same run resumed on its own machine ends with: the carry drops nothing resume reads.
    last = tmp_path / "train" / "checkpoints" / "last"
    shutil.rmtree(checkpoint.parent)
    last.unlink()
    last.symlink_to("000001")
    run([sys.executable, str(SCRIPTS / "closed_loop" / "run.py"), "carry", "--out", str(tmp_path / "train"),
         "--to", str(tmp_path / "carried")])
    run(resume_command(tmp_path / "train"))
    resumed_in_place = load_file(checkpoint / "model.safetensors")
    shutil.rmtree(tmp_path / "train")
    run([sys.executable, str(SCRIPTS / "closed_loop" / "run.py"), "restore", "--carried", str(tmp_path / "carried")])
    run(resume_command(tmp_path / "train"))
    resumed_after_carry = load_file(checkpoint / "model.safetensors")
    assert resumed_in_place.keys() == resumed_after_carry.keys()
    assert all(torch.equal(resumed_in_place[key], resumed_after_carry[key]) for key in resumed_in_place)

    # Continued training starts from the checkpoint's weights: one step at a negligible learning rate leaves
    # them where they were (a fresh random init would differ by the init's scale).
    resumed = replace(train, output_dir=tmp_path / "resumed", steps=1, save_freq=1, lr=1e-12, init_checkpoint=checkpoint)
    run(train_command(resumed))
    before = load_file(checkpoint / "model.safetensors")
    after = load_file(tmp_path / "resumed" / "checkpoints" / "000001" / "pretrained_model" / "model.safetensors")
    assert before.keys() == after.keys()
    assert max((before[key].float() - after[key].float()).abs().max().item() for key in before) < 1e-6

    for condition in ("base", "sdn_full"):
        spec = EvalSpec(checkpoint, tmp_path / condition, condition=condition, height=24, width=32, n_episodes=1,
                        episode_length=12, sdn_flags={"corruption": "state", "num_samples": "4", "knn_k": "2",
                                                      "top_m": "2"})
        log = run(eval_command(spec))
        info = json.loads((spec.output_dir / "eval_info.json").read_text())
        assert info["overall"]["n_episodes"] == 1
        picks = re.findall(r"SDN picked \[(\d+)\] of 4", log)
        # 12 steps, 5 executed per chunk: 3 replanning steps with SDN, none without
        assert len(picks) == (3 if condition == "sdn_full" else 0), log[-4000:]
