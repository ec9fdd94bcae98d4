"""Shared pytest setup: one CPU thread, the TEST-ONLY tiny-model hooks, and session-wide tiny checkpoints."""

import sys
from pathlib import Path

import pytest
import torch

torch.set_num_threads(1)  # two threads thrash on the 2-core CI/dev machines

_SCRIPTS = Path(__file__).resolve().parents[1] / "scripts"
for _path in (_SCRIPTS, _SCRIPTS / "closed_loop", _SCRIPTS / "offline_tiny"):
    if str(_path) not in sys.path:
        sys.path.append(str(_path))

import lerobot_tiny_hooks  # noqa: E402  (scripts/offline_tiny; a no-op for every non-tiny config)

lerobot_tiny_hooks.install()

# The plugin loads before any test module binds lerobot's factory functions by name, as it does in lerobot's
# CLIs (whose own by-name bindings the plugin rebinds, see lerobot_sdn.plumbing.integration).
import lerobot_sdn  # noqa: E402, F401


@pytest.fixture(scope="session")
def tiny_checkpoints(tmp_path_factory) -> dict[str, Path]:
    """{"pi0": Path, "pi05": Path, "smolvla": Path}: tiny offline checkpoints (seed 0), built once.

    See scripts/tiny_checkpoints.py for the layout, features and defaults (image 3x96x128, state/action 14,
    chunk_size 10, n_action_steps 5, 3 flow-matching steps).
    """
    from tiny_checkpoints import build_tiny_checkpoint

    root = tmp_path_factory.mktemp("tiny_checkpoints")
    return {name: build_tiny_checkpoint(name, root / name) for name in ("pi0", "pi05", "smolvla")}


@pytest.fixture(scope="session")
def tiny_groot_checkpoint(tmp_path_factory) -> Path:
    """A tiny GR00T LeRobot checkpoint (seed 0, image 3x96x128, state/action 14, chunk 16, 8 executed steps,
    4 flow steps); its raw base model is ``<checkpoint>/base``. See scripts/tiny_groot.py."""
    from tiny_groot import build_tiny_groot_checkpoint

    return build_tiny_groot_checkpoint(tmp_path_factory.mktemp("tiny_groot") / "checkpoint")


@pytest.fixture(scope="session")
def tiny_diffusion(tmp_path_factory) -> dict[str, Path]:
    """{"DDPM": Path, "DDIM": Path}: tiny Diffusion Policy checkpoints (seed 0, random ResNet-18 + small UNet),
    image 3x96x128, state/action 14, horizon 16, 2 observed frames, 5 executed steps, 4 denoising steps."""
    from tiny_checkpoints import build_tiny_checkpoint

    root = tmp_path_factory.mktemp("tiny_diffusion")
    return {scheduler: build_tiny_checkpoint("diffusion", root / scheduler, num_steps=4, noise_scheduler=scheduler)
            for scheduler in ("DDPM", "DDIM")}


@pytest.fixture(scope="session")
def tiny_xvla(tmp_path_factory) -> Path:
    """A tiny X-VLA checkpoint (seed 0, Florence-2 and transformer sized by config fields, 0.1M parameters),
    image 3x96x128 resized to 64x64 inside, state/action 14 (padded to 32), chunk 10, 5 executed steps, 3 flow
    steps, a local tokenizer."""
    from tiny_checkpoints import build_tiny_checkpoint

    return build_tiny_checkpoint("xvla", tmp_path_factory.mktemp("tiny_xvla") / "xvla")
