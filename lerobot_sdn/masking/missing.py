"""Which environments have no object to hide in a replanning step.

Two signs say so: the masking step found none of the task objects (it sets ``observation.sdn_masks_missing``),
or the masks are empty in every camera, e.g. supplied by the caller (``masking.source=observation``). Either
way the negative observation equals the real one and stage 1 would rank noise, so both follow
``masking.on_missing_object``.
"""

from __future__ import annotations

from collections.abc import Iterable
from typing import Any

import torch
from torch import Tensor

from lerobot_sdn.masking.config import MaskingConfig
from lerobot_sdn.masking.keys import MASKS_MISSING_KEY, mask_key


def missing_objects(
    batch: dict[str, Any], image_keys: Iterable[str], masking: MaskingConfig
) -> Tensor | None:
    """``(B,)`` bool, set for the environments without an object to hide, or ``None`` when every one has one.

    Raises ``RuntimeError`` when some have none and ``masking.on_missing_object='error'``.
    """
    masks = [batch[key] for key in (mask_key(k) for k in image_keys) if key in batch]
    flagged = batch.get(MASKS_MISSING_KEY)
    missing = None if flagged is None else flagged.bool().cpu()
    if masks:
        empty = torch.stack([mask.flatten(1).eq(0).all(dim=1).cpu() for mask in masks]).all(dim=0)
        missing = empty if missing is None else missing | empty
    if missing is None or not missing.any():
        return None
    if masking.on_missing_object == "error":
        raise RuntimeError(
            f"sdn.masking: no object to hide for environments {missing.nonzero().flatten().tolist()} (their "
            "object masks are empty in every camera), so the negative observation would equal the real one; "
            "supply masks that cover the task objects, or set --policy.sdn.masking.on_missing_object="
            "smoothness_only to run stage 2 alone for them"
        )
    return missing
