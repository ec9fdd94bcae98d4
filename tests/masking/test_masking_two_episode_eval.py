"""lerobot-eval's own loop (eval_policy -> rollout) over two episodes: the policy's reset starts a new
masking episode, so the objects are detected again at the first step of episode 2 and tracked at each
replanning step."""

from __future__ import annotations

import gymnasium as gym
import lerobot.scripts.lerobot_eval as lerobot_eval
import numpy as np
import pytest
import torch
from lerobot.policies.pretrained import PreTrainedPolicy
from masking_helpers import ScriptedDetector, ScriptedTracker, sdn_with_masking
from masking_processors import save_checkpoint_processors

from lerobot_sdn.masking import (
    MASKS_MISSING_KEY,
    MaskingConfig,
    notify_episode_start,
)
from lerobot_sdn.masking.detection.source import GroundedSam2Source
from lerobot_sdn.plumbing import integration
from lerobot_sdn.policies import PI0Config

EPISODE_LENGTH = 7
N_ACTION_STEPS = 3


class ToyEnv(gym.Env):
    """One 24x32 camera and a 2-d state, like gym-aloha's ``pixels_agent_pos`` observations."""

    task = task_description = "put the carrot on the plate"
    metadata = {"render_fps": 10}

    def __init__(self):
        self.observation_space = gym.spaces.Dict(
            {
                "pixels": gym.spaces.Dict({"top": gym.spaces.Box(0, 255, (24, 32, 3), np.uint8)}),
                "agent_pos": gym.spaces.Box(-10, 10, (2,), np.float64),
            }
        )
        self.action_space = gym.spaces.Box(-1, 1, (2,), np.float32)

    def _observation(self):
        return {
            "pixels": {"top": self.np_random.integers(0, 256, (24, 32, 3), dtype=np.uint8)},
            "agent_pos": np.zeros(2),
        }

    def reset(self, seed=None, options=None):
        super().reset(seed=seed)
        return self._observation(), {}

    def step(self, action):
        return self._observation(), 0.0, False, False, {"is_success": False}


class ToyPolicy(PreTrainedPolicy):
    """A select_action policy with an action queue, whose reset announces the episode start as the SDN
    policies do."""

    config_class = PI0Config
    name = "toy"

    def __init__(self, config):
        super().__init__(config)
        self.anchor = torch.nn.Parameter(torch.zeros(1))
        self.queue: list[torch.Tensor] = []
        self.replans: list[tuple[int, bool]] = []
        self.episode = -1

    def reset(self):
        self.queue = []
        self.episode += 1
        notify_episode_start(self.config.sdn)

    def select_action(self, batch):
        if not self.queue:
            self.replans.append((self.episode, bool(batch[MASKS_MISSING_KEY].any())))
            assert batch["observation.sdn_masks.top"].shape == (1, 1, 24, 32)
            self.queue = [torch.zeros(1, 2)] * self.config.n_action_steps
        return self.queue.pop()

    def predict_action_chunk(self, batch, **kwargs):
        raise NotImplementedError

    def forward(self, batch):
        raise NotImplementedError

    def get_optim_params(self):
        return self.parameters()


@pytest.fixture
def hooks():
    # the plugin's import installed it; a test before this one may have given lerobot its function back
    integration.install(["lerobot.policies.factory:make_pre_post_processors"])


def test_two_episodes_detect_again(tmp_path, hooks):
    config = PI0Config(
        device="cpu", n_action_steps=N_ACTION_STEPS, chunk_size=10, sdn=sdn_with_masking(MaskingConfig())
    )
    preprocessor, postprocessor = lerobot_eval.make_pre_post_processors(
        policy_cfg=config, pretrained_path=str(save_checkpoint_processors(tmp_path / "checkpoint"))
    )
    detector = ScriptedDetector({"carrot": (2.0, 2.0, 8.0, 8.0), "plate": (10.0, 10.0, 30.0, 20.0)})
    tracker = ScriptedTracker()
    step = preprocessor.masking_step
    step.source = GroundedSam2Source(step.masking, "cpu", detector=detector, tracker=tracker)
    assert step.replan_every == N_ACTION_STEPS

    env = gym.vector.SyncVectorEnv([lambda: gym.wrappers.TimeLimit(ToyEnv(), EPISODE_LENGTH)])
    empty = lerobot_eval.PolicyProcessorPipeline(steps=[])
    policy = ToyPolicy(config)
    with torch.no_grad():
        lerobot_eval.eval_policy(
            env, policy, empty, empty, preprocessor, postprocessor, n_episodes=2, start_seed=0
        )
    env.close()

    assert policy.replans == [(0, False), (0, False), (0, False), (1, False), (1, False), (1, False)]
    assert len(detector.calls) == 2  # the first step of each episode
    assert detector.calls[1] == [("carrot", "plate")]
    assert tracker.starts == 2 and tracker.updates == 4  # steps 3 and 6 of each episode
    assert step.diagnostics.episodes == 2 and step.diagnostics.fresh_masks == 6
    assert step.diagnostics.reused_masks == 2 * (EPISODE_LENGTH - 3)
