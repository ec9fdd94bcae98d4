"""Simulator envs for closed-loop experiments. Importing this package registers ``--env.type=aloha_fast``
(:mod:`lerobot_sdn.envs.configs`) without importing the simulator; :mod:`lerobot_sdn.envs.aloha_fast` holds
the env itself."""

from lerobot_sdn.envs.configs import AlohaFastEnv

__all__ = ["AlohaFastEnv"]
