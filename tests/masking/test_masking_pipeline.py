"""Inserting the step at run time: position, running the pipeline, never saved, episode notification."""

import json

import pytest
import torch
from lerobot.processor import AddBatchDimensionProcessorStep, PolicyProcessorPipeline
from masking_helpers import sdn_with_masking
from masking_processors import PREPROCESSOR_JSON, make_preprocessor

from lerobot_sdn.masking import (
    MASKS_MISSING_KEY,
    MaskingConfig,
    MaskingPipeline,
    ObjectMaskingStep,
    insert_masking_step,
    notify_episode_start,
)


def _simulator_sdn(**masking):
    return sdn_with_masking(MaskingConfig(source="simulator", **masking))


def _frame():
    """One env's batch as lerobot-eval builds it (images already batched by the vector env)."""
    labels = torch.zeros(1, 1, 8, 10)
    labels[0, 0, 2:4, 2:4] = 1
    return {
        "observation.images.top": torch.rand(1, 3, 8, 10),
        "observation.state": torch.tensor([[3.0, 6.0]]),
        "observation.sdn_segmentation.top": labels,
        "task": ["insertion"],
    }


def test_inserted_right_after_the_batch_step_and_runs():
    preprocessor = make_preprocessor()
    pipeline = insert_masking_step(preprocessor, _simulator_sdn(), replan_every=5, device="cpu")
    assert isinstance(pipeline, MaskingPipeline)
    names = [type(step).__name__ for step in pipeline.steps]
    assert names == [
        "RenameObservationsProcessorStep",
        "AddBatchDimensionProcessorStep",
        "ObjectMaskingStep",
        "DeviceProcessorStep",
        "NormalizerProcessorStep",
    ]
    assert pipeline.masking_step.replan_every == 5 and pipeline.masking_step.mask_pad_px == 3
    assert len(preprocessor.steps) == 4  # the original pipeline is untouched
    batch = pipeline(_frame())
    assert batch["observation.sdn_masks.top"].shape == (1, 1, 8, 10)
    expected = torch.zeros(8, 10)
    expected[0:7, 0:7] = 1  # the 2x2 object at rows/cols 2..3 grown by sdn.mask_pad_px=3
    assert torch.equal(batch["observation.sdn_masks.top"][0, 0], expected)
    assert "observation.sdn_segmentation.top" not in batch
    assert batch[MASKS_MISSING_KEY].tolist() == [False]
    torch.testing.assert_close(batch["observation.state"], torch.tensor([[1.0, 1.0]]))  # normalised after


def test_masking_overrides_policy_cadence_and_device():
    # masking.device is the detector's and tracker's (the simulator's masks need none); they load on first use
    pipeline = insert_masking_step(
        make_preprocessor(), sdn_with_masking(MaskingConfig(replan_every=2, device="meta")), replan_every=5,
        device="cpu"
    )
    assert pipeline.masking_step.replan_every == 2 and pipeline.masking_step.device == "meta"


def test_saved_pipeline_has_no_masking_step(tmp_path):
    original = make_preprocessor()
    pipeline = insert_masking_step(original, _simulator_sdn(), replan_every=1, device="cpu")
    original.save_pretrained(tmp_path / "original", config_filename=PREPROCESSOR_JSON)
    pipeline.save_pretrained(tmp_path / "masked", config_filename=PREPROCESSOR_JSON)
    pipeline.save_pretrained(tmp_path / "hub_path")  # the HubMixin path push_to_hub takes
    saved = (tmp_path / "masked" / PREPROCESSOR_JSON).read_text()
    assert "sdn_object_masking" not in saved
    assert json.loads(saved) == json.loads((tmp_path / "original" / PREPROCESSOR_JSON).read_text())
    assert sorted(p.name for p in (tmp_path / "masked").iterdir()) == sorted(
        p.name for p in (tmp_path / "original").iterdir()
    )
    assert "sdn_object_masking" not in (tmp_path / "hub_path" / "policy_preprocessor.json").read_text()
    reloaded = PolicyProcessorPipeline.from_pretrained(tmp_path / "masked", config_filename=PREPROCESSOR_JSON)
    assert [type(s) for s in reloaded.steps] == [type(s) for s in original.steps]


def test_insertion_errors():
    with pytest.raises(ValueError, match="batch step"):
        insert_masking_step(PolicyProcessorPipeline(steps=[]), _simulator_sdn(), replan_every=1, device="cpu")
    twice = PolicyProcessorPipeline(
        steps=[AddBatchDimensionProcessorStep(), AddBatchDimensionProcessorStep()]
    )
    with pytest.raises(ValueError, match="has 2"):
        insert_masking_step(twice, _simulator_sdn(), replan_every=1, device="cpu")
    pipeline = insert_masking_step(make_preprocessor(), _simulator_sdn(), replan_every=1, device="cpu")
    with pytest.raises(ValueError, match="already"):
        insert_masking_step(pipeline, _simulator_sdn(), replan_every=1, device="cpu")
    with pytest.raises(ValueError, match="caller provides"):
        insert_masking_step(
            make_preprocessor(),
            sdn_with_masking(MaskingConfig(source="observation")),
            replan_every=1,
            device="cpu",
        )


def test_notify_episode_start_resets_the_steps_of_that_sdn_config():
    sdn, other = _simulator_sdn(), _simulator_sdn()
    pipeline = insert_masking_step(make_preprocessor(), sdn, replan_every=3, device="cpu")
    bystander = insert_masking_step(make_preprocessor(), other, replan_every=3, device="cpu")
    for _ in range(2):
        pipeline(_frame())
        bystander(_frame())
    assert notify_episode_start(sdn) == 1
    pipeline(_frame())
    bystander(_frame())
    assert (
        pipeline.masking_step.diagnostics.episodes == 2 and pipeline.masking_step.diagnostics.fresh_masks == 2
    )
    assert bystander.masking_step.diagnostics.episodes == 1
    assert notify_episode_start(_simulator_sdn()) == 0


def test_pipeline_reset_resets_the_step():
    pipeline = insert_masking_step(make_preprocessor(), _simulator_sdn(), replan_every=10, device="cpu")
    pipeline(_frame())
    pipeline.reset()  # what lerobot-rollout's inference engines call at an episode start
    pipeline(_frame())
    step = pipeline.masking_step
    assert isinstance(step, ObjectMaskingStep) and step.diagnostics.fresh_masks == 2
