"""The masking step on multi-frame streams, with detections injected where a real detector would give them."""

from __future__ import annotations

import logging

import pytest
import torch
from lerobot.processor import TransitionKey
from masking_helpers import ScriptedDetector, ScriptedTracker

from lerobot_sdn.masking import MASKS_MISSING_KEY, MaskingConfig, ObjectMaskingStep
from lerobot_sdn.masking.detection.source import GroundedSam2Source
from lerobot_sdn.masking.detection.tracker import Sam2Tracker
from lerobot_sdn.masking.geometry import dilate
from lerobot_sdn.masking.simulator.source import SimulatorSource

TASK = "put the carrot on the plate"
SIZES = {"top": (48, 64), "wrist": (40, 40)}


def _transition(batch=2, seed=0, task=TASK, sizes=SIZES, extra=None):
    generator = torch.Generator().manual_seed(seed)
    observation = {
        f"observation.images.{camera}": torch.rand(batch, 3, h, w, generator=generator)
        for camera, (h, w) in sizes.items()
    }
    observation["observation.state"] = torch.zeros(batch, 14)
    observation.update(extra or {})
    complementary = {"task": [task] * batch if isinstance(task, str) else task}
    return {TransitionKey.OBSERVATION: observation, TransitionKey.COMPLEMENTARY_DATA: complementary}


def _step(detector, tracker, history=1, **masking):
    config = MaskingConfig(**masking)
    source = GroundedSam2Source(config, "cpu", detector=detector, tracker=tracker)
    return ObjectMaskingStep(
        masking=config, mask_pad_px=3, replan_every=masking.pop("replan_every", 1), history=history, source=source
    )


BOXES = {"carrot": (10.0, 5.0, 20.0, 8.0), "plate": (30.5, 20.2, 63.0, 40.0)}


def test_two_cameras_over_a_stream(masking_models):
    detector = ScriptedDetector(BOXES)
    step = _step(
        detector, Sam2Tracker(str(masking_models.tracker), "cpu"), on_missing_object="smoothness_only"
    )
    for t in range(6):
        transition = _transition(seed=t)
        out = step(transition)
        observation = out[TransitionKey.OBSERVATION]
        for camera, (h, w) in SIZES.items():
            mask = observation[f"observation.sdn_masks.{camera}"]
            assert mask.shape == (2, 1, h, w) and mask.dtype == torch.float32
            assert set(mask.unique().tolist()) <= {0.0, 1.0}
        missing = observation[MASKS_MISSING_KEY]
        assert missing.shape == (2,) and missing.dtype == torch.bool
        assert observation["observation.state"] is transition[TransitionKey.OBSERVATION]["observation.state"]
        assert out[TransitionKey.COMPLEMENTARY_DATA]["task"] == [TASK, TASK]
    assert detector.calls[0] == [("carrot", "plate")] * 4  # 2 cameras x 2 envs, one batched call
    assert step.diagnostics.fresh_masks == 6 and step.diagnostics.episodes == 1


def test_box_masks_on_the_detection_frame_are_padded_by_hand():
    step = _step(ScriptedDetector(BOXES), ScriptedTracker())
    observation = step(_transition())[TransitionKey.OBSERVATION]
    expected = torch.zeros(48, 64)
    expected[2:11, 7:23] = 1  # carrot x 10..20, y 5..8, pad 3
    expected[17:43, 27:64] = 1  # plate x 30.5..63, y 20.2..40: covered pixels 30..62 x 20..39, pad 3, clipped
    for env in range(2):
        assert torch.equal(observation["observation.sdn_masks.top"][env, 0], expected)
    assert observation["observation.sdn_masks.wrist"][0, 0, :, 7:23].any()  # same boxes, clipped to 40x40
    assert observation["observation.sdn_masks.wrist"].shape == (2, 1, 40, 40)


def test_fresh_masks_once_per_replanning_period():
    detector, tracker = ScriptedDetector(BOXES), ScriptedTracker()
    step = _step(detector, tracker, replan_every=3)
    masks = [
        step(_transition(seed=t))[TransitionKey.OBSERVATION]["observation.sdn_masks.top"] for t in range(7)
    ]
    assert len(detector.calls) == 1 and tracker.starts == 4  # call 0: 2 envs x 2 cameras
    assert tracker.updates == 2 * 4  # calls 3 and 6
    assert masks[1] is masks[0] and masks[2] is masks[0] and masks[4] is masks[3]
    assert step.diagnostics.fresh_masks == 3 and step.diagnostics.reused_masks == 4


def test_policies_reading_past_frames_get_fresh_masks_for_each_of_them():
    """With 2 frames read per chunk and a chunk every 4 calls, the chunks at calls 4 and 8 read frames 3-4 and
    7-8: those frames get their own masks, the others hand the last ones on."""
    detector, tracker = ScriptedDetector(BOXES), ScriptedTracker()
    step = _step(detector, tracker, replan_every=4, history=2)
    masks = [
        step(_transition(seed=t))[TransitionKey.OBSERVATION]["observation.sdn_masks.top"] for t in range(9)
    ]
    fresh = [t for t in range(1, 9) if masks[t] is not masks[t - 1]]
    assert fresh == [3, 4, 7, 8]
    assert tracker.updates == 2 * 2 * 4  # 2 envs x 2 cameras at each of calls 3, 4, 7, 8
    assert step.diagnostics.fresh_masks == 5 and step.diagnostics.reused_masks == 4


