"""Stock ``--env.type=aloha`` in async vector envs (lerobot-eval's default for a batch): lerobot 0.6.1's
forkserver workers never import gym-aloha; with the plugin they do."""

import gymnasium as gym
import numpy as np
from lerobot.envs.configs import AlohaEnv
from lerobot.envs.factory import make_env


def test_stock_aloha_steps_in_async_workers():
    env = make_env(AlohaEnv(episode_length=5), n_envs=2, use_async_envs=True)["aloha"][0]
    try:
        assert isinstance(env, gym.vector.AsyncVectorEnv)
        observation, _ = env.reset(seed=[0, 1])
        assert observation["agent_pos"].shape == (2, 14)
        observation, *_ = env.step(np.zeros((2, 14), dtype=np.float32))
        assert observation["pixels"]["top"].shape == (2, 480, 640, 3)
    finally:
        env.close()
