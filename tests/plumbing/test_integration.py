"""The one table of lerobot patches: installed at import, undone by uninstall, refused on another lerobot, and
listed in the README."""

import importlib
import re
import sys
from pathlib import Path

import pytest
from lerobot.configs.policies import PreTrainedConfig

from lerobot_sdn.plumbing import integration
from lerobot_sdn.policies.common import SDNConfigFields

README = Path(__file__).resolve().parents[2] / "README.md"


def target_of(patch):
    owner = importlib.import_module(patch.module)
    for name in patch.path[:-1]:
        owner = getattr(owner, name)
    return owner, patch.path[-1]


def raw(owner, name):
    return next(cls.__dict__[name] for cls in owner.__mro__ if name in cls.__dict__)


def function(obj):
    return obj.__func__ if isinstance(obj, classmethod) else obj


ALWAYS = [patch for patch in integration.PATCHES if not patch.only_if_loaded]
SDN_TYPES = {"pi0", "pi05", "smolvla", "groot"}


def test_every_patch_holds_the_wrapper_of_lerobots_own_object():
    for patch in ALWAYS:
        owner, name = target_of(patch)
        current = raw(owner, name) if isinstance(owner, type) else getattr(owner, name)
        original = function(current).__sdn_original__
        assert function(original).__module__.split(".")[0] in ("lerobot", "draccus"), patch.target
        for holder in patch.holders:  # those imported (importing lerobot's policy server writes logs/ here)
            if holder in sys.modules:
                assert getattr(sys.modules[holder], name) is current, holder
    assert SDN_TYPES <= set(integration.sdn_policy_types())
    assert all(issubclass(PreTrainedConfig.get_choice_class(t), SDNConfigFields) for t in SDN_TYPES)


def test_uninstall_gives_lerobot_its_own_back_and_install_reapplies():
    before = {patch.target: raw(*target_of(patch)) if isinstance(target_of(patch)[0], type)
              else getattr(*target_of(patch)) for patch in ALWAYS}
    integration.uninstall()
    try:
        for patch in ALWAYS:
            owner, name = target_of(patch)
            restored = raw(owner, name) if isinstance(owner, type) else getattr(owner, name)
            assert restored is function(before[patch.target]).__sdn_original__, patch.target
            assert not hasattr(function(restored), "__sdn_original__")
        for policy_type in SDN_TYPES:
            lerobot_class = PreTrainedConfig.get_choice_class(policy_type)
            assert lerobot_class.__module__ == f"lerobot.policies.{policy_type}.configuration_{policy_type}"
        assert "get_choice_name" not in PreTrainedConfig.__dict__  # inherited from draccus again
    finally:
        integration.install()
    for patch in ALWAYS:
        owner, name = target_of(patch)
        current = raw(owner, name) if isinstance(owner, type) else getattr(owner, name)
        assert function(current).__sdn_original__ is function(before[patch.target]).__sdn_original__
    assert all(issubclass(PreTrainedConfig.get_choice_class(t), SDNConfigFields) for t in SDN_TYPES)
    # lerobot's own class, displaced from its slot, keeps its type name
    from lerobot.policies.pi0.configuration_pi0 import PI0Config as LeRobotPI0Config

    assert LeRobotPI0Config().type == "pi0"


def test_another_lerobot_version_is_refused_before_anything_changes(monkeypatch):
    monkeypatch.setattr(integration, "lerobot_version", lambda: "0.7.0")
    owner, name = target_of(ALWAYS[0])
    current = raw(owner, name)
    with pytest.raises(integration.IntegrationError) as caught:
        integration.install()
    assert "lerobot 0.7.0" in str(caught.value) and ">=0.6.1,<0.7" in str(caught.value)
    assert "pip install" in str(caught.value)
    assert raw(owner, name) is current


def test_an_environment_without_lerobot_is_told_to_install_it(monkeypatch):
    def not_installed(name):
        raise integration.PackageNotFoundError(name)

    monkeypatch.setattr(integration, "version", not_installed)
    with pytest.raises(integration.IntegrationError, match=r"has no lerobot: install it beside the plugin "
                                                           r"\(pip install 'lerobot>=0\.6\.1,<0\.7'\)$"):
        integration.check_lerobot_version()


def test_a_target_lerobot_no_longer_has_is_named(monkeypatch):
    missing = integration.Patch("lerobot.configs.policies:PreTrainedConfig.no_such_method",
                                "lerobot_sdn.plumbing.errors:reports_config_errors", "a test")
    monkeypatch.setattr(integration, "PATCHES", (missing,))
    with pytest.raises(integration.IntegrationError,
                       match=r"has no lerobot\.configs\.policies:PreTrainedConfig\.no_such_method"):
        integration.install()


def test_the_readme_lists_the_table():
    block = re.search(r"<!-- patches:start -->\n(.*?)\n<!-- patches:end -->", README.read_text(), re.S)
    assert block is not None and block.group(1) == integration.markdown_table()
    for patch in (*integration.PATCHES, integration.REGISTRY_SLOTS):
        assert f"`{patch.target}`" in block.group(1)


def test_lerobot_eval_imported_after_the_plugin_gets_the_same_patches_as_its_console_script():
    """A Python caller (or a shard of lerobot-sdn-compare) imports the plugin first, then lerobot-eval's module:
    the patches that wait for that module apply when it is imported, so eval_info.json gets sdn_metrics."""
    import json
    import os
    import subprocess

    probe = (
        "import json, sys\n"
        "import lerobot_sdn\n"
        "assert 'lerobot.scripts.lerobot_eval' not in sys.modules\n"
        "from lerobot.scripts import lerobot_eval\n"
        "from lerobot_sdn.plumbing.integration import PATCHES\n"
        "print(json.dumps({p.target: hasattr(getattr(lerobot_eval, p.path[-1]), '__sdn_original__')\n"
        "                  for p in PATCHES if p.module == 'lerobot.scripts.lerobot_eval'}))\n"
    )
    done = subprocess.run([sys.executable, "-c", probe], capture_output=True, text=True, timeout=300,
                          env={**os.environ, "OMP_NUM_THREADS": "1", "HF_HUB_OFFLINE": "1"})
    assert done.returncode == 0, done.stderr[-3000:]
    patched = json.loads(done.stdout.strip().splitlines()[-1])
    assert patched == {"lerobot.scripts.lerobot_eval:rollout": True, "lerobot.scripts.lerobot_eval:eval_policy_all": True,
                       "lerobot.scripts.lerobot_eval:eval_main": True}
