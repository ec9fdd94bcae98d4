#!/usr/bin/env python
"""One episode seed's first camera image under every scene shift, as one PNG: the lighting levels in the first
row, the table levels in the second, level 0 (the training scene) first in each (docs/closed_loop.md, section 1).

    MUJOCO_GL=egl OMP_NUM_THREADS=1 .venv/bin/python scripts/closed_loop/shift_strip.py --out docs/scene_shifts.png

The camera is the one the committed policy was trained on (``top`` at its ``config.json``'s size).
"""

from __future__ import annotations

import argparse
from pathlib import Path

import numpy as np
from PIL import Image, ImageDraw

from lerobot_sdn.envs.aloha_fast import FastAlohaEnv
from lerobot_sdn.envs.scene_shift import LIGHTING_LEVELS, TABLE_LEVELS
from lerobot_sdn.experiments.closed_loop import checkpoint_camera

COMMITTED_POLICY = Path(__file__).resolve().parents[2] / "docs/closed_loop_results/dp_tc200/checkpoint"
LABEL_HEIGHT = 14
"""Pixels of the caption bar above each image."""


def first_image(seed: int, height: int, width: int, light_shift: int, table_shift: int) -> np.ndarray:
    """The ``top`` camera image after ``reset(seed)`` of TransferCube under the given shifts."""
    env = FastAlohaEnv(task="transfer_cube", obs_type="pixels_agent_pos", observation_height=height,
                       observation_width=width, light_shift=light_shift, table_shift=table_shift)
    try:
        return env.reset(seed=seed)[0]["pixels"]["top"]
    finally:
        env.close()


def captioned(image: np.ndarray, caption: str) -> Image.Image:
    """``image`` under a black bar with ``caption`` in white."""
    tile = Image.new("RGB", (image.shape[1], image.shape[0] + LABEL_HEIGHT))
    tile.paste(Image.fromarray(image), (0, LABEL_HEIGHT))
    ImageDraw.Draw(tile).text((4, 1), caption, fill=(255, 255, 255))
    return tile


def strip(seed: int, height: int, width: int) -> Image.Image:
    """Two rows of captioned images: ``light_shift`` 0..4, then ``table_shift`` 0..4."""
    rows = [[captioned(first_image(seed, height, width, level, 0), f"seed {seed}, light_shift={level}")
             for level in (0, *LIGHTING_LEVELS)],
            [captioned(first_image(seed, height, width, 0, level), f"seed {seed}, table_shift={level}")
             for level in (0, *TABLE_LEVELS)]]
    tile_width, tile_height = rows[0][0].size
    sheet = Image.new("RGB", (tile_width * max(map(len, rows)), tile_height * len(rows)))
    for row_index, row in enumerate(rows):
        for column, tile in enumerate(row):
            sheet.paste(tile, (column * tile_width, row_index * tile_height))
    return sheet


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--seed", type=int, default=5000, help="episode seed (default: the first tuning seed)")
    parser.add_argument("--out", type=Path, required=True, help="the PNG to write")
    args = parser.parse_args()
    height, width = checkpoint_camera(COMMITTED_POLICY)
    strip(args.seed, height, width).save(args.out, optimize=True)
    print(f"{args.out}: {args.out.stat().st_size // 1024} KB")


if __name__ == "__main__":
    main()
