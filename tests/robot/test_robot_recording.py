"""The SDN step file: what one record holds, and which records ``load_sdn_steps`` keeps."""

import json
from types import SimpleNamespace

import pytest
import torch
from lerobot.datasets import LeRobotDataset
from lerobot.rollout import BaseStrategyConfig, EpisodicStrategyConfig

from lerobot_sdn.core.config import SDNConfig
from lerobot_sdn.core.selection import SelectionResult
from lerobot_sdn.core.step import SDNStep
from lerobot_sdn.plumbing.errors import SDNConfigError
from lerobot_sdn.recording import STEPS_FILE, DatasetStepRecorder, load_sdn_steps, step_record
from lerobot_sdn.recording.rollout import check_recordable
from lerobot_sdn.recording.steps import record_line

NAN = float("nan")


def one_robot_step(batch=1):
    chunks = torch.arange(batch * 3 * 2 * 1, dtype=torch.float32).reshape(batch, 3, 2, 1)
    selection = SelectionResult(index=torch.tensor([2] * batch), grounding=torch.tensor([[0.5, -1.0, 2.0]] * batch),
                                smoothness=torch.tensor([[NAN, 0.25, 4.0]] * batch),
                                shortlist=torch.tensor([[2, 0]] * batch))
    return SDNStep(chunk=chunks[:, 2], positives=chunks, negatives=None, selection=selection,
                   noise=torch.zeros(batch, 3, 2, 1), seconds=0.125, method="sdn")


def test_a_record_is_the_choice_its_scores_and_the_chosen_chunk():
    record = step_record(one_robot_step(), episode_index=3, attempt=1, frame_index=10, wall_time=7.0)
    assert (record.episode_index, record.attempt, record.frame_index) == (3, 1, 10)
    assert (record.wall_time, record.seconds) == (7.0, 0.125)
    assert (record.method, record.chosen, record.shortlist) == ("sdn", 2, [2, 0])
    assert record.grounding == [0.5, -1.0, 2.0]
    assert record.smoothness == [None, 0.25, 4.0]  # not compared by stage 2: no score, and valid JSON
    assert record.chunk == [[4.0], [5.0]]
    assert json.loads(record_line(record))["smoothness"] == [None, 0.25, 4.0]


def test_a_record_is_for_one_robot():
    with pytest.raises(ValueError, match="batch of 1, got 2"):
        step_record(one_robot_step(batch=2), episode_index=0, attempt=0, frame_index=0, wall_time=0.0)


def test_loading_keeps_the_last_attempt_of_each_saved_episode(tmp_path):
    (tmp_path / "meta").mkdir()
    (tmp_path / "meta" / "info.json").write_text(json.dumps({"total_episodes": 2}))
    # (episode, attempt, frame): episode 1 discarded twice, the second time right after its first step;
    written = [(0, 0, 0), (0, 0, 5), (1, 0, 0), (1, 0, 5), (1, 1, 0), (1, 2, 0), (1, 2, 5), (1, 2, 10),
               (2, 0, 0)]  # episode 2 never saved
    lines = [record_line(step_record(one_robot_step(), episode_index=e, attempt=a, frame_index=f, wall_time=i))
             for i, (e, a, f) in enumerate(written)]
    (tmp_path / STEPS_FILE).parent.mkdir()
    (tmp_path / STEPS_FILE).write_text("".join(lines))
    kept = [(step.episode_index, step.frame_index, step.wall_time) for step in load_sdn_steps(tmp_path)]
    assert kept == [(0, 0, 0.0), (0, 5, 1.0), (1, 0, 5.0), (1, 5, 6.0), (1, 10, 7.0)]


@pytest.mark.parametrize("strategy,sdn,field,message", [
    (BaseStrategyConfig(), SDNConfig(enable=True), "strategy.type", "--strategy.type=base"),
    (EpisodicStrategyConfig(), SDNConfig(), "sdn.enable", "--policy.sdn.enable=true"),
    (EpisodicStrategyConfig(), SDNConfig(enable=True, record_candidates=True), "sdn.record_candidates",
     "only lerobot-eval"),
])
def test_the_recording_rollout_refuses_runs_it_cannot_tie_to_frames(strategy, sdn, field, message):
    with pytest.raises(SDNConfigError, match=message) as caught:
        check_recordable(SimpleNamespace(strategy=strategy, policy=SimpleNamespace(sdn=sdn)))
    assert caught.value.field == field


def test_the_recorder_reads_episode_attempt_and_frame_from_the_dataset_being_recorded(tmp_path):
    features = {"action": {"dtype": "float32", "shape": (2,), "names": ["a", "b"]}}
    dataset = LeRobotDataset.create("local/rollout_steps", fps=10, root=tmp_path / "dataset", features=features,
                                    use_videos=False)
    recorder = DatasetStepRecorder(dataset)

    def frames(count):
        for _ in range(count):
            dataset.add_frame({"action": torch.zeros(2), "task": "t"})

    recorder(one_robot_step())  # episode 0, first attempt
    frames(5)
    recorder(one_robot_step())
    frames(2)
    dataset.clear_episode_buffer()  # the operator discards episode 0 and records it again
    recorder(one_robot_step())
    frames(3)
    size = dataset.writer.episode_buffer.pop("size")  # how save_episode starts; RTC steps run meanwhile
    recorder(one_robot_step())  # computed while the episode is written out: executed in no episode
    dataset.writer.episode_buffer["size"] = size
    dataset.save_episode()
    recorder(one_robot_step())  # episode 1, which is never saved
    dataset.finalize()
    recorder.close()
    written = [json.loads(line) for line in recorder.path.read_text().splitlines()]
    assert [(w["episode_index"], w["attempt"], w["frame_index"]) for w in written] == [
        (0, 0, 0), (0, 0, 5), (0, 1, 0), (1, 0, 0)]
    assert [(s.episode_index, s.attempt, s.frame_index) for s in load_sdn_steps(tmp_path / "dataset")] == [(0, 1, 0)]
