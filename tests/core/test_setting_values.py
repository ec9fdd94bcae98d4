"""Every numeric setting refuses NaN and inf, every field refuses a null its type has no room for, and a
setting that only applies with another one is refused when given without it; each with one line naming it."""

import dataclasses
import json
import math
import typing

import pytest

from lerobot_sdn.core.config import SDNConfig
from lerobot_sdn.plumbing.errors import SDNConfigError
from lerobot_sdn.plumbing.persistence import SDN_CONFIG_NAME, load_sdn_config

FLOAT_SETTINGS = [
    "sdn.energy_weight",
    "sdn.cfg.weight",
    "sdn.wng.weight",
    "sdn.wng.noise_std",
    "sdn.acg.weight",
    "sdn.pcd.alpha",
    "sdn.pcd.bandwidth_factor",
    "sdn.pcd.keep_threshold",
    "sdn.masking.box_threshold",
    "sdn.masking.text_threshold",
]
"""Written out by hand: the test below also checks that no float setting is missing from it."""


def fields_of_type(config_class, prefix, wanted):
    """``prefix.<field>`` of every field (nested settings included) whose type is ``wanted``."""
    names = []
    hints = typing.get_type_hints(config_class)
    for field in dataclasses.fields(config_class):
        hint = hints[field.name]
        if dataclasses.is_dataclass(hint):
            names += fields_of_type(hint, f"{prefix}.{field.name}", wanted)
        elif hint is wanted:
            names.append(f"{prefix}.{field.name}")
    return names


def test_the_table_holds_every_float_setting():
    assert sorted(FLOAT_SETTINGS) == sorted(fields_of_type(SDNConfig, "sdn", float))


@pytest.mark.parametrize("value", ["nan", "inf", "-inf"])
@pytest.mark.parametrize("name", FLOAT_SETTINGS)
def test_a_float_setting_refuses_nan_and_inf(name, value):
    with pytest.raises(SDNConfigError) as caught:
        load_sdn_config(None, [f"--{name}={value}"])
    assert caught.value.line() == (f"{name}: must be a finite number, got {float(value)}; set --policy.{name} to a "
                                   "finite number")


def test_nan_in_the_sidecar_is_refused_naming_the_file(tmp_path):
    path = tmp_path / SDN_CONFIG_NAME
    path.write_text('{"enable": true, "masking": {"text_threshold": NaN}}')  # Python's json reads NaN
    with pytest.raises(SDNConfigError) as caught:
        load_sdn_config(path, [])
    assert caught.value.field == "sdn.masking.text_threshold" and "got nan" in caught.value.problem
    assert str(path) in caught.value.line()


NOT_NULL = {
    "sdn.num_samples": "an int, got null; set --policy.sdn.num_samples to an int, or leave it out for the "
                       "default 12",
    "sdn.enable": "a bool, got null; set --policy.sdn.enable to a bool, or leave it out for the default false",
    "sdn.pcd.alpha": "a float, got null; set --policy.sdn.pcd.alpha to a float, or leave it out for the "
                     "default 0.2",
    "sdn.masking.detector": "a str, got null; set --policy.sdn.masking.detector to a str, or leave it out for the "
                            'default "IDEA-Research/grounding-dino-base"',
}
"""Scalar settings; draccus itself refuses a null list, nested settings or choice, naming the field."""


@pytest.mark.parametrize("name", NOT_NULL)
def test_null_is_refused_where_the_type_has_no_none(name, tmp_path):
    path = tmp_path / SDN_CONFIG_NAME
    *parents, leaf = name.split(".")[1:]
    settings = {leaf: None}
    for parent in reversed(parents):
        settings = {parent: settings}
    path.write_text(json.dumps(settings))
    with pytest.raises(SDNConfigError) as caught:
        load_sdn_config(path, [])
    assert caught.value.line() == (f"{name}: must be {NOT_NULL[name]} (settings read from {path} and the command "
                                   "line)")


def test_null_as_a_flag_is_refused_naming_the_field():
    with pytest.raises(SDNConfigError) as caught:
        load_sdn_config(None, ["--sdn.num_samples=null"])
    assert caught.value.line() == f"sdn.num_samples: must be {NOT_NULL['sdn.num_samples']}"


