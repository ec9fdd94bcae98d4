"""The gym env of the two-cube TransferCube tasks (``--env.task=AlohaTransferCubeDistractor-v0`` and
``AlohaTransferCubeInstruction-v0`` on ``aloha_fast`` / ``aloha_fast_sdn``).

It is :class:`~lerobot_sdn.envs.aloha_fast.FastAlohaEnv` (same rendering, actions and observations) whose
reset places both cubes (:func:`~lerobot_sdn.envs.two_cubes.cube_poses`) and picks the episode's target cube,
and whose step reports ``info["wrong_object"]``: the other cube was handed over. That ends the episode as a
failure, as a success ends it in gym-aloha, so every episode ends in one of success, ``wrong_object`` or the
time limit. The step also reports which cube was lifted first (``target_lifted_first``,
``other_lifted_first``): which one the policy went for, on the instruction task whether it followed the
instruction, also in episodes that end in neither success nor ``wrong_object``.
"""

from __future__ import annotations

import numpy as np
from gym_aloha.env import AlohaEnv as GymAlohaEnv
from gym_aloha.tasks.sim import BOX_POSE

from lerobot_sdn.envs.aloha_fast import FastAlohaEnv
from lerobot_sdn.envs.configs import CUBE_PLACEHOLDER, check_instruction
from lerobot_sdn.envs.two_cubes import CUBES, TWO_CUBE_TASKS, cube_poses, target_cube

TARGET_ROLE = "target"
DISTRACTOR_ROLE = "distractor"


class TwoCubeAlohaEnv(FastAlohaEnv):
    """The fast ALOHA env on a two-cube task (see the module docstring).

    ``task_description`` is the episode's instruction: for ``transfer_cube_instruction`` the template given at
    construction (``{cube}`` in it) with the episode's target cube filled in at every reset.
    """

    def __init__(self, task: str, *args, **kwargs) -> None:
        if task not in TWO_CUBE_TASKS:
            raise ValueError(f"TwoCubeAlohaEnv: unknown task {task!r}; known: {TWO_CUBE_TASKS}")
        check_instruction(task, kwargs.get("task_description"))
        super().__init__(task, *args, **kwargs)
        self.instruction = self.task_description
        """The instruction template (``{cube}`` is replaced by the target at each reset)."""
        self.target = "red"
        """The current episode's target cube."""

    @property
    def object_roles(self) -> tuple[str, ...]:
        """The role (``target`` / ``distractor``) of each cube in :data:`CUBES` order this episode."""
        return tuple(TARGET_ROLE if cube == self.target else DISTRACTOR_ROLE for cube in CUBES)

    def reset(self, seed: int | None = None, options: dict | None = None):
        # gym-aloha's reset, but placing both cubes; its own reset knows only its two tasks.
        super(GymAlohaEnv, self).reset(seed=seed)
        if seed is not None:
            self._env.task.random.seed(seed)
            self._env.task._random = np.random.RandomState(seed)  # noqa: SLF001 - as gym-aloha's reset
        episode_seed = seed if seed is not None else int(self.np_random.integers(2**32))
        self.target = target_cube(self.task, episode_seed)
        self._env.task.target = self.target
        self.task_description = self.instruction.replace(CUBE_PLACEHOLDER, self.target)
        BOX_POSE[0] = cube_poses(episode_seed)
        raw_obs = self._env.reset()
        return self._format_raw_obs(raw_obs.observation), {"is_success": False, **self._outcome_flags()}

    def step(self, action):
        observation, reward, terminated, truncated, info = super().step(action)
        flags = self._outcome_flags()
        return observation, reward, terminated or flags["wrong_object"], truncated, {**info, **flags}

    def _outcome_flags(self) -> dict[str, bool]:
        task = self._env.task
        return {"wrong_object": task.wrong_object, "target_lifted_first": task.target_lifted_first,
                "other_lifted_first": task.other_lifted_first}
