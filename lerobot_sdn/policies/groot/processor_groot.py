"""lerobot's GR00T processors, plus SDN's run-time step that keeps the raw cameras for negative observations.

lerobot's GR00T preprocessor packs the cameras into a video, VLM-encodes them with the instruction and drops
the raw images, so nothing after it can zero-fill object pixels or hide the instruction. With SDN enabled, an
inference preprocessor gets one more step right before lerobot's pack step (after the object-masking step,
which sits right after the batch step): it puts the float cameras and a handle on lerobot's own pack and
VLM-encode steps into the batch (``GrootSDNInputs``), from which the GR00T adapter encodes real and negative
observations.

The step exists only in memory (:mod:`lerobot_sdn.plumbing.runtime_steps`): it is never added to a training
preprocessor (which lerobot-train saves into every checkpoint), and the pipeline that holds it saves itself
without it. :class:`~lerobot_sdn.policies.groot.configuration_groot.GrootConfig` asks for it wherever a CLI
builds a preprocessor. lerobot's factory finds :func:`make_groot_pre_post_processors` here by its naming
convention for new processors; it is lerobot's own.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any

from lerobot.configs.types import PipelineFeatureType, PolicyFeature
from lerobot.policies.groot import processor_groot as lerobot_groot_processors
from lerobot.policies.groot.processor_groot import GrootN17PackInputsStep, GrootN17VLMEncodeStep
from lerobot.processor import DataProcessorPipeline, ProcessorStep, TransitionKey
from lerobot.processor.converters import create_transition
from lerobot.utils.constants import OBS_IMAGES
from torch import Tensor

from lerobot_sdn.adapters.groot import SDN_GROOT_INPUTS, GrootSDNInputs
from lerobot_sdn.plumbing.runtime_steps import RuntimeStep, insert_runtime_step

VLM_INPUTS = ("input_ids", "attention_mask", "pixel_values", "image_grid_thw", "mm_token_type_ids",
              "pixel_values_videos", "video_grid_thw")
"""What lerobot's VLM-encode step writes and its GR00T model reads."""


@dataclass
class GrootObservationEncoder:
    """lerobot's pack and VLM-encode steps of one preprocessor, applied to cameras and instructions only.

    Without state or action, the pack step only builds the video and the (formalised) instruction, so calling
    it leaves its state cache, which the action decoder reads, untouched.
    """

    pack: GrootN17PackInputsStep
    encode: GrootN17VLMEncodeStep

    def __call__(self, cameras: dict[str, Tensor], instructions: list[str]) -> dict[str, Tensor]:
        transition = create_transition(observation=dict(cameras),
                                       complementary_data={"task": list(instructions)})
        encoded = self.encode(self.pack(transition))[TransitionKey.COMPLEMENTARY_DATA]
        return {key: encoded[key] for key in VLM_INPUTS if key in encoded}


@dataclass
class KeepCamerasStep(RuntimeStep, ProcessorStep):
    """Puts :class:`GrootSDNInputs` (the float cameras and the encoder) into the complementary data.

    Run-time only, hence unregistered: it holds live processor steps and is never saved.
    """

    encoder: GrootObservationEncoder

    def __call__(self, transition: dict) -> dict:
        observation = transition.get(TransitionKey.OBSERVATION) or {}
        cameras = {key: value for key, value in observation.items() if key.startswith(f"{OBS_IMAGES}.")}
        if not cameras:
            raise ValueError(f"SDN on GR00T negates camera images, and the observation has none under "
                             f"{OBS_IMAGES}.<camera>: {sorted(observation)}")
        complementary = dict(transition.get(TransitionKey.COMPLEMENTARY_DATA) or {})
        complementary[SDN_GROOT_INPUTS] = GrootSDNInputs(cameras, self.encoder)
        return {**transition, TransitionKey.COMPLEMENTARY_DATA: complementary}

    def transform_features(
        self, features: dict[PipelineFeatureType, dict[str, PolicyFeature]]
    ) -> dict[PipelineFeatureType, dict[str, PolicyFeature]]:
        return features


def _only(steps: list[ProcessorStep], cls: type) -> ProcessorStep:
    found = [step for step in steps if isinstance(step, cls)]
    if len(found) != 1:
        raise ValueError(f"SDN on GR00T expects one {cls.__name__} in the preprocessor, found {len(found)}: "
                         f"{[type(step).__name__ for step in steps]}")
    return found[0]


def with_sdn_inputs(preprocessor: DataProcessorPipeline, config: Any) -> DataProcessorPipeline:
    """``preprocessor`` with :class:`KeepCamerasStep` before lerobot's pack step when ``config`` enables SDN
    and the preprocessor is for inference (lerobot built it without dataset metadata)."""
    sdn = getattr(config, "sdn", None)
    if sdn is None or not sdn.enable:
        return preprocessor
    pack = _only(preprocessor.steps, GrootN17PackInputsStep)
    if pack.training:
        return preprocessor
    encoder = GrootObservationEncoder(pack, _only(preprocessor.steps, GrootN17VLMEncodeStep))
    return insert_runtime_step(preprocessor, preprocessor.steps.index(pack), KeepCamerasStep(encoder))


def make_groot_pre_post_processors(config: Any, dataset_stats: Any = None, dataset_meta: Any = None):
    """lerobot's ``make_groot_pre_post_processors``, looked up when called (so that what wraps it applies)."""
    return lerobot_groot_processors.make_groot_pre_post_processors(
        config, dataset_stats=dataset_stats, dataset_meta=dataset_meta)
