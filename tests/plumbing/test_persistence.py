"""SDN settings live in sdn_config.json: config.json stays loadable by vanilla lerobot."""

import json
import subprocess
import sys

import draccus
import pytest
from lerobot.configs.policies import PreTrainedConfig
from lerobot.configs.train import TrainPipelineConfig

import lerobot_sdn  # noqa: F401  (registers the SDN policy types, as lerobot's CLIs do)
from lerobot_sdn.plumbing.persistence import SDN_CONFIG_NAME

VANILLA_LOAD = """
import json, sys
import lerobot.policies  # lerobot's own registrations, as its CLIs import them
from lerobot.configs.policies import PreTrainedConfig
cfg = PreTrainedConfig.from_pretrained(sys.argv[1])
print(json.dumps({"module": type(cfg).__module__, "chunk_size": cfg.chunk_size}))
"""


@pytest.fixture(params=["pi0", "pi05", "smolvla"])
def saved_config(request, tmp_path):
    cfg = PreTrainedConfig.get_choice_class(request.param)(chunk_size=20, n_action_steps=5)
    cfg.sdn.enable = True
    cfg.sdn.num_samples = 8
    cfg.sdn.ignore_action_dims = [6, 13]
    cfg._save_pretrained(tmp_path)
    return request.param, tmp_path


def test_config_json_has_no_sdn_and_the_sidecar_has_it(saved_config):
    _, folder = saved_config
    assert "sdn" not in json.loads((folder / "config.json").read_text())
    sidecar = json.loads((folder / SDN_CONFIG_NAME).read_text())
    assert sidecar["enable"] is True and sidecar["num_samples"] == 8 and sidecar["ignore_action_dims"] == [6, 13]


def test_vanilla_lerobot_loads_the_saved_config(saved_config):
    policy_type, folder = saved_config
    out = subprocess.run([sys.executable, "-c", VANILLA_LOAD, str(folder)], capture_output=True, text=True,
                         check=True)
    loaded = json.loads(out.stdout.strip().splitlines()[-1])
    assert loaded == {"module": f"lerobot.policies.{policy_type}.configuration_{policy_type}", "chunk_size": 20}


def test_plugin_layers_sidecar_under_cli_flags(saved_config):
    policy_type, folder = saved_config
    cfg = PreTrainedConfig.from_pretrained(folder)
    assert type(cfg).__module__.startswith("lerobot_sdn.policies")
    assert (cfg.sdn.enable, cfg.sdn.num_samples, cfg.sdn.ignore_action_dims) == (True, 8, [6, 13])
    cfg = PreTrainedConfig.from_pretrained(folder, cli_overrides=["--sdn.num_samples=10", "--chunk_size=30"])
    assert (cfg.sdn.enable, cfg.sdn.num_samples, cfg.sdn.ignore_action_dims, cfg.chunk_size) == (True, 10, [6, 13], 30)


def test_cli_flags_are_validated_after_layering(saved_config):
    _, folder = saved_config
    with pytest.raises(Exception) as caught:
        PreTrainedConfig.from_pretrained(folder, cli_overrides=["--sdn.num_samples=4"])  # knn_k 6 >= 4
    # draccus wraps the ValueError; the chain that the traceback prints still names the field
    chain, error = [], caught.value
    while error is not None:
        chain.append(str(error))
        error = error.__cause__ or error.__context__
    assert any("sdn.knn_k" in message for message in chain), chain


VANILLA_SAVE = """
import sys
from lerobot.policies.pi0.configuration_pi0 import PI0Config
PI0Config()._save_pretrained(__import__("pathlib").Path(sys.argv[1]))
"""


def test_checkpoint_without_sidecar_gets_defaults_plus_flags(tmp_path):
    subprocess.run([sys.executable, "-c", VANILLA_SAVE, str(tmp_path)], check=True, capture_output=True)
    assert not (tmp_path / SDN_CONFIG_NAME).exists()
    cfg = PreTrainedConfig.from_pretrained(tmp_path, cli_overrides=["--sdn.enable=true"])
    assert cfg.sdn.enable and cfg.sdn.num_samples == 12


def test_train_config_accepts_sdn_flags_and_omits_them_when_saved(tmp_path):
    cfg = draccus.parse(TrainPipelineConfig, args=["--dataset.repo_id=local/x", "--policy.type=pi0",
                                                   "--policy.sdn.enable=true", "--policy.push_to_hub=false"])
    assert cfg.policy.sdn.enable
    assert "sdn" not in json.dumps(draccus.encode(cfg))


def test_lerobot_cli_discovers_the_plugin():
    """The installed shim distribution makes the plain console script know --policy.sdn.*."""
    lerobot_eval = [p for p in (sys.prefix + "/bin/lerobot-eval",)]
    out = subprocess.run([*lerobot_eval, "--policy.type=pi0", "--env.type=aloha", "--help"], capture_output=True,
                         text=True, timeout=300)
    assert "--policy.sdn.enable" in out.stdout, out.stderr[-2000:]
