"""Every command ends an invalid SDN setting, from flags or from ``sdn_config.json``, with a last line that
names the setting, what is allowed and (for a file) the file, and prints no traceback.

``lerobot-eval --policy.type`` runs as its real console script, the other cases one after another in one
fresh interpreter (tests/cli_driver.py). A port in use: tests/plumbing/test_startup_checks.py.
"""

import shutil
import subprocess
import sys
from pathlib import Path

import pytest
from cli_driver import ENV, assert_ends_with, run_commands

from lerobot_sdn.plumbing.persistence import SDN_CONFIG_NAME


@pytest.fixture
def sidecar(tiny_checkpoints, tmp_path):
    """A folder with the tiny pi0 config.json and the given ``sdn_config.json``."""

    def write(name: str, text: str) -> Path:
        folder = tmp_path / name
        folder.mkdir()
        shutil.copy(tiny_checkpoints["pi0"] / "config.json", folder / "config.json")
        (folder / SDN_CONFIG_NAME).write_text(text)
        return folder

    return write


def test_lerobot_eval_policy_type_flags():
    done = subprocess.run([f"{sys.prefix}/bin/lerobot-eval", "--env.type=aloha", "--policy.type=pi0",
                           "--policy.sdn.enable=true", "--policy.sdn.num_samples=4", "--policy.sdn.knn_k=4"],
                          env=ENV, capture_output=True, text=True, timeout=300)
    assert done.returncode == 1, done.stdout[-2000:] + done.stderr[-2000:]
    assert_ends_with(done.stdout + done.stderr, "sdn.knn_k", "[1, 3]", "got 4", "--policy.sdn.knn_k")


def test_every_other_command(tiny_checkpoints, sidecar, tmp_path):
    listed = sidecar("listed", "[6, 13]")
    unknown_key = sidecar("unknown_key", '{"enable": true, "knn": 3}')
    rollout = ["--robot.type=sim_aloha", "--strategy.type=episodic", "--dataset.repo_id=local/rollout_x",
               "--dataset.single_task=x", f"--dataset.root={tmp_path / 'dataset'}"]
    commands = [
        ("lerobot-eval", "lerobot.scripts.lerobot_eval:main",
         ["lerobot-eval", "--env.type=aloha", f"--policy.path={listed}"]),
        ("lerobot-train", "lerobot.scripts.lerobot_train:main",
         ["lerobot-train", f"--policy.path={tiny_checkpoints['pi0']}", "--dataset.repo_id=local/x",
          "--policy.sdn.enable=true", "--policy.sdn.ignore_action_dims=[99]",
          f"--output_dir={tmp_path / 'out'}"]),
        ("lerobot-rollout", "lerobot.scripts.lerobot_rollout:main",
         ["lerobot-rollout", f"--policy.path={unknown_key}", *rollout]),
        ("lerobot-sdn-rollout", "lerobot_sdn.recording.rollout:main",
         ["lerobot-sdn-rollout", "--policy.type=pi0", "--policy.sdn.method=cfg", *rollout]),
        ("lerobot-sdn-policy-server", "lerobot_sdn.serving.policy_server:cli",
         ["lerobot-sdn-policy-server", "--port=1", "--sdn.num_samples=4", "--sdn.knn_k=9"]),
        ("layers the model lacks", "lerobot.scripts.lerobot_eval:main",  # known once the policy is built
         ["lerobot-eval", "--env.type=aloha", f"--policy.path={tiny_checkpoints['pi0']}", "--policy.sdn.enable=true",
          "--policy.sdn.method=acg", "--policy.sdn.acg.layers=[1,40]"]),
    ]
    results = run_commands(commands, tmp_path, timeout=400)
    expected = {
        "lerobot-eval": (SDN_CONFIG_NAME, str(listed / SDN_CONFIG_NAME), "JSON list"),
        "lerobot-train": ("sdn.ignore_action_dims", "[99]", "[-14, 13]"),
        "lerobot-rollout": ("sdn: ", "knn", str(unknown_key / SDN_CONFIG_NAME)),
        "lerobot-sdn-rollout": ("sdn.method", "'cfg'", "add --policy.sdn.enable=true"),
        "lerobot-sdn-policy-server": ("sdn.knn_k", "[1, 3]", "got 9"),
        "layers the model lacks": ("sdn.acg.layers", "2 layers (0..1)", "got [1, 40]", "--policy.sdn.acg.layers"),
    }
    for name, words in expected.items():
        assert results[name]["code"] == 1, (name, results[name]["output"][-3000:])
        assert_ends_with(results[name]["output"], *words)
