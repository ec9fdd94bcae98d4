"""Write an SDN policy's steps next to the dataset that a rollout records."""

from __future__ import annotations

import threading
import time
from pathlib import Path
from typing import Any

from lerobot.datasets import LeRobotDataset

from lerobot_sdn.core.step import SDNStep
from lerobot_sdn.recording.steps import STEPS_FILE, record_line, step_record


class DatasetStepRecorder:
    """A policy step listener that appends each step to ``<dataset root>/sdn/steps.jsonl``.

    The episode and frame index come from the dataset's episode buffer at the moment the step finishes, so the
    recorder must watch the dataset that the running strategy adds frames to. lerobot starts a fresh buffer for
    every episode and every re-recorded attempt, which is how attempts are told apart.
    """

    def __init__(self, dataset: LeRobotDataset) -> None:
        self._dataset = dataset
        self.path = Path(dataset.root) / STEPS_FILE
        self.path.parent.mkdir(parents=True, exist_ok=True)
        self._file = self.path.open("a")
        self._lock = threading.Lock()  # RTC steps run in its background thread, close() in the main one
        self._buffer: dict | None = None  # the episode buffer of the previous step (held: identity, not id())
        self._episode = -1
        self._attempt = 0

    def __call__(self, step: SDNStep) -> None:
        buffer = self._dataset.writer.episode_buffer
        frames = 0 if buffer is None else buffer.get("size")
        if frames is None:
            # save_episode is writing this buffer out (it pops "size"): the episode is over and its
            # successor has not started, so nothing this step computes is executed in the dataset
            return
        episode = self._dataset.meta.total_episodes
        if buffer is not self._buffer:
            self._attempt = self._attempt + 1 if episode == self._episode else 0
            self._buffer, self._episode = buffer, episode
        record = step_record(step, episode_index=episode, attempt=self._attempt, frame_index=frames,
                             wall_time=time.time())
        with self._lock:
            self._file.write(record_line(record))
            self._file.flush()  # a crashed run keeps the steps of what it recorded

    def close(self) -> None:
        """Stop writing; later steps raise."""
        with self._lock:
            self._file.close()


def record_sdn_steps(policy: Any, dataset: LeRobotDataset) -> DatasetStepRecorder:
    """Start recording the SDN steps of ``policy`` (an SDN-enabled lerobot policy) beside ``dataset``."""
    if not getattr(policy, "sdn_enabled", False):
        raise ValueError(f"{type(policy).__name__} does not run SDN: load a pi0/pi05/smolvla checkpoint with "
                         "--policy.sdn.enable=true to record SDN steps")
    recorder = DatasetStepRecorder(dataset)
    policy.sdn_step_listeners.append(recorder)
    return recorder
