"""Putting the masking step into a policy preprocessor at run time, never into a saved checkpoint.

A saved ``policy_preprocessor.json`` that named ``sdn_object_masking`` could not be loaded by lerobot without
this plugin, so the step lives only in memory (see :mod:`lerobot_sdn.plumbing.runtime_steps`): ``insert_masking_step``
returns a ``MaskingPipeline``, whose ``save_pretrained`` / ``push_to_hub`` write the pipeline as it was before
the insertion. ``with_masking_step`` is what an SDN policy config asks for when a CLI builds its preprocessor;
``lerobot-train`` builds its own before the plugin loads, and masks are an inference input only.
"""

from __future__ import annotations

from typing import Any

from lerobot.processor import AddBatchDimensionProcessorStep, DataProcessorPipeline

from lerobot_sdn.core.corruption import hides_objects
from lerobot_sdn.masking.episode_starts import register_for_episodes
from lerobot_sdn.masking.step import ObjectMaskingStep
from lerobot_sdn.plumbing.runtime_steps import RuntimeStepsPipeline, insert_runtime_step


class MaskingPipeline(RuntimeStepsPipeline):
    """A policy preprocessor holding a run-time ``ObjectMaskingStep``."""

    @property
    def masking_step(self) -> ObjectMaskingStep:
        return next(step for step in self.steps if isinstance(step, ObjectMaskingStep))


def policy_replan_every(policy_config: Any) -> int:
    """Preprocessor calls per chunk: ``n_action_steps`` for ``select_action``, 1 when RTC asks for a chunk on
    every call."""
    rtc = getattr(policy_config, "rtc_config", None)
    if rtc is not None and getattr(rtc, "enabled", False):
        return 1
    n_action_steps = getattr(policy_config, "n_action_steps", None)
    if not isinstance(n_action_steps, int) or n_action_steps < 1:
        raise ValueError(
            f"{type(policy_config).__name__} has no positive n_action_steps; set "
            "--policy.sdn.masking.replan_every"
        )
    return n_action_steps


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
    return insert_runtime_step(preprocessor, batch_steps[0] + 1, step, MaskingPipeline)


def with_masking_step(preprocessor: DataProcessorPipeline, policy_config: Any) -> DataProcessorPipeline:
    """``preprocessor`` with the masking step when the policy's SDN grounds with object masks that nobody
    else provides (``--policy.sdn.masking.source=observation``: the caller does), else unchanged."""
    sdn = policy_config.sdn
    grounds_on_masks = sdn.enable and sdn.uses_negatives and hides_objects(sdn.corruption)
    if not grounds_on_masks or sdn.masking.source == "observation":
        return preprocessor
    return insert_masking_step(
        preprocessor,
        sdn,
        replan_every=policy_replan_every(policy_config),
        device=str(policy_config.device or "cpu"),
        history=policy_config.n_obs_steps,
    )
