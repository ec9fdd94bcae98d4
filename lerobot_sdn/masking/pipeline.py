"""Putting the masking step into a policy preprocessor at run time, never into a saved checkpoint.

A saved ``policy_preprocessor.json`` that named ``sdn_object_masking`` could not be loaded by lerobot without
this plugin, so the step lives only in memory: ``insert_masking_step`` returns a ``MaskingPipeline``, a
``PolicyProcessorPipeline`` whose ``save_pretrained`` / ``push_to_hub`` write the pipeline as it was before
the insertion.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any

import torch
from lerobot.processor import AddBatchDimensionProcessorStep, DataProcessorPipeline

from lerobot_sdn.masking.episodes import register_for_episodes
from lerobot_sdn.masking.step import ObjectMaskingStep


@dataclass
class MaskingPipeline(DataProcessorPipeline):
    """A policy preprocessor holding a run-time ``ObjectMaskingStep``; it serialises without that step."""

    def persistent(self) -> DataProcessorPipeline:
        """The same pipeline without the run-time masking step: what saving writes."""
        return DataProcessorPipeline(
            steps=[step for step in self.steps if not isinstance(step, ObjectMaskingStep)],
            name=self.name,
            to_transition=self.to_transition,
            to_output=self.to_output,
        )

    def get_config(self) -> dict[str, Any]:
        return self.persistent().get_config()

    def state_dict(self) -> dict[str, dict[str, torch.Tensor]]:
        return self.persistent().state_dict()

    @property
    def masking_step(self) -> ObjectMaskingStep:
        return next(step for step in self.steps if isinstance(step, ObjectMaskingStep))


def insert_masking_step(
    preprocessor: DataProcessorPipeline, sdn_config: Any, *, replan_every: int, device: str, history: int = 1
) -> MaskingPipeline:
    """``preprocessor`` with an ``ObjectMaskingStep`` right after its batch step.

    ``sdn_config`` is the policy's ``SDNConfig`` (its ``masking`` and ``mask_pad_px`` are used, and the step
    is reset by ``notify_episode_start(sdn_config)``); ``replan_every`` is the policy's replanning period in
    calls and ``device`` its device, both used unless ``sdn_config.masking`` sets its own; ``history`` the frames
    it reads per chunk (its ``n_obs_steps``).
    """
    masking = getattr(sdn_config, "masking", None)
    if masking is None:
        raise AttributeError(
            "sdn config has no 'masking' field; SDNConfig needs "
            "`masking: MaskingConfig = field(default_factory=MaskingConfig)`"
        )
    if masking.source == "observation":
        raise ValueError(
            "sdn.masking.source='observation': the caller provides the masks, there is no step to insert"
        )
    steps = list(preprocessor.steps)
    if any(isinstance(step, ObjectMaskingStep) for step in steps):
        raise ValueError("the preprocessor already has an SDN masking step")
    batch_steps = [i for i, step in enumerate(steps) if isinstance(step, AddBatchDimensionProcessorStep)]
    if len(batch_steps) != 1:
        raise ValueError(
            f"SDN masking goes right after the preprocessor's batch step (to_batch_processor), where images "
            f"are float (B, 3, H, W) and not yet normalised, tokenised or packed; this preprocessor has "
            f"{len(batch_steps)}: {[type(step).__name__ for step in steps]}"
        )
    step = ObjectMaskingStep(
        masking=masking,
        mask_pad_px=sdn_config.mask_pad_px,
        replan_every=masking.replan_every or replan_every,
        history=history,
        device=masking.device or device,
    )
    register_for_episodes(step, sdn_config)
    steps.insert(batch_steps[0] + 1, step)
    return MaskingPipeline(
        steps=steps,
        name=preprocessor.name,
        to_transition=preprocessor.to_transition,
        to_output=preprocessor.to_output,
        before_step_hooks=list(preprocessor.before_step_hooks),
        after_step_hooks=list(preprocessor.after_step_hooks),
    )
