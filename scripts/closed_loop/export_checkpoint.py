#!/usr/bin/env python
"""Export a trained checkpoint for the repository: weights stored in float16, evaluation in float32.

    python scripts/closed_loop/export_checkpoint.py SRC/pretrained_model DST [--name NAME]

Copies lerobot's ``pretrained_model`` folder (config, processors, normalisation statistics) to ``DST`` with
two changes (its train_config.json stays as training wrote it), so that the folder fits the repository's 50 MB limit per checkpoint and evaluates the way the
closed-loop experiment evaluates it:

* ``model.safetensors``: every floating-point tensor cast to float16 (lerobot loads it into the float32 model,
  so the policy that runs is the one whose weights are these float16 values);
* ``config.json``: ``use_amp`` set to false (training used bfloat16 autocast; evaluation runs in float32).

``DST/export.json`` records the source folder, the changes and a SHA-256 of every exported file. The exported
folder, not the training output, is the evaluated checkpoint: evaluate it, never its source.
"""

from __future__ import annotations

import argparse
import hashlib
import json
import shutil
import sys
from pathlib import Path

import torch
from safetensors.torch import load_file, save_file

WEIGHTS = "model.safetensors"
CONFIG = "config.json"


def sha256(path: Path) -> str:
    return hashlib.sha256(path.read_bytes()).hexdigest()


def export_checkpoint(source: Path, destination: Path) -> dict:
    """Write the export of ``source`` (a ``pretrained_model`` folder) to ``destination`` (must not exist)."""
    if not (source / WEIGHTS).is_file() or not (source / CONFIG).is_file():
        raise FileNotFoundError(f"{source} is not a lerobot pretrained_model folder ({WEIGHTS}, {CONFIG})")
    if destination.exists():
        raise FileExistsError(f"{destination} exists; export into a new folder")
    shutil.copytree(source, destination, ignore=shutil.ignore_patterns(WEIGHTS, CONFIG))
    weights = load_file(source / WEIGHTS)
    save_file({k: v.half() if v.is_floating_point() else v for k, v in weights.items()}, destination / WEIGHTS,
              metadata={"format": "pt"})
    config = json.loads((source / CONFIG).read_text())
    config["use_amp"] = False
    (destination / CONFIG).write_text(json.dumps(config, indent=4) + "\n")
    record = {
        "source": str(source),
        "weights_dtype": "float16 (loaded into float32)",
        "config_changes": {"use_amp": False},
        "parameters": sum(v.numel() for v in weights.values()),
        "files": {p.name: sha256(p) for p in sorted(destination.iterdir()) if p.is_file()},
    }
    (destination / "export.json").write_text(json.dumps(record, indent=2) + "\n")
    return record


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("source", type=Path, help=".../checkpoints/<step>/pretrained_model")
    parser.add_argument("destination", type=Path)
    args = parser.parse_args(argv)
    torch.set_num_threads(1)
    record = export_checkpoint(args.source, args.destination)
    size = sum(p.stat().st_size for p in args.destination.iterdir() if p.is_file()) / 1e6
    print(f"exported {record['parameters'] / 1e6:.2f}M parameters to {args.destination} ({size:.1f} MB)")
    return 0


if __name__ == "__main__":
    sys.exit(main())
