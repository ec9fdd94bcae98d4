"""Invalid SDN settings, from flags or from ``sdn_config.json``, are ``SDNConfigError``s that name the
setting, what is allowed, what to do, and the file they were read from."""

import shutil

import draccus
import pytest
import torch
from draccus.utils import DecodingError
from lerobot.configs.policies import PreTrainedConfig
from lerobot.configs.train import TrainPipelineConfig
from lerobot.policies.act.configuration_act import ACTConfig
from lerobot.policies.factory import get_policy_class

from lerobot_sdn.core.config import SDNConfig
from lerobot_sdn.core.selection import jerk_rms
from lerobot_sdn.plumbing.errors import SDNConfigError, find_config_error
from lerobot_sdn.plumbing.persistence import SDN_CONFIG_NAME
from lerobot_sdn.policies import PI0Config


@pytest.fixture
def pi0_with_sidecar(tiny_checkpoints, tmp_path):
    """The tiny pi0 checkpoint's config.json in a folder of its own, and a function writing its sidecar."""
    shutil.copy(tiny_checkpoints["pi0"] / "config.json", tmp_path / "config.json")

    def write(text: str):
        (tmp_path / SDN_CONFIG_NAME).write_text(text)
        return tmp_path

    return write


@pytest.mark.parametrize("text", ["[1, 2]", "12", '"enable"', "{not json"])
def test_a_sidecar_that_is_no_json_object_names_the_file(pi0_with_sidecar, text):
    folder = pi0_with_sidecar(text)
    with pytest.raises(SDNConfigError) as caught:
        PreTrainedConfig.from_pretrained(folder)
    assert caught.value.field == SDN_CONFIG_NAME
    assert str(folder / SDN_CONFIG_NAME) in str(caught.value)


@pytest.mark.parametrize(
    ("settings", "field", "words"),
    [
        ('{"knn": 3}', "sdn", ["knn"]),  # no such setting
        ('{"num_samples": "many"}', "sdn.num_samples", ["many", "int"]),
        ('{"num_samples": 4, "knn_k": 4}', "sdn.knn_k", ["[1, 3]", "got 4"]),
        ('{"masking": {"box_threshold": 2.0}}', "sdn.masking.box_threshold", ["[0, 1]"]),
    ],
)
def test_a_bad_value_in_the_sidecar_names_the_field_and_the_file(pi0_with_sidecar, settings, field, words):
    folder = pi0_with_sidecar(settings)
    with pytest.raises(SDNConfigError) as caught:
        PreTrainedConfig.from_pretrained(folder)
    message = str(caught.value)
    assert caught.value.field == field and str(folder / SDN_CONFIG_NAME) in message
    assert all(word in message for word in words), message
    assert "\n" not in message


def test_flags_are_checked_together_with_the_sidecar(pi0_with_sidecar):
    """One parse: the file's knn_k=2 makes --sdn.num_samples=5 valid (with the default knn_k=6 it is not)."""
    folder = pi0_with_sidecar('{"enable": true, "num_samples": 4, "knn_k": 2, "top_m": 2}')
    config = PreTrainedConfig.from_pretrained(folder, cli_overrides=["--sdn.num_samples=5"])
    assert (config.sdn.enable, config.sdn.num_samples, config.sdn.knn_k, config.sdn.top_m) == (True, 5, 2, 2)
    with pytest.raises(SDNConfigError, match=r"sdn\.knn_k: must be in .* = \[1, 1\], got 2"):
        PreTrainedConfig.from_pretrained(folder, cli_overrides=["--sdn.num_samples=2"])


def test_a_flag_that_names_no_setting_is_named(tiny_checkpoints):
    with pytest.raises(SDNConfigError, match=r"--sdn\.nope=1"):
        PreTrainedConfig.from_pretrained(tiny_checkpoints["pi0"], cli_overrides=["--sdn.nope=1"])


