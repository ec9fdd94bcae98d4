"""Sham masks: the real object mask moved to where it hides no object (``--policy.sdn.masking.source=sham``).

A control for what SDN's grounding stage needs from its negative. A sham hides as many pixels, in the same
shape, as the real mask, but none of a task object or of the robot: if stage 1 picks as well with it as with
the real mask, what it reads in the negative is not the object (docs/closed_loop_protocol_grounding.md).
"""

from __future__ import annotations

from dataclasses import dataclass

import torch
import torch.nn.functional as F
from torch import Tensor

from lerobot_sdn.masking.config import MaskType
from lerobot_sdn.masking.geometry import dilate, union_of_objects
from lerobot_sdn.masking.objects import LocatedObjects


def sham_offset(mask: Tensor, forbidden: Tensor) -> tuple[int, int] | None:
    """The integer translation ``(dy, dx)`` of bool ``mask (H, W)`` of smallest length (ties: the smaller
    ``|dy|``, then ``dy < 0``, then ``dx < 0``) that keeps it wholly inside the image and off every pixel of
    bool ``forbidden (H, W)``; ``None`` when no translation fits. ``mask`` must not be empty."""
    rows, cols = mask.nonzero(as_tuple=True)
    y0, x0 = int(rows.min()), int(cols.min())
    kernel = mask[y0 : int(rows.max()) + 1, x0 : int(cols.max()) + 1].float()
    # overlap[py, px]: forbidden pixels under the mask when its bounding box starts at (py, px)
    overlap = F.conv2d(forbidden.float()[None, None], kernel[None, None])[0, 0]
    py, px = torch.meshgrid(torch.arange(overlap.shape[0]), torch.arange(overlap.shape[1]), indexing="ij")
    dy, dx = py - y0, px - x0
    # lexicographic (length^2, |dy|, dy > 0, dx > 0) as one integer key
    key = ((dy.square() + dx.square()) * (mask.shape[0] + 1) + dy.abs()) * 4 + (dy > 0) * 2 + (dx > 0)
    key = key.masked_fill(overlap > 0.5, torch.iinfo(key.dtype).max)
    best = int(key.argmin())
    if overlap.flatten()[best] > 0.5:
        return None
    return int(dy.flatten()[best]), int(dx.flatten()[best])


def translated(mask: Tensor, offset: tuple[int, int]) -> Tensor:
    """``mask (H, W)`` moved by ``offset`` ``(dy, dx)``; the caller makes sure it stays inside the image."""
    moved = torch.zeros_like(mask)
    rows, cols = mask.nonzero(as_tuple=True)
    moved[rows + offset[0], cols + offset[1]] = mask[rows, cols]
    return moved


@dataclass
class ShamObjects(LocatedObjects):
    """A source's objects whose final masks are shams: each env's real final mask translated by
    :func:`sham_offset` off the objects and the robot, both grown by the mask padding."""

    def final_masks(self, mask_type: MaskType, pad: int) -> tuple[dict[str, Tensor], Tensor]:
        real, missing = super().final_masks(mask_type, pad)
        shams = {}
        for camera, masks in real.items():
            objects = self.cameras[camera]
            seen = union_of_objects(objects.masks, objects.present)
            if objects.robot is not None:
                seen = seen | objects.robot.bool()
            forbidden = dilate(seen, pad)
            sham = torch.zeros_like(masks)
            for env in range(masks.shape[0]):
                mask = masks[env, 0] > 0
                if not mask.any():
                    continue  # nothing hidden, nothing to move: handled as a missing object is
                offset = sham_offset(mask, forbidden[env])
                if offset is None:
                    raise RuntimeError(f"sdn.masking.source='sham': camera {camera!r} of environment {env} has no "
                                       f"place for a {int(mask.sum())}-pixel mask off every object and the robot; "
                                       "use a larger camera image or --policy.sdn.masking.source=simulator")
                sham[env, 0] = translated(mask, offset).to(masks.dtype)
            shams[camera] = sham
        return shams, missing