def test_reset_starts_a_new_episode_and_detects_again():
    detector, tracker = ScriptedDetector(BOXES), ScriptedTracker()
    step = _step(detector, tracker, replan_every=2)
    for t in range(3):
        step(_transition(seed=t))
    step.reset()
    step.reset()  # idempotent before the first call of an episode
    step(_transition(seed=9))
    assert len(detector.calls) == 2 and step.diagnostics.episodes == 2
    step(_transition(seed=10))
    assert tracker.updates == 4  # call 2 of episode 1 only; call 1 of episode 2 reuses


def test_redetect_every():
    detector = ScriptedDetector(BOXES)
    step = _step(detector, ScriptedTracker(), redetect_every=2)
    for t in range(5):
        step(_transition(seed=t))
    assert len(detector.calls) == 3  # replanning steps 0, 2, 4


def test_phrases_from_each_env_task_or_the_override():
    detector = ScriptedDetector(BOXES)
    step = _step(detector, ScriptedTracker())
    step(
        _transition(
            task=["put the carrot on the plate", "insert the peg into the socket"], sizes={"top": (32, 32)}
        )
    )
    assert detector.calls[-1] == [("carrot", "plate"), ("peg", "socket")]
    detector = ScriptedDetector(BOXES)
    step = _step(detector, ScriptedTracker(), phrases=["plate"])
    step(_transition(task="whatever", sizes={"top": (32, 32)}))
    assert detector.calls[-1] == [("plate",), ("plate",)]


def test_no_task_and_no_override_is_an_error():
    step = _step(ScriptedDetector(BOXES), ScriptedTracker())
    transition = _transition()
    transition[TransitionKey.COMPLEMENTARY_DATA] = {}
    with pytest.raises(ValueError, match="masking.phrases"):
        step(transition)


def test_missing_object_smoothness_only(caplog):
    detector, tracker = ScriptedDetector({"carrot": BOXES["carrot"]}), ScriptedTracker()
    step = _step(detector, tracker, on_missing_object="smoothness_only")
    with caplog.at_level(logging.WARNING, logger="lerobot_sdn.masking.step"):
        first = step(_transition())[TransitionKey.OBSERVATION]
        second = step(_transition(seed=1))[TransitionKey.OBSERVATION]
    for observation in (first, second):
        assert observation[MASKS_MISSING_KEY].tolist() == [True, True]
        assert observation["observation.sdn_masks.top"].sum() == 0
        assert observation["observation.sdn_masks.wrist"].sum() == 0
    assert len(detector.calls) == 2  # retried at the next replanning step
    assert step.diagnostics.missing == {"plate": 4} and step.diagnostics.envs_without_masks == 4
    assert sum("'plate' not found" in r.message for r in caplog.records) == 1  # once per episode
    # named as eval_info.json and the videos number episodes: from 0, environment b of the batch is episode b
    assert "(episode_ix 0, as eval_info.json numbers episodes)" in caplog.records[0].message
    detector.boxes["plate"] = BOXES["plate"]  # the object shows up
    third = step(_transition(seed=2))[TransitionKey.OBSERVATION]
    assert (
        third[MASKS_MISSING_KEY].tolist() == [False, False] and third["observation.sdn_masks.top"].sum() > 0
    )
    step(_transition(seed=3))
    assert len(detector.calls) == 3  # found: tracking again, no detection
    step.reset()
    with caplog.at_level(logging.WARNING, logger="lerobot_sdn.masking.step"):
        del detector.boxes["plate"]
        step(_transition(seed=4))
    assert sum("'plate' not found" in r.message for r in caplog.records) == 2  # logged again in episode 2
    assert "(episode_ix 2, as" in caplog.records[-1].message  # the second batch of 2 holds episodes 2 and 3
    step.reset()
    step.first_episode = 7  # lerobot-eval's metrics hook says where the rollout's episodes start in its task
    with caplog.at_level(logging.WARNING, logger="lerobot_sdn.masking.step"):
        step(_transition(seed=5, task=["put the carrot on the plate", "put the plate away"]))
    assert [r.message.split(" in any camera ")[1][:15] for r in caplog.records[-2:]] == [
        "(episode_ix 7, ", "(episode_ix 8, "]  # each environment's own episode


def test_a_timed_step_tells_its_timers_every_call():
    step = _step(ScriptedDetector(BOXES), ScriptedTracker(), replan_every=2)
    times: list[float] = []
    step(_transition())  # untimed
    step.timers.append(times.append)
    for seed in range(3):
        step(_transition(seed=seed))
    assert len(times) == 3 and all(seconds >= 0 for seconds in times)


