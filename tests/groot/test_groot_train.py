"""The ALOHA fine-tuning recipe (configs/groot_aloha.json) on a tiny GR00T: training, hub push, lerobot-eval.

The dataset is recorded by the ``aloha_dataset`` fixture from gym-aloha; the base model is the tiny raw GR00T
of the ``tiny_groot_checkpoint`` fixture, in place of ``nvidia/GR00T-N1.7-3B``.
"""

import json
import os
import random
import re
import subprocess
import sys
from pathlib import Path

import draccus
import pytest
import torch
from lerobot.configs.train import TrainPipelineConfig
from lerobot.datasets.factory import resolve_delta_timestamps
from lerobot.datasets.lerobot_dataset import LeRobotDataset
from lerobot.policies.factory import make_policy, make_pre_post_processors
from lerobot.policies.groot.configuration_groot import GrootConfig as LeRobotGrootConfig
from torch.utils.data import default_collate

import lerobot_sdn  # noqa: F401  (registers the SDN policy types, as lerobot's CLIs do)
from lerobot_sdn.plumbing.persistence import SDN_CONFIG_NAME

REPO = Path(__file__).resolve().parents[2]
RECIPE = REPO / "configs" / "groot_aloha.json"
DATASET_ID = "local/aloha_transfer_cube_tiny"
HUB_REPO = "local/groot_aloha_sdn"
# The tiny base model's sizes replace N1.7's (horizon 40, 132-dim state and action); the rest is the recipe.
TINY = ["--policy.chunk_size=16", "--policy.max_state_dim=16", "--policy.max_action_dim=16",
        "--policy.device=cpu", "--policy.use_bf16=false", "--policy.n_action_steps=4"]
SDN = ["--policy.sdn.enable=true", "--policy.sdn.corruption=state", "--policy.sdn.num_samples=4",
       "--policy.sdn.knn_k=2", "--policy.sdn.top_m=2"]


def recipe(*flags):
    """The recipe with command-line flags, as lerobot-train's ``--config_path`` reads it."""
    return TrainPipelineConfig.from_pretrained(RECIPE, cli_args=[f"--dataset.repo_id={DATASET_ID}", *flags])


def test_recipe_is_the_seeds_aloha_setup():
    recipe = json.loads(RECIPE.read_text())
    policy = recipe["policy"]
    assert (policy["type"], policy["embodiment_tag"], policy["base_model_path"]) == \
        ("groot", "new_embodiment", "nvidia/GR00T-N1.7-3B")
    assert (recipe["batch_size"], policy["n_action_steps"], policy["chunk_size"]) == (32, 10, 40)
    assert policy["max_steps"] == recipe["steps"]  # GR00T's warmup is read from the deprecated max_steps


def test_training_loss_is_finite_and_decreases(aloha_dataset, tiny_groot_checkpoint):
    cfg = recipe(f"--policy.base_model_path={tiny_groot_checkpoint / 'base'}", *TINY).policy
    dataset = LeRobotDataset(DATASET_ID, root=aloha_dataset)
    dataset = LeRobotDataset(DATASET_ID, root=aloha_dataset,
                             delta_timestamps=resolve_delta_timestamps(cfg, dataset.meta))
    policy = make_policy(cfg, ds_meta=dataset.meta)
    preprocessor, _ = make_pre_post_processors(cfg, dataset_stats=dataset.meta.stats,
                                               dataset_meta=dataset.meta)
    batch = default_collate([dataset[i] for i in (0, 9, 18, 27)])  # one fixed batch of valid frames
    optimizer = cfg.get_optimizer_preset()
    optimizer.lr = 1e-3
    optimizer = optimizer.build(policy.get_optim_params())
    policy.train()
    losses = []
    for _ in range(5):
        # the same flow-matching noise, time and crop at every step: plain descent on one fixed objective
        torch.manual_seed(0)
        random.seed(0)
        loss, _ = policy.forward(preprocessor(dict(batch)))
        optimizer.zero_grad()
        loss.backward()
        optimizer.step()
        losses.append(loss.item())
    assert all(torch.isfinite(torch.tensor(losses)))
    assert all(later < earlier for earlier, later in zip(losses, losses[1:])), losses


