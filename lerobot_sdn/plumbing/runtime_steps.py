"""Preprocessor steps that SDN adds when a policy is run, and never saves.

A checkpoint's ``policy_preprocessor.json`` that named a plugin step could not be loaded by lerobot without
the plugin, and some steps hold live objects (models, lerobot's own steps) that have no JSON form. So they
exist only in memory: the policy config says which ones it needs (``add_runtime_steps``, see
:class:`~lerobot_sdn.policies.common.SDNConfigFields`), :func:`with_runtime_steps` asks it wherever a CLI
builds a policy preprocessor (it wraps lerobot's ``make_pre_post_processors``, see
:mod:`lerobot_sdn.plumbing.integration`), and the resulting :class:`RuntimeStepsPipeline` saves itself without them.
"""

from __future__ import annotations

import functools
from collections.abc import Callable
from dataclasses import dataclass
from typing import Any

import torch
from lerobot.processor import DataProcessorPipeline, ProcessorStep


class RuntimeStep:
    """Mixed into a processor step that exists only at run time: saving a pipeline leaves it out."""


@dataclass
class RuntimeStepsPipeline(DataProcessorPipeline):
    """A policy preprocessor holding run-time steps; it serialises without them (``save_pretrained`` and
    ``push_to_hub`` write the pipeline as lerobot built it)."""

    def persistent(self) -> DataProcessorPipeline:
        """The same pipeline without its run-time steps: what saving writes."""
        return DataProcessorPipeline(
            steps=[step for step in self.steps if not isinstance(step, RuntimeStep)],
            name=self.name,
            to_transition=self.to_transition,
            to_output=self.to_output,
        )

    def get_config(self) -> dict[str, Any]:
        return self.persistent().get_config()

    def state_dict(self) -> dict[str, dict[str, torch.Tensor]]:
        return self.persistent().state_dict()


def insert_runtime_step(
    preprocessor: DataProcessorPipeline,
    index: int,
    step: ProcessorStep,
    pipeline_class: type[RuntimeStepsPipeline] = RuntimeStepsPipeline,
) -> RuntimeStepsPipeline:
    """A copy of ``preprocessor`` with ``step`` (a :class:`RuntimeStep`) at ``index``; a pipeline that already
    holds run-time steps keeps its class, any other becomes a ``pipeline_class``."""
    if not isinstance(step, RuntimeStep):
        raise TypeError(f"{type(step).__name__} is not a RuntimeStep, so saving would write it")
    steps = list(preprocessor.steps)
    steps.insert(index, step)
    cls = type(preprocessor) if isinstance(preprocessor, RuntimeStepsPipeline) else pipeline_class
    return cls(
        steps=steps,
        name=preprocessor.name,
        to_transition=preprocessor.to_transition,
        to_output=preprocessor.to_output,
        before_step_hooks=list(preprocessor.before_step_hooks),
        after_step_hooks=list(preprocessor.after_step_hooks),
    )


def with_runtime_steps(make_pre_post_processors: Callable) -> Callable:
    """lerobot's ``make_pre_post_processors`` whose preprocessor gets the run-time steps its policy config
    asks for (configs of lerobot's own classes ask for none)."""

    @functools.wraps(make_pre_post_processors)
    def wrapper(policy_cfg: Any, *args: Any, **kwargs: Any) -> tuple[Any, Any]:
        preprocessor, postprocessor = make_pre_post_processors(policy_cfg, *args, **kwargs)
        add_runtime_steps = getattr(policy_cfg, "add_runtime_steps", None)
        if add_runtime_steps is not None:
            preprocessor = add_runtime_steps(preprocessor)
        return preprocessor, postprocessor

    return wrapper