def test_object_lost_by_the_tracker_counts_as_missing():
    detector, tracker = ScriptedDetector(BOXES), ScriptedTracker()
    step = _step(detector, tracker)
    step(_transition())
    tracker.next_masks = torch.zeros(2, 48, 64, dtype=torch.bool)
    observation = step(_transition(seed=1, sizes={"top": (48, 64)}))[TransitionKey.OBSERVATION]
    assert observation[MASKS_MISSING_KEY].all()
    assert step.diagnostics.missing == {"carrot": 2, "plate": 2}


def test_missing_object_error():
    step = _step(ScriptedDetector({"carrot": BOXES["carrot"]}), ScriptedTracker(), on_missing_object="error")
    with pytest.raises(RuntimeError, match=r"plate.*on_missing_object=smoothness_only"):
        step(_transition())


def test_segmentation_masks_come_from_the_tracker():
    tracker = ScriptedTracker()
    step = _step(ScriptedDetector(BOXES), tracker, mask_type="segmentation")
    step(_transition(sizes={"top": (48, 64)}))
    blob = torch.zeros(2, 48, 64, dtype=torch.bool)
    blob[0, 10, 10] = blob[1, 30, 40] = True
    tracker.next_masks = blob
    observation = step(_transition(seed=1, sizes={"top": (48, 64)}))[TransitionKey.OBSERVATION]
    expected = dilate(blob.any(dim=0), 3).float()
    assert torch.equal(observation["observation.sdn_masks.top"][1, 0], expected)


def test_simulator_source_reads_label_images():
    labels = torch.zeros(2, 1, 16, 20)
    labels[:, :, 2:5, 3:6] = 1  # object 1
    labels[1, :, 10:12, 10:14] = 2  # object 2, env 1 only
    labels[:, :, 0:16, 5:8] = 255  # robot arm across object 1
    step = ObjectMaskingStep(
        masking=MaskingConfig(source="simulator", mask_type="segmentation"), mask_pad_px=1, replan_every=1
    )
    assert isinstance(step.source, SimulatorSource)
    transition = _transition(sizes={"top": (16, 20)}, extra={"observation.sdn_segmentation.top": labels})
    observation = step(transition)[TransitionKey.OBSERVATION]
    assert "observation.sdn_segmentation.top" not in observation
    expected = torch.zeros(2, 16, 20, dtype=torch.bool)
    expected[:, 1:6, 2:7] = True  # object 1 (cols 3..4 left of the robot) grown by 1
    expected[1, 9:13, 9:15] = True
    expected[:, :, 5:8] = False  # robot pixels stay visible
    assert torch.equal(observation["observation.sdn_masks.top"][:, 0].bool(), expected)
    assert observation[MASKS_MISSING_KEY].tolist() == [False, False]


def test_simulator_source_needs_the_label_images():
    step = ObjectMaskingStep(masking=MaskingConfig(source="simulator"), replan_every=1)
    with pytest.raises(KeyError, match="aloha_sdn"):
        step(_transition())
    bad = {
        "observation.sdn_segmentation.top": torch.zeros(2, 1, 8, 8),
        "observation.sdn_segmentation.wrist": torch.zeros(2, 1, 40, 40),
    }
    with pytest.raises(ValueError, match="expected"):
        step(_transition(extra=bad))


def test_bad_inputs_are_errors():
    step = _step(ScriptedDetector(BOXES), ScriptedTracker())
    with pytest.raises(ValueError, match="no camera images"):
        step({TransitionKey.OBSERVATION: {"observation.state": torch.zeros(1, 2)}})
    with pytest.raises(ValueError, match="float"):
        step({TransitionKey.OBSERVATION: {"observation.images.top": torch.zeros(3, 8, 8)}})
    with pytest.raises(ValueError, match="task strings"):
        step(_transition(task=["a cup"]))


def test_config_round_trip():
    step = ObjectMaskingStep(
        masking=MaskingConfig(phrases=["cup"], box_threshold=0.5),
        mask_pad_px=5,
        replan_every=4,
        device="cpu",
    )
    rebuilt = ObjectMaskingStep(**step.get_config())
    assert rebuilt.masking == step.masking and rebuilt.replan_every == 4 and rebuilt.mask_pad_px == 5


def test_real_models_from_the_configured_checkpoints(masking_models):
    config = MaskingConfig(
        detector=str(masking_models.detector),
        tracker=str(masking_models.tracker),
        box_threshold=0.0,
        text_threshold=0.0,
    )
    step = ObjectMaskingStep(masking=config, replan_every=2)
    for t in range(4):
        observation = step(_transition(seed=t))[TransitionKey.OBSERVATION]
        assert observation["observation.sdn_masks.top"].shape == (2, 1, 48, 64)
    counters = step.source.counters
    assert counters.detector_images >= 4  # the first replanning step: 2 envs x 2 cameras, all found
    assert counters.tracker_frames >= 8
