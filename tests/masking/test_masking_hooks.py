"""The run-time steps patch reaches the CLIs' by-name imports of make_pre_post_processors."""

import sys
import types

import lerobot.policies
import lerobot.policies.factory
import lerobot.rollout.context
import lerobot.scripts.lerobot_eval
import pytest
from lerobot.policies.rtc.configuration_rtc import RTCConfig
from masking_helpers import sdn_with_masking
from masking_processors import save_checkpoint_processors

from lerobot_sdn.masking import MaskingConfig, MaskingPipeline
from lerobot_sdn.masking.pipeline import policy_replan_every
from lerobot_sdn.plumbing import integration
from lerobot_sdn.policies import PI0Config

PATCH = "lerobot.policies.factory:make_pre_post_processors"
CALL_SITES = ("lerobot.policies.factory", *next(p for p in integration.PATCHES if p.target == PATCH).holders)

# The plugin installs the hooks when it is imported (by this file's imports), so lerobot's function is the one
# the installed wrapper wraps.
_CURRENT = lerobot.policies.factory.make_pre_post_processors
ORIGINAL = getattr(_CURRENT, "__sdn_original__", _CURRENT)
SERVER = "lerobot.async_inference.policy_server"


@pytest.fixture
def hooks(monkeypatch):
    # The real policy server needs grpc; a stand-in holding the by-name import is what the hook rebinds.
    server = types.ModuleType(SERVER)
    server.make_pre_post_processors = ORIGINAL
    monkeypatch.setitem(sys.modules, SERVER, server)
    integration.uninstall([PATCH])  # start from lerobot's own bindings
    installed = integration.install([PATCH])
    yield installed
    integration.uninstall([PATCH])
    monkeypatch.undo()  # the real policy server module (if imported) back before re-binding
    integration.install([PATCH])  # as the plugin's import left them, for the tests that follow


def test_rebinds_every_call_site_and_is_idempotent(hooks):
    assert hooks == [PATCH]
    wrapper = lerobot.scripts.lerobot_eval.make_pre_post_processors
    assert wrapper is not ORIGINAL
    for name in CALL_SITES:
        assert sys.modules[name].make_pre_post_processors is wrapper
    assert integration.install([PATCH]) == [PATCH]
    for name in CALL_SITES:
        assert sys.modules[name].make_pre_post_processors is wrapper
    assert lerobot.rollout.context.make_pre_post_processors is wrapper
    later = {}
    exec("from lerobot.policies import make_pre_post_processors", later)  # a module imported after the plugin
    assert later["make_pre_post_processors"] is wrapper


def test_uninstall_restores_lerobot(hooks):
    integration.uninstall([PATCH])
    for name in CALL_SITES:
        assert sys.modules[name].make_pre_post_processors is ORIGINAL


def test_conflicting_rebinding_is_an_error(hooks, monkeypatch):
    monkeypatch.setattr(lerobot.rollout.context, "make_pre_post_processors", lambda *a, **k: None)
    with pytest.raises(RuntimeError, match="another plugin"):
        integration.install([PATCH])


def _policy_config(**sdn_kwargs):
    masking = sdn_kwargs.pop("masking", MaskingConfig(source="simulator"))
    return PI0Config(
        device="cpu", n_action_steps=10, chunk_size=50, sdn=sdn_with_masking(masking, **sdn_kwargs)
    )


def _build(tmp_path, policy_config):
    checkpoint = save_checkpoint_processors(tmp_path / "checkpoint")
    return lerobot.scripts.lerobot_eval.make_pre_post_processors(
        policy_cfg=policy_config,
        pretrained_path=str(checkpoint),
        preprocessor_overrides={"device_processor": {"device": "cpu"}},
    )


def test_eval_gets_the_step_when_sdn_masks(hooks, tmp_path):
    config = _policy_config()
    preprocessor, postprocessor = _build(tmp_path, config)
    assert isinstance(preprocessor, MaskingPipeline)
    step = preprocessor.masking_step
    assert preprocessor.steps.index(step) == 2  # rename, to_batch, masking, ...
    assert step.replan_every == 10 and step.device == "cpu"
    assert step.masking is config.sdn.masking
    assert len(postprocessor.steps) == 0


@pytest.mark.parametrize(
    "sdn_kwargs",
    [
        {"enable": False},
        {"corruption": "text"},
        {"stages": "smoothness"},
        {"masking": MaskingConfig(source="observation")},
    ],
)
def test_no_step_without_sdn_mask_grounding(hooks, tmp_path, sdn_kwargs):
    config = _policy_config(**{k: v for k, v in sdn_kwargs.items() if k != "enable"})
    config.sdn.enable = sdn_kwargs.get("enable", True)
    preprocessor, _ = _build(tmp_path, config)
    assert not isinstance(preprocessor, MaskingPipeline)
    assert len(preprocessor.steps) == 4


def test_replanning_period_of_the_policy():
    config = _policy_config()
    assert policy_replan_every(config) == 10
    config.rtc_config = RTCConfig(enabled=True)
    assert policy_replan_every(config) == 1
    with pytest.raises(ValueError, match="replan_every"):
        policy_replan_every(types.SimpleNamespace(n_action_steps=None))
