"""Fixtures of the masking tests: one thread, offline hub, tiny random Grounding-DINO and SAM2 checkpoints."""

from __future__ import annotations

import os

# Before anything imports MuJoCo or the hub client.
os.environ.setdefault("MUJOCO_GL", "egl")
os.environ.setdefault("HF_HUB_OFFLINE", "1")

import sys
from dataclasses import dataclass
from pathlib import Path

import pytest
import torch

sys.path.insert(0, str(Path(__file__).parent))  # the masking_* helper modules

from masking_tiny_models import build_grounding_dino, build_sam2_video  # noqa: E402


@pytest.fixture(autouse=True)
def _one_thread():
    threads = torch.get_num_threads()
    torch.set_num_threads(1)
    yield
    torch.set_num_threads(threads)


@dataclass
class TinyMaskingModels:
    detector: Path
    tracker: Path


@pytest.fixture(scope="session")
def masking_models(tmp_path_factory) -> TinyMaskingModels:
    root = tmp_path_factory.mktemp("masking_models")
    # Fixed weights whichever test runs first: the global generator's state depends on the test order.
    with torch.random.fork_rng():
        torch.manual_seed(0)
        return TinyMaskingModels(
            build_grounding_dino(root / "grounding_dino"), build_sam2_video(root / "sam2_video")
        )
