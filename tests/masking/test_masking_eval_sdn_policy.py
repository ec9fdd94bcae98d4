"""In-process lerobot-eval loop with the SDN PI0 policy (tiny offline checkpoint), ``corruption='mask'`` and
ground-truth masks from ``aloha_fast_sdn``: the masks built by the hook-inserted step reach SDN's negative
observation.

This is lerobot-eval's ``eval_main`` minus its argument parsing, which cannot name ``--policy.sdn.masking.*``
until ``SDNConfig`` has the ``masking`` field.
"""

from __future__ import annotations

import lerobot.scripts.lerobot_eval as lerobot_eval
import pytest
import torch
from lerobot.configs.policies import PreTrainedConfig
from lerobot.envs.factory import make_env, make_env_pre_post_processors
from lerobot.policies.factory import make_policy
from masking_helpers import sdn_with_masking

from lerobot_sdn.masking import MaskingConfig, MaskingPipeline
from lerobot_sdn.masking.simulator.labels import AlohaFastSdnEnv
from lerobot_sdn.plumbing import integration

pytest.importorskip("gym_aloha")


@pytest.fixture
def hooks():
    # the plugin's import installed it; a test before this one may have given lerobot its function back
    integration.install(["lerobot.policies.factory:make_pre_post_processors"])


def test_sdn_pi0_zero_fills_simulator_masks(tiny_checkpoints, hooks):
    checkpoint = str(tiny_checkpoints["pi0"])
    policy_config = PreTrainedConfig.from_pretrained(checkpoint)
    policy_config.pretrained_path = checkpoint
    policy_config.device = "cpu"
    policy_config.sdn = sdn_with_masking(
        MaskingConfig(source="simulator"), corruption="mask", num_samples=6, knn_k=3, top_m=2
    )
    env_config = AlohaFastSdnEnv(episode_length=6, observation_height=96, observation_width=128)
    env = make_env(env_config, n_envs=1)[env_config.type][0]
    try:
        policy = make_policy(policy_config, env_cfg=env_config)
        steps = []
        policy.sdn_step_listeners.append(steps.append)
        preprocessor, postprocessor = lerobot_eval.make_pre_post_processors(
            policy_cfg=policy_config,
            pretrained_path=checkpoint,
            preprocessor_overrides={"device_processor": {"device": "cpu"}},
        )
        assert isinstance(preprocessor, MaskingPipeline)
        env_preprocessor, env_postprocessor = make_env_pre_post_processors(env_config, policy_config)
        with torch.no_grad():
            info = lerobot_eval.eval_policy(
                env, policy, env_preprocessor, env_postprocessor, preprocessor, postprocessor, n_episodes=1
            )
    finally:
        env.close()
    assert info["aggregated"]["pc_success"] is not None
    n_action_steps = policy_config.n_action_steps
    assert len(steps) == -(-6 // n_action_steps)  # one SDN step per replanning step
    diagnostics = preprocessor.masking_step.diagnostics
    assert diagnostics.fresh_masks == len(steps) and diagnostics.missing == {}
    # Same noises for both sets: the negatives differ only because the masks hid the peg and socket.
    for step in steps:
        assert step.negatives is not None and not torch.equal(step.negatives, step.positives)