def test_null_is_accepted_where_it_means_the_default():
    config = load_sdn_config(None, ["--sdn.seed=null", "--sdn.grounding_horizon=null",
                                    "--sdn.masking.redetect_every=null"])
    assert (config.seed, config.grounding_horizon, config.masking.redetect_every) == (None, None, None)


UNUSED = [
    (["--sdn.record_candidates=true"], "sdn.record_candidates", "true", "sdn.enable=true", "enable=false"),
    (["--sdn.energy_weight=0.1"], "sdn.energy_weight", "0.1", "sdn.score=official", "score='paper'"),
    (["--sdn.adaptive_patience=2"], "sdn.adaptive_patience", "2", "sdn.adaptive=true", "adaptive=false"),
    (["--sdn.enable=true", "--sdn.pcd.alpha=0.1"], "sdn.pcd.alpha", "0.1", "sdn.method=pcd", "method='sdn'"),
    (["--sdn.enable=true", "--sdn.method=wng", "--sdn.acg.layers=[1]"], "sdn.acg.layers", "[1]",
     "sdn.method=acg", "method='wng'"),
    (["--sdn.masking.source=simulator", "--sdn.masking.phrases=[\"cube\"]"], "sdn.masking.phrases", '["cube"]',
     "sdn.masking.source=grounded_sam2", "source='simulator'"),
    (["--sdn.masking.source=simulator", "--sdn.masking.redetect_every=2"], "sdn.masking.redetect_every", "2",
     "sdn.masking.source=grounded_sam2", "source='simulator'"),
    (["--sdn.masking.source=observation", "--sdn.masking.debug_dir=/tmp/views"], "sdn.masking.debug_dir",
     '"/tmp/views"', "sdn.masking.source=grounded_sam2|simulator",
     "source='observation' (the caller's masks, no masking step)"),
    (["--sdn.masking.source=observation", "--sdn.mask_pad_px=0"], "sdn.mask_pad_px", "0",
     "sdn.masking.source=grounded_sam2|simulator", "masking.source='observation'"),
]


@pytest.mark.parametrize(("flags", "name", "value", "needs", "now"), UNUSED, ids=[u[1] for u in UNUSED])
def test_a_setting_given_without_the_one_it_needs_is_refused(flags, name, value, needs, now):
    with pytest.raises(SDNConfigError) as caught:
        load_sdn_config(None, flags)
    assert caught.value.line() == (f"{name}: is set to {value} but only applies with {needs}, and here {now}, so "
                                   f"it would be ignored; add --policy.{needs} or drop --policy.{name}")


@pytest.mark.parametrize(("flags", "name", "value", "needs", "now"), UNUSED, ids=[u[1] for u in UNUSED])
def test_the_same_setting_is_accepted_with_the_one_it_needs(flags, name, value, needs, now):
    needed = needs.split("|")[0]  # one of the alternatives
    given = [flag for flag in flags if not flag.startswith(f"--{needed.split('=')[0]}=")]
    config = load_sdn_config(None, [*given, f"--{needed}", "--sdn.enable=true", "--sdn.num_samples=12"])
    owner = config
    for part in name.split(".")[1:-1]:
        owner = getattr(owner, part)
    assert getattr(owner, name.split(".")[-1]) == json.loads(value)


def test_a_settings_default_given_explicitly_is_not_refused():
    config = load_sdn_config(None, ["--sdn.energy_weight=0.05", "--sdn.masking.source=simulator",
                                    "--sdn.masking.phrases=[]", "--sdn.record_candidates=false"])
    assert math.isclose(config.energy_weight, 0.05) and config.masking.phrases == []


def test_flags_read_the_same_with_or_without_a_sidecar(tmp_path):
    """Their values are YAML either way (as lerobot's own flags): ``[carrot,plate]`` is a list of two."""
    path = tmp_path / SDN_CONFIG_NAME
    path.write_text('{"num_samples": 8}')
    flags = ["--sdn.masking.phrases=[carrot,plate]", "--sdn.ignore_action_dims=[6,13]"]
    for config in (load_sdn_config(None, flags), load_sdn_config(path, flags)):
        assert (config.masking.phrases, config.ignore_action_dims) == (["carrot", "plate"], [6, 13])