@pytest.mark.parametrize(
    ("flags", "field"),
    [(["--sdn.ignore_action_dims=[99]"], "sdn.ignore_action_dims"),
     (["--sdn.method=pcd", "--sdn.pcd.base_dims=[-15]"], "sdn.pcd.base_dims")],
)
def test_action_dimension_indices_are_range_checked(tiny_checkpoints, flags, field):
    with pytest.raises(SDNConfigError) as caught:
        PreTrainedConfig.from_pretrained(tiny_checkpoints["pi0"], cli_overrides=["--sdn.enable=true", *flags])
    assert caught.value.field == field and "[-14, 13]" in str(caught.value)  # the checkpoint's 14 action dims


def test_ignoring_every_action_dimension_is_refused(tiny_checkpoints):
    every = ",".join(str(d) for d in range(14))
    with pytest.raises(SDNConfigError, match="leaves none of the 14"):
        PreTrainedConfig.from_pretrained(tiny_checkpoints["pi0"],
                                         cli_overrides=[f"--sdn.ignore_action_dims=[{every}]"])


def test_the_action_size_is_checked_again_when_the_policy_is_built(tiny_checkpoints):
    """``--policy.type`` learns the action size from the dataset or env after parsing: the policy checks."""
    PI0Config(sdn=SDNConfig(ignore_action_dims=[99]))  # no features yet: nothing to check against
    folder = tiny_checkpoints["pi0"]
    config = PreTrainedConfig.from_pretrained(folder)
    config.sdn.ignore_action_dims = [-15]
    with pytest.raises(SDNConfigError, match=r"sdn\.ignore_action_dims: \[-15\] outside"):
        get_policy_class("pi0").from_pretrained(folder, config=config)


def test_the_selection_refuses_a_dimension_outside_the_chunk():
    chunks = torch.randn(1, 2, 6, 14)
    with pytest.raises(ValueError, match=r"outside the 14 action dims \(indices in \[-14, 13\]\)"):
        jerk_rms(chunks, ignore_dims=[14])
    torch.testing.assert_close(jerk_rms(chunks, ignore_dims=[-1]), jerk_rms(chunks[..., :13]))


def test_a_baseline_without_enable_is_refused_not_ignored():
    with pytest.raises(SDNConfigError) as caught:
        PI0Config(sdn=SDNConfig(method="cfg"))
    assert caught.value.field == "sdn.method" and "--policy.sdn.enable=true" in str(caught.value)
    assert PI0Config(sdn=SDNConfig(method="cfg", enable=True)).sdn.method == "cfg"


def test_sdn_flags_for_a_policy_type_without_sdn_are_refused(tmp_path):
    ACTConfig()._save_pretrained(tmp_path)
    with pytest.raises(SDNConfigError, match="'act' has no SDN settings") as caught:
        PreTrainedConfig.from_pretrained(tmp_path, cli_overrides=["--sdn.enable=true"])
    assert "pi0" in caught.value.fix
    assert PreTrainedConfig.from_pretrained(tmp_path).type == "act"


def test_a_value_outside_a_fields_choices_is_named(tiny_checkpoints):
    with pytest.raises(SDNConfigError) as caught:
        PreTrainedConfig.from_pretrained(tiny_checkpoints["pi0"], cli_overrides=["--sdn.stages=both"])
    assert caught.value.field == "sdn.stages" and "'full', 'grounding', 'smoothness'" in str(caught.value)


def test_a_mistyped_flag_of_policy_type_is_found_in_draccus_errors():
    """lerobot's parser reports only draccus's outermost error; the SDN field is read from its chain."""
    with pytest.raises(DecodingError) as caught:
        draccus.parse(TrainPipelineConfig, args=["--dataset.repo_id=local/x", "--policy.type=pi0",
                                                 "--policy.sdn.knn_k=abc", "--policy.push_to_hub=false"])
    assert "knn_k" not in str(caught.value).splitlines()[0]
    found = find_config_error(caught.value)
    assert found.field == "sdn.knn_k" and "'abc'" in found.problem
