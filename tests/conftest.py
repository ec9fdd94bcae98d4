"""Shared pytest setup: one CPU thread, the TEST-ONLY tiny-model hooks, and session-wide tiny checkpoints."""

import sys
from pathlib import Path

import pytest
import torch

torch.set_num_threads(1)  # two threads thrash on the 2-core CI/dev machines

_SCRIPTS = Path(__file__).resolve().parents[1] / "scripts"
for _path in (_SCRIPTS, _SCRIPTS / "offline_tiny"):
    if str(_path) not in sys.path:
        sys.path.append(str(_path))

import lerobot_tiny_hooks  # noqa: E402  (scripts/offline_tiny; a no-op for every non-tiny config)

lerobot_tiny_hooks.install()

# The plugin loads before any test module binds lerobot's factory functions by name, as it does in lerobot's
# CLIs (whose own by-name bindings the plugin rebinds, see lerobot_sdn.integration).
import lerobot_sdn  # noqa: E402, F401


@pytest.fixture(scope="session")
def tiny_checkpoints(tmp_path_factory) -> dict[str, Path]:
    """{"pi0": Path, "pi05": Path, "smolvla": Path}: tiny offline checkpoints (seed 0), built once.

    See scripts/tiny_checkpoints.py for the layout, features and defaults (image 3x96x128, state/action 14,
    chunk_size 10, n_action_steps 5, 3 flow-matching steps).
    """
    from tiny_checkpoints import POLICY_TYPES, build_tiny_checkpoint

    root = tmp_path_factory.mktemp("tiny_checkpoints")
    return {name: build_tiny_checkpoint(name, root / name) for name in POLICY_TYPES}


@pytest.fixture(scope="session")
def tiny_groot_checkpoint(tmp_path_factory) -> Path:
    """A tiny GR00T LeRobot checkpoint (seed 0, image 3x96x128, state/action 14, chunk 16, 8 executed steps,
    4 flow steps); its raw base model is ``<checkpoint>/base``. See scripts/tiny_groot.py."""
    from tiny_groot import build_tiny_groot_checkpoint

    return build_tiny_groot_checkpoint(tmp_path_factory.mktemp("tiny_groot") / "checkpoint")
