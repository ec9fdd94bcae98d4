"""The arms of a comparison, as ``--arms`` spells them: ``base,sdn,sdn:num_samples=24,best_of_n_random``.

An arm is ``base`` (the policy alone: ``--policy.sdn.enable=false``, lerobot's own sampler) or a method of
``--policy.sdn.method`` with optional overrides of its ``--policy.sdn.*`` settings after colons
(``sdn:num_samples=24:knn_k=8``). Each arm becomes the lerobot-eval flags it adds to the command's own; the
method names and setting values are checked where lerobot parses them (:class:`~lerobot_sdn.core.config.SDNConfig`),
so that the names and ranges have one owner. Pure: no lerobot import.
"""

from __future__ import annotations

import re
from dataclasses import dataclass, field

from lerobot_sdn.plumbing.errors import SDNConfigError

BASE = "base"
SDN_FLAG = "--policy.sdn."
SET_BY_THE_ARM = ("enable", "method")
"""Settings each arm sets itself."""

ARMS_HELP = ("an arm is base (the policy alone) or a --policy.sdn.method with optional :key=value overrides of "
             "its --policy.sdn.* settings, e.g. --arms=base,sdn,sdn:num_samples=24,best_of_n_random")


@dataclass(frozen=True)
class Arm:
    """One arm of the comparison."""

    label: str
    """How ``--arms`` spelled it; the report's row name."""

    method: str | None
    """``--policy.sdn.method``, ``None`` for ``base``."""

    overrides: dict[str, str] = field(default_factory=dict)
    """``--policy.sdn.<key>=<value>`` settings of this arm, over the command's own ``--policy.sdn.*`` flags."""

    @property
    def folder(self) -> str:
        """The arm's folder name: its label with every character but letters, digits, ``.``, ``_`` and ``-`` as
        ``_`` (``sdn:num_samples=24`` -> ``sdn_num_samples_24``)."""
        return re.sub(r"[^A-Za-z0-9._-]", "_", self.label)

    def flags(self, shared_sdn: dict[str, str]) -> list[str]:
        """The ``--policy.sdn.*`` flags of this arm: ``shared_sdn`` (the command's own, for every arm with a
        method) under its overrides; ``base`` turns SDN off and takes none of them."""
        if self.method is None:
            return [f"{SDN_FLAG}enable=false"]
        settings = {**shared_sdn, **self.overrides}
        return [f"{SDN_FLAG}enable=true", f"{SDN_FLAG}method={self.method}",
                *(f"{SDN_FLAG}{key}={value}" for key, value in settings.items())]


def _arm_error(label: str, problem: str) -> SDNConfigError:
    return SDNConfigError(f"--arms {label}", problem, ARMS_HELP)


def split_top_level(text: str, separator: str) -> list[str]:
    """``text`` split at ``separator`` outside brackets, so that list values (``ignore_action_dims=[6,13]``)
    stay whole."""
    pieces, depth, current = [], 0, ""
    for char in text:
        depth += (char in "[{(") - (char in "]})")
        if char == separator and depth == 0:
            pieces.append(current)
            current = ""
        else:
            current += char
    return [*pieces, current]


def parse_arm(label: str) -> Arm:
    """One arm of ``--arms``; :class:`SDNConfigError` naming it when it is not ``base`` or
    ``<method>[:key=value ...]``."""
    name, *settings = split_top_level(label, ":")
    if not name:
        raise _arm_error(label, "names no method")
    if name == BASE:
        if settings:
            raise _arm_error(label, "base is the policy alone and takes no --policy.sdn.* overrides")
        return Arm(label, None)
    overrides: dict[str, str] = {}
    for setting in settings:
        key, equals, value = setting.partition("=")
        if not (key and equals):
            raise _arm_error(label, f"override {setting!r} is not key=value")
        if key in SET_BY_THE_ARM:
            raise _arm_error(label, f"{key} is set by the arm itself (an arm with a method runs it with SDN on)")
        if key in overrides:
            raise _arm_error(label, f"sets {key} twice")
        overrides[key] = value
    return Arm(label, name, overrides)


def parse_arms(text: str) -> list[Arm]:
    """``--arms``: at least two arms, separated by commas, none twice (nor two whose folders would clash)."""
    labels = [label.strip() for label in split_top_level(text, ",")]
    if len(labels) < 2:
        raise SDNConfigError("--arms", f"a comparison needs at least two arms, got {text!r}", ARMS_HELP)
    arms = [parse_arm(label) for label in labels]
    seen: dict[str, Arm] = {}
    for arm in arms:
        if arm.folder in seen:
            other = seen[arm.folder]
            problem = ("appears twice" if other.label == arm.label
                       else f"would share the folder {arm.folder} with {other.label}")
            raise _arm_error(arm.label, problem)
        seen[arm.folder] = arm
    return arms