@pytest.fixture(scope="module")
def trained(aloha_dataset, tiny_groot_checkpoint, local_hub, tmp_path_factory):
    """lerobot-train with the recipe and --policy.push_to_hub (in-process, so that the hub is captured)."""
    from lerobot.scripts import lerobot_train

    out = tmp_path_factory.mktemp("train") / "run"
    argv = ["lerobot-train", f"--config_path={RECIPE}", f"--dataset.repo_id={DATASET_ID}",
            f"--dataset.root={aloha_dataset}", f"--policy.base_model_path={tiny_groot_checkpoint / 'base'}",
            *TINY, *SDN, "--batch_size=4", "--steps=3", "--policy.max_steps=3", "--num_workers=0",
            "--save_freq=3", "--log_freq=1", f"--output_dir={out}", "--policy.push_to_hub=true",
            f"--policy.repo_id={HUB_REPO}"]
    with pytest.MonkeyPatch.context() as monkeypatch:
        monkeypatch.setattr(sys, "argv", argv)
        lerobot_train.train()
    return out / "checkpoints" / "last" / "pretrained_model", local_hub / HUB_REPO


def test_push_to_hub_uploads_the_sdn_settings_and_their_model_card_section(trained, tmp_path):
    checkpoint, pushed = trained
    names = {p.name for p in pushed.iterdir()}
    assert {"config.json", "model.safetensors", "train_config.json", "README.md", SDN_CONFIG_NAME,
            "policy_preprocessor.json", "policy_postprocessor.json"} <= names
    sdn = json.loads((pushed / SDN_CONFIG_NAME).read_text())
    assert (sdn["enable"], sdn["corruption"], sdn["num_samples"], sdn["knn_k"], sdn["top_m"]) == \
        (True, "state", 4, 2, 2)
    assert sdn == json.loads((checkpoint / SDN_CONFIG_NAME).read_text())
    config = json.loads((pushed / "config.json").read_text())
    assert config.pop("type") == "groot"
    plain = tmp_path / "config.json"
    plain.write_text(json.dumps(config))
    with draccus.config_type("json"):  # lerobot's PreTrainedConfig.from_pretrained, with lerobot's class
        assert draccus.parse(LeRobotGrootConfig, str(plain), args=[]).n_action_steps == 4
    assert "sdn" not in json.loads((pushed / "train_config.json").read_text())["policy"]
    preprocessor = json.loads((pushed / "policy_preprocessor.json").read_text())
    steps = [step.get("registry_name") for step in preprocessor["steps"]]
    assert steps == ["rename_observations_processor", "to_batch_processor", "groot_n1_7_pack_inputs_v1",
                     "groot_n1_7_vlm_encode_v1", "device_processor"]
    card = (pushed / "README.md").read_text()
    assert "## Selected Diffusion Noise (SDN)" in card
    command = f"lerobot-eval --policy.path={HUB_REPO} --policy.sdn.enable=true --policy.sdn.corruption=state"
    assert command in card
    assert json.loads(card.split("```json\n")[1].split("```")[0]) == sdn


def test_trained_checkpoint_runs_lerobot_eval_with_sdn_on_aloha(trained, tmp_path):
    checkpoint, _ = trained
    env = {**os.environ, "MUJOCO_GL": "egl", "HF_HUB_OFFLINE": "1", "OMP_NUM_THREADS": "1"}  # no hook needed
    # the object masks come from the simulator, through the masking step that joins GR00T's preprocessor
    cmd = [f"{sys.prefix}/bin/lerobot-eval", f"--policy.path={checkpoint}", "--env.type=aloha_sdn",
           "--env.task=AlohaTransferCube-v0", "--env.episode_length=8", "--eval.n_episodes=1", "--eval.batch_size=1",
           "--eval.use_async_envs=false", "--policy.device=cpu", f"--output_dir={tmp_path / 'eval'}",
           "--policy.sdn.corruption=mask", "--policy.sdn.masking.source=simulator"]
    done = subprocess.run(cmd, env=env, capture_output=True, text=True, timeout=600)
    log = done.stdout + done.stderr
    assert done.returncode == 0, log[-4000:]
    # SDN is on from the checkpoint's sdn_config.json alone; 8 steps, 4 executed per chunk: two replannings
    assert len(re.findall(r"SDN picked \[\d\] of 4", log)) == 2, log[-4000:]
    assert "stage 1 skipped" not in log  # the cube was masked at both steps
    info = json.loads((tmp_path / "eval" / "eval_info.json").read_text())
    assert info["overall"]["n_episodes"] == 1
