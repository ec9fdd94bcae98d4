#!/usr/bin/env python
"""Write a small, randomly initialised SmolVLM *definition* (config + tokenizer + processor) for training a
reduced SmolVLA from scratch with ``lerobot-train --policy.type=smolvla --policy.vlm_model_name=<DIR>``.

SmolVLA reads its VLM's sizes and processor from ``vlm_model_name`` even with ``load_vlm_weights=false``; no
weights are written (they start random and are all trained). The tokenizer is the tiny word-level one from
``scripts/tiny_checkpoints.py``, extended with the words of ``--instruction``.

    .venv/bin/python scripts/closed_loop/make_smolvla_vlm.py --out outputs/closed_loop/vlm_small \
        --instruction "pick up the cube and hand it to the other arm"
"""

import argparse
import json
import sys
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

from tiny_checkpoints import _save_tiny_smolvlm, make_tiny_tokenizer  # noqa: E402
from lerobot_tiny_hooks import TINY_VOCAB_SIZE  # noqa: E402  (tiny_checkpoints puts offline_tiny on the path)


def main(argv: list[str] | None = None) -> None:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--out", type=Path, required=True)
    parser.add_argument("--instruction", action="append", required=True, help="task string(s) to tokenize")
    parser.add_argument("--image-size", type=int, default=128, help="square input side (SmolVLA pads to it)")
    parser.add_argument("--patch-size", type=int, default=8)
    parser.add_argument("--vision-hidden", type=int, default=128)
    parser.add_argument("--vision-layers", type=int, default=2)
    parser.add_argument("--text-hidden", type=int, default=256)
    parser.add_argument("--text-layers", type=int, default=4)
    args = parser.parse_args(argv)
    out = args.out.resolve()
    vision = dict(hidden_size=args.vision_hidden, intermediate_size=2 * args.vision_hidden,
                  num_hidden_layers=args.vision_layers, num_attention_heads=4, patch_size=args.patch_size)
    text = dict(hidden_size=args.text_hidden, intermediate_size=2 * args.text_hidden,
                num_hidden_layers=args.text_layers, num_attention_heads=4, num_key_value_heads=2,
                head_dim=args.text_hidden // 4)
    _save_tiny_smolvlm(out, make_tiny_tokenizer(tuple(args.instruction)), image_size=args.image_size,
                       vocab_size=TINY_VOCAB_SIZE, vision_sizes=vision, text_sizes=text)
    print(json.dumps({"vlm_model_name": str(out), "vision": vision, "text": text, "image_size": args.image_size}))


if __name__ == "__main__":
    main()
