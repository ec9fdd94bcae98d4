"""Stock ``--env.type=aloha`` in async vector envs (lerobot-eval's default for a batch): lerobot 0.6.1's
forkserver workers never import gym-aloha, and gym-aloha has no ``task_description``, whose probe by
lerobot-eval shuts an async worker down; with the plugin both work."""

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
        # what lerobot-eval asks before every step; a sync env raises and lerobot falls back to ``task``
        assert list(env.call("task_description")) == list(env.call("task")) == ["insertion", "insertion"]
        observation, *_ = env.step(np.zeros((2, 14), dtype=np.float32))
        assert observation["pixels"]["top"].shape == (2, 480, 640, 3)
    finally:
        env.close()
