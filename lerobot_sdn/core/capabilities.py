"""What a policy family's adapter can do, so that methods and corruptions can say what they need.

Every adapter declares the :class:`Capability` values it has and, for the ones it lacks, why (the reason the
user reads when a setting needs one). Methods (:mod:`lerobot_sdn.core.methods`) and corruptions
(:mod:`lerobot_sdn.core.corruption`) declare what they require; :func:`refusal` is the one place that turns a
mismatch into an error naming what would fit instead.
"""

from __future__ import annotations

import enum
from collections.abc import Iterable, Mapping
from dataclasses import dataclass, field
from typing import Protocol

from lerobot_sdn.plumbing.errors import SDNConfigError


class Capability(enum.Enum):
    """Something a method or a corruption needs from the policy's adapter."""

    IMAGES = "camera images as input tensors"
    INSTRUCTION = "instruction tokens that can be hidden without hiding anything else"
    STATE = "the proprioceptive state as an input tensor"
    EULER_VELOCITY = "a velocity field integrated by lerobot's Euler loop"
    EXPERT_LAYERS = "the action expert's decoder layers as modules that hooks can change"


@dataclass(frozen=True)
class Capabilities:
    """The capabilities of one policy (its adapter's, narrowed by its config where a setting removes one)."""

    family: str
    """The policy type the user named (``pi0``, ``diffusion``, ...), for messages."""

    have: frozenset[Capability]
    """What the policy can do."""

    missing_because: Mapping[Capability, str] = field(default_factory=dict)
    """Why the policy lacks a capability, where more can be said than that it lacks it."""

    def lacking(self, required: Iterable[Capability]) -> list[Capability]:
        """The capabilities of ``required`` this policy does not have, in declaration order."""
        return [capability for capability in Capability if capability in set(required) - self.have]

    def without(self, capability: Capability, because: str) -> Capabilities:
        """These capabilities less ``capability`` (a config setting that takes it away), with the reason."""
        return Capabilities(self.family, self.have - {capability}, {**self.missing_because, capability: because})

    def reason(self, capability: Capability) -> str:
        """Why ``capability`` is missing, as the user reads it."""
        return self.missing_because.get(capability, f"{self.family} has no {capability.value}")


class Requirement(Protocol):
    """A setting value that needs capabilities: a method or a corruption."""

    name: str
    requires: frozenset[Capability]


def refusal(field_name: str, value: Requirement, choices: Iterable[Requirement],
            capabilities: Capabilities) -> SDNConfigError | None:
    """The error for setting ``field_name`` (``sdn.method``, ``sdn.corruption``) to ``value`` on a policy with
    ``capabilities``, or ``None`` when it fits. The error names what ``value`` needs that the policy lacks and
    every one of ``choices`` that would fit instead."""
    lacking = capabilities.lacking(value.requires)
    if not lacking:
        return None
    needs = "; ".join(f"it needs {capability.value}, and {capabilities.reason(capability)}" for capability in lacking)
    fitting = [choice.name for choice in choices if not capabilities.lacking(choice.requires)]
    return SDNConfigError(field_name, f"{value.name!r} is not available for {capabilities.family}: {needs}",
                          f"use --policy.{field_name}={'|'.join(fitting)}")
