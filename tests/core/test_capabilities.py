"""Which family runs which method and corruption: the registry's refusals against a table written by hand."""

from __future__ import annotations

import itertools
import re
from pathlib import Path

import pytest
from lerobot.configs.policies import PreTrainedConfig

import lerobot_sdn  # noqa: F401 - registers the SDN policy configs
from lerobot_sdn.core.config import SDNConfig
from lerobot_sdn.core.corruption import CORRUPTIONS
from lerobot_sdn.core.methods import METHODS
from lerobot_sdn.plumbing.errors import SDNConfigError

ALL_METHODS = {"sdn", "cfg", "wng", "acg", "pcd", "best_of_n_random", "density", "masked_input"}
OWN_LOOP = ALL_METHODS - {"cfg", "wng", "acg"}
FITS = {
    # family: (methods it runs, corruptions it builds), from what each model reads and how it integrates
    "pi0": (ALL_METHODS, {"mask", "text", "state"}),
    "pi05": (ALL_METHODS - {"cfg"}, {"mask"}),  # the state is prompt tokens beside the instruction
    "smolvla": (ALL_METHODS - {"wng", "acg"}, {"mask", "text", "state"}),  # expert layers computed inline
    "groot": (OWN_LOOP, {"mask", "text", "state"}),
    "xvla": (OWN_LOOP, {"mask", "text", "state"}),
    "diffusion": (OWN_LOOP, {"mask", "state"}),  # no instruction
}
CASES = [(family, method, corruption) for family in FITS for method in sorted(ALL_METHODS)
         for corruption in ("mask", "text", "state", "mask+text", "text+state")]


def test_the_table_covers_the_registry():
    assert set(METHODS) == ALL_METHODS and set(CORRUPTIONS) == {"mask", "text", "state"}


@pytest.mark.parametrize(("family", "method", "corruption"), CASES)
def test_every_family_method_and_corruption_fits_or_is_refused_in_one_line(family, method, corruption):
    methods, corruptions = FITS[family]
    parts = set(corruption.split("+"))
    config_class = PreTrainedConfig.get_choice_class(family)
    sdn = SDNConfig(enable=True, method=method, corruption=corruption)
    if method in methods and parts <= corruptions:
        assert config_class(sdn=sdn).sdn.method == method
        return
    with pytest.raises(SDNConfigError) as caught:
        config_class(sdn=sdn)
    line = caught.value.line()
    assert "\n" not in line
    if method not in methods:  # the method is checked first
        assert line.startswith(f"sdn.method: '{method}' is not available for {family}: it needs ")
        fitting = set(re.search(r"use --policy\.sdn\.method=(\S+)$", line).group(1).split("|"))
        assert fitting == methods
    else:
        assert line.startswith(f"sdn.corruption: '{corruption}' is not available for {family}: it needs ")
        fitting = set(re.search(r"use --policy\.sdn\.corruption=(\S+)$", line).group(1).split("|"))
        assert fitting == corruptions


def test_xvla_without_proprioception_loses_the_state_corruption():
    config_class = PreTrainedConfig.get_choice_class("xvla")
    with pytest.raises(SDNConfigError, match=r"'state' is not available for xvla: .*use_proprio=false; use "
                                             r"--policy\.sdn\.corruption=mask\|text$"):
        config_class(use_proprio=False, sdn=SDNConfig(enable=True, corruption="state"))


@pytest.mark.parametrize("spec", ["blur", "mask+blur", "mask+mask", "mask+", "+text"])
def test_unknown_or_repeated_corruption_parts_are_refused_when_parsed(spec):
    with pytest.raises(SDNConfigError, match=r"^sdn\.corruption: .* is not one of \('mask', 'text', 'state'\)"):
        SDNConfig(corruption=spec)


def test_every_method_appears_in_the_readme_settings_table():
    readme = (Path(__file__).resolve().parents[2] / "README.md").read_text()
    row = next(line for line in readme.splitlines() if line.startswith("| `method` |"))
    named = set(re.findall(r"`([a-z_]+)`", row))
    assert set(METHODS) <= named, f"README's method row lacks {sorted(set(METHODS) - named)}"


def test_methods_declare_their_traits():
    sdn = SDNConfig(num_samples=8)
    counts = {name: method.num_candidates(sdn) for name, method in METHODS.items()}
    assert counts == {"sdn": 8, "cfg": 1, "wng": 1, "acg": 1, "pcd": 8, "best_of_n_random": 8, "density": 8,
                      "masked_input": 1}
    assert [name for name, method in METHODS.items() if method.adaptive] == ["sdn"]
    for name, stages in itertools.product(METHODS, ("full", "grounding", "smoothness")):
        config = SDNConfig(num_samples=8, method=name, stages=stages)
        negatives = name in ("pcd", "masked_input") or (name == "sdn" and stages != "smoothness")
        assert config.uses_negatives == negatives, (name, stages)
