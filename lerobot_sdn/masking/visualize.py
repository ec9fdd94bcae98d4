"""Masked views for a person to check what SDN hides: PNGs per camera and env, and an mp4 per episode."""

from __future__ import annotations

import errno
import logging
import os
from pathlib import Path

import numpy as np
import torch
from torch import Tensor

from lerobot_sdn.plumbing.errors import SDNConfigError

logger = logging.getLogger(__name__)

_TINT = torch.tensor([1.0, 0.0, 0.0])[:, None, None]


def masked_view(image: Tensor, mask: Tensor) -> np.ndarray:
    """uint8 RGB ``(H, 2W, 3)``: the camera ``image (3, H, W)`` with the ``mask (1, H, W)`` tinted red on the
    left, the zero-filled image SDN's negative observation sees on the right."""
    image = image.detach().float().cpu().clamp(0, 1)
    mask = mask.detach().float().cpu()
    tinted = image * (1 - 0.5 * mask) + 0.5 * mask * _TINT
    hidden = image * (1 - mask)
    side_by_side = torch.cat([tinted, hidden], dim=-1)
    return (side_by_side * 255).round().to(torch.uint8).permute(1, 2, 0).numpy()


def save_masked_views(
    folder: Path, prefix: str, images: dict[str, Tensor], masks: dict[str, Tensor]
) -> list[Path]:
    """One PNG per camera and env, ``<prefix>_env<b>_<camera>.png``; ``images`` (B, 3, H, W) and ``masks``
    (B, 1, H, W) are keyed by camera name."""
    import imageio.v3 as iio

    folder.mkdir(parents=True, exist_ok=True)
    paths = []
    for camera, image in images.items():
        for env in range(image.shape[0]):
            path = folder / f"{prefix}_env{env}_{camera}.png"
            iio.imwrite(path, masked_view(image[env], masks[camera][env]))
            paths.append(path)
    return paths


class MaskRecorder:
    """Writes the masked views of every fresh mask as PNGs, and of each episode as one mp4 per camera and env
    when the next episode starts or at ``flush()``."""

    def __init__(self, folder: Path, fps: int = 2) -> None:
        try:  # now, so that a folder that cannot be written stops the run before its first step
            folder.mkdir(parents=True, exist_ok=True)
            if not os.access(folder, os.W_OK):
                raise PermissionError(errno.EACCES, "not writable")
        except OSError as error:
            raise SDNConfigError("sdn.masking.debug_dir", f"cannot write into {folder} ({type(error).__name__}: "
                                 f"{error.strerror})", "name a writable folder with "
                                 "--policy.sdn.masking.debug_dir, or leave it out") from None
        self.folder = folder
        self.fps = fps
        self.episode = 0
        self._frames: dict[str, list[np.ndarray]] = {}
        self._count = 0

    def add(self, images: dict[str, Tensor], masks: dict[str, Tensor]) -> None:
        save_masked_views(self.folder, f"ep{self.episode:03d}_r{self._count:04d}", images, masks)
        for camera, image in images.items():
            for env in range(image.shape[0]):
                self._frames.setdefault(f"env{env}_{camera}", []).append(
                    masked_view(image[env], masks[camera][env])
                )
        self._count += 1

    def start_episode(self) -> None:
        self.flush()
        self.episode += 1
        self._count = 0

    def flush(self) -> None:
        """Write the current episode's videos (nothing if it has no frames)."""
        import imageio.v3 as iio

        for name, frames in self._frames.items():
            height, width = frames[0].shape[:2]
            # H.264 in yuv420p needs even sizes.
            video = np.stack(frames)[:, : height - height % 2, : width - width % 2]
            path = self.folder / f"ep{self.episode:03d}_{name}.mp4"
            iio.imwrite(path, video, plugin="pyav", fps=self.fps, codec="libx264")
            logger.info("sdn masking: wrote %s", path)
        self._frames = {}
