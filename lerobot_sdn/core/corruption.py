"""The negative observation: the policy input with the task evidence taken away.

Functions here work on the batch that the policy receives (after lerobot's preprocessor): images are float
``(B, 3, H, W)`` in [0, 1], the state is normalised, the instruction is tokenised.
"""

from __future__ import annotations

from collections.abc import Callable, Iterable
from dataclasses import dataclass

import torch
from lerobot.utils.constants import OBS_LANGUAGE_ATTENTION_MASK, OBS_STATE
from torch import Tensor

from lerobot_sdn.core.capabilities import Capability
from lerobot_sdn.masking.keys import mask_key


def zero_fill_objects(batch: dict, image_keys: Iterable[str]) -> dict:
    """Copy of ``batch`` whose camera images are zero where their object masks are set.

    An image is ``(B, 3, H, W)``, or ``(B, T, 3, H, W)`` for a policy that reads ``T`` past frames (Diffusion
    Policy's observation history); its mask has the same leading dims with one channel, one mask per frame
    (the channel dim may be left out).
    """
    image_keys = list(image_keys)
    missing = [mask_key(k) for k in image_keys if mask_key(k) not in batch]
    if missing:
        raise KeyError(
            f"sdn.corruption='mask' needs an object mask for every camera, missing {missing}. Let the masking "
            "step write them (it is inserted when --policy.sdn.enable=true, see --policy.sdn.masking.source), "
            "add them to the observation yourself, or choose --policy.sdn.corruption=text|state."
        )
    negative = dict(batch)
    for key in image_keys:
        image, mask = batch[key], batch[mask_key(key)]
        if mask.ndim == image.ndim - 1:
            mask = mask.unsqueeze(-3)
        expected = (*image.shape[:-3], 1, *image.shape[-2:])
        if tuple(mask.shape) != expected:
            raise ValueError(f"{mask_key(key)} has shape {tuple(mask.shape)}; expected {expected} (one channel, "
                             f"the leading dims and H, W of {key} {tuple(image.shape)})")
        negative[key] = image * (mask.to(image.device) == 0).to(image.dtype)
    return negative


def hide_instruction(batch: dict) -> dict:
    """Copy of ``batch`` whose instruction tokens are hidden from attention (all padding)."""
    if OBS_LANGUAGE_ATTENTION_MASK not in batch:
        raise KeyError(f"sdn.corruption='text' needs the tokenised instruction ({OBS_LANGUAGE_ATTENTION_MASK}); "
                       "this policy's preprocessor did not write it")
    negative = dict(batch)
    negative[OBS_LANGUAGE_ATTENTION_MASK] = torch.zeros_like(batch[OBS_LANGUAGE_ATTENTION_MASK])
    return negative


def zero_state(batch: dict) -> dict:
    """Copy of ``batch`` whose (normalised) proprioceptive state is zero."""
    if OBS_STATE not in batch:
        raise KeyError(f"sdn.corruption='state' needs {OBS_STATE} in the observation")
    negative = dict(batch)
    negative[OBS_STATE] = torch.zeros_like(batch[OBS_STATE])
    return negative


@dataclass(frozen=True)
class Corruption:
    """One way of taking evidence out of the observation: a value of ``sdn.corruption``."""

    name: str
    """The value of ``sdn.corruption``."""

    requires: frozenset[Capability]
    """What the policy must read for the corruption to hide anything."""

    hide: Callable[[dict, list[str]], dict]
    """``(batch, image_keys) -> negative batch``; ``batch`` itself is not modified."""


CORRUPTIONS: dict[str, Corruption] = {
    corruption.name: corruption
    for corruption in (
        Corruption("mask", frozenset({Capability.IMAGES}), zero_fill_objects),
        Corruption("text", frozenset({Capability.INSTRUCTION}), lambda batch, image_keys: hide_instruction(batch)),
        Corruption("state", frozenset({Capability.STATE}), lambda batch, image_keys: zero_state(batch)),
    )
}
"""Every single corruption; ``sdn.corruption`` names one, or several joined by ``+`` (``mask+text``)."""

COMBINE = "+"


def corruption_parts(spec: str) -> list[Corruption]:
    """The corruptions that ``spec`` (``mask``, ``mask+text``, ...) applies, in order; ``ValueError`` for an
    unknown or repeated part."""
    names = spec.split(COMBINE)
    unknown = [name for name in names if name not in CORRUPTIONS]
    if unknown or len(set(names)) != len(names):
        raise ValueError(f"{spec!r} is not one of {tuple(CORRUPTIONS)} or a combination of distinct ones joined "
                         f"by {COMBINE!r}")
    return [CORRUPTIONS[name] for name in names]


def combined(spec: str) -> Corruption:
    """``spec`` as one corruption: it requires what each part does and hides what each part hides, in one
    negative observation (not one negative per part)."""
    parts = corruption_parts(spec)

    def hide(batch: dict, image_keys: list[str]) -> dict:
        for part in parts:
            batch = part.hide(batch, image_keys)
        return batch

    return Corruption(spec, frozenset().union(*(part.requires for part in parts)), hide)


def hides_objects(spec: str) -> bool:
    """Whether ``spec`` zero-fills object pixels, so that the negative needs object masks."""
    return CORRUPTIONS["mask"] in corruption_parts(spec)


def negative_observation(batch: dict, corruption: str, image_keys: Iterable[str]) -> dict:
    """The negative observation of ``batch`` under ``corruption`` (one or several joined by ``+``); ``batch``
    itself is not modified."""
    return combined(corruption).hide(batch, list(image_keys))


def stack_observations(first: dict, second: dict) -> dict:
    """One batch holding ``first`` then ``second`` along the batch dimension, for a single prefix pass.

    Tensors with a batch dimension are concatenated, lists (e.g. task strings) are joined, anything else must be
    equal in both and is kept once.
    """
    batch_size = next(v.shape[0] for v in first.values() if isinstance(v, Tensor) and v.ndim > 0)
    stacked = {}
    for key, value in first.items():
        other = second[key]
        if isinstance(value, Tensor) and value.ndim > 0 and value.shape[0] == batch_size:
            stacked[key] = torch.cat([value, other.to(value.device)])
        elif isinstance(value, list) and len(value) == batch_size:
            stacked[key] = value + other
        else:
            stacked[key] = value
    return stacked
