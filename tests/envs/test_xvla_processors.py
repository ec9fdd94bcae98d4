"""X-VLA gets lerobot's LIBERO env processors on LIBERO only and its env's own elsewhere (xvla_processors)."""

import lerobot.envs
import lerobot.envs.factory
from lerobot.envs.configs import AlohaEnv, LiberoEnv
from lerobot.policies.pi0.configuration_pi0 import PI0Config
from lerobot.policies.xvla.configuration_xvla import XVLAConfig

import lerobot_sdn  # noqa: F401  (installs the wrapper, as lerobot's CLIs do)
from lerobot_sdn.plumbing import integration


def step_names(pipelines):
    return [[type(step).__name__ for step in pipeline.steps] for pipeline in pipelines]


def test_xvla_keeps_lerobots_libero_processors_on_libero_only():
    make = lerobot.envs.make_env_pre_post_processors
    assert step_names(make(env_cfg=LiberoEnv(), policy_cfg=XVLAConfig())) == [
        ["LiberoProcessorStep", "XVLAImageNetNormalizeProcessorStep", "XVLAAddDomainIdProcessorStep"],
        ["XVLARotation6DToAxisAngleProcessorStep"]]
    assert step_names(make(env_cfg=AlohaEnv(), policy_cfg=XVLAConfig())) == [[], []]  # the env's, as for pi0
    assert step_names(make(env_cfg=AlohaEnv(), policy_cfg=PI0Config())) == [[], []]
    assert step_names(make(env_cfg=LiberoEnv(), policy_cfg=PI0Config())) == [["LiberoProcessorStep"], []]


def test_install_is_idempotent_and_uninstall_restores_lerobots():
    target = "lerobot.envs.factory:make_env_pre_post_processors"
    before = lerobot.envs.factory.make_env_pre_post_processors
    integration.install([target])
    assert lerobot.envs.factory.make_env_pre_post_processors is before
    assert lerobot.envs.make_env_pre_post_processors is before
    integration.uninstall([target])
    try:
        assert lerobot.envs.make_env_pre_post_processors is before.__sdn_original__
        assert lerobot.envs.factory.make_env_pre_post_processors is before.__sdn_original__
    finally:
        integration.install([target])
