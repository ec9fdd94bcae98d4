#!/usr/bin/env python
"""Build a tiny, offline GR00T N1.7 (random weights, for tests): a raw base model and a LeRobot checkpoint.

``build_tiny_groot_base(dir)`` writes what ``--policy.base_model_path`` points at, shaped like NVIDIA's raw
GR00T N1.7 checkpoints (``config.json`` without ``"type"``)::

    config.json, model.safetensors   GR00TN17Config / GR00TN17 (Qwen3-VL backbone + action head, ~1.2M params)
    processor_config.json            small VLM image geometry (lerobot reads it for new processors)
    backbone/                        tiny Qwen3VLConfig + a real Qwen3VLProcessor (WordLevel tokenizer with
                                     the Qwen3-VL special tokens, Qwen2VL image and Qwen3VL video processors)
    tiny_groot.json                  marker naming backbone/ (offline_tiny/lerobot_tiny_groot_hooks.py)

``build_tiny_groot_checkpoint(dir)`` additionally writes a LeRobot checkpoint folder into ``dir`` (its base
model in ``dir/base``) with lerobot's vanilla ``GrootConfig``, ``GrootPolicy`` and
``make_groot_pre_post_processors``: ``config.json`` (type groot, ``base_model_path`` = ``dir/base``, ALOHA
features: ``observation.images.top``, 14-d state and action, ``new_embodiment``), ``model.safetensors``,
``policy_preprocessor.json`` (VLM-encode ``model_name`` = ``dir/base/backbone``) and
``policy_postprocessor.json`` with min-max stats.

PATHS are absolute: load the folders from where they were built (rebuilding takes about a second).

HOOK: loading either folder needs no hook. Building NEW processors for the tiny base (this script,
``lerobot-train --policy.type=groot --policy.base_model_path=<base>``) needs the TEST-ONLY
``scripts/offline_tiny/lerobot_tiny_groot_hooks.py``, which this script installs itself.

CLI::

    python scripts/tiny_groot.py --out DIR [--image-size H W] [--chunk-size 16] [--n-action-steps 8] \
        [--seed 0]
"""

from __future__ import annotations

import argparse
import json
import sys
import time
from pathlib import Path

import torch

_SCRIPTS = Path(__file__).resolve().parent
for _path in (_SCRIPTS, _SCRIPTS / "offline_tiny"):
    if str(_path) not in sys.path:
        sys.path.insert(0, str(_path))

import lerobot_tiny_groot_hooks  # noqa: E402
from tiny_checkpoints import ALOHA_TASKS, aloha_dataset_stats, aloha_features  # noqa: E402

QWEN_SPECIAL_TOKENS = ("<|endoftext|>", "<|im_start|>", "<|im_end|>", "<|vision_start|>", "<|vision_end|>",
                       "<|image_pad|>", "<|video_pad|>")
# Prompt words: lerobot's default instruction, the chat roles, the ALOHA tasks (lower case: GR00T formalises).
_WORDS = ("perform the task user assistant " + " ".join(ALOHA_TASKS)).lower()
_CHAT_TEMPLATE = (
    "{% for message in messages %}<|im_start|>{{ message['role'] }}\n{% for content in message['content'] %}"
    "{% if content['type'] == 'image' %}<|vision_start|><|image_pad|><|vision_end|>"
    "{% elif content['type'] == 'text' %}{{ content['text'] }}{% endif %}{% endfor %}<|im_end|>\n{% endfor %}"
)
VLM_IMAGE_SIZE = 64
"""Pixels per side that the tiny VLM sees (16 patches of 16 px, 4 tokens after the 2x2 merge)."""


def make_tiny_qwen_tokenizer():
    """A WordLevel tokenizer with Qwen3-VL's special tokens and the ALOHA prompt words."""
    from tokenizers import Tokenizer, models, normalizers, pre_tokenizers
    from transformers import PreTrainedTokenizerFast

    words = "".join(ch if ch.isalnum() or ch == "_" else " " for ch in _WORDS).split()
    tokens = [*QWEN_SPECIAL_TOKENS, "<unk>", *dict.fromkeys(words)]
    backend = Tokenizer(models.WordLevel(vocab={t: i for i, t in enumerate(tokens)}, unk_token="<unk>"))
    backend.normalizer = normalizers.Lowercase()
    backend.pre_tokenizer = pre_tokenizers.Whitespace()
    return PreTrainedTokenizerFast(
        tokenizer_object=backend, pad_token="<|endoftext|>", eos_token="<|im_end|>", unk_token="<unk>",
        additional_special_tokens=list(QWEN_SPECIAL_TOKENS[1:]), chat_template=_CHAT_TEMPLATE,
    )


def save_tiny_backbone(backbone_dir: Path) -> None:
    """Tiny Qwen3-VL config (weights live in the GR00T checkpoint) and processor, in ``backbone_dir``."""
    from transformers import Qwen2VLImageProcessor, Qwen3VLConfig, Qwen3VLProcessor
    from transformers.models.qwen3_vl.video_processing_qwen3_vl import Qwen3VLVideoProcessor

    tokenizer = make_tiny_qwen_tokenizer()
    geometry = dict(patch_size=16, merge_size=2, temporal_patch_size=2)
    pixels = VLM_IMAGE_SIZE * VLM_IMAGE_SIZE
    processor = Qwen3VLProcessor(
        image_processor=Qwen2VLImageProcessor(**geometry, min_pixels=pixels, max_pixels=pixels),
        tokenizer=tokenizer,
        video_processor=Qwen3VLVideoProcessor(**geometry),
        chat_template=_CHAT_TEMPLATE,
    )
    processor.save_pretrained(backbone_dir)
    ids = {token: tokenizer.convert_tokens_to_ids(token) for token in QWEN_SPECIAL_TOKENS}
    Qwen3VLConfig(
        image_token_id=ids["<|image_pad|>"],
        video_token_id=ids["<|video_pad|>"],
        vision_start_token_id=ids["<|vision_start|>"],
        vision_end_token_id=ids["<|vision_end|>"],
        tie_word_embeddings=True,
        text_config=dict(
            hidden_size=64, intermediate_size=128, num_hidden_layers=2, num_attention_heads=4,
            num_key_value_heads=2, head_dim=16, vocab_size=len(tokenizer), max_position_embeddings=4096,
            # Qwen3-VL's interleaved multimodal RoPE; the sections add up to head_dim / 2
            rope_parameters={"rope_type": "default", "rope_theta": 5_000_000.0, "mrope_section": [4, 2, 2],
                             "mrope_interleaved": True},
            pad_token_id=ids["<|endoftext|>"], eos_token_id=ids["<|im_end|>"],
        ),
        vision_config=dict(
            depth=2, hidden_size=32, intermediate_size=64, num_heads=2, out_hidden_size=64,
            num_position_embeddings=64, deepstack_visual_indexes=[],
            **{"patch_size": 16, "spatial_merge_size": 2, "temporal_patch_size": 2},
        ),
    ).save_pretrained(backbone_dir)


def build_tiny_groot_base(
    out_dir: Path,
    *,
    max_state_dim: int = 16,
    max_action_dim: int = 16,
    action_horizon: int = 16,
    num_steps: int = 4,
    seed: int = 0,
) -> Path:
    """Write a tiny raw GR00T N1.7 base model into ``out_dir``; returns it (absolute).

    ``max_state_dim``/``max_action_dim`` must equal the policy config's (lerobot pads to the config's, the
    state encoder reads the model's); avoid 32 and 64, which ``GrootConfig`` remaps to N1.7's 132.
    """
    from lerobot.policies.groot.groot_n1_7 import GR00TN17, GR00TN17Config

    out_dir = Path(out_dir).expanduser().resolve()
    backbone_dir = out_dir / "backbone"
    save_tiny_backbone(backbone_dir)
    config = GR00TN17Config(
        model_name=str(backbone_dir), dtype="float32", model_dtype="float32",
        backbone_embedding_dim=64, select_layer=2, hidden_size=64, input_embedding_dim=64,
        max_state_dim=max_state_dim, max_action_dim=max_action_dim, action_horizon=action_horizon,
        num_inference_timesteps=num_steps, max_seq_len=max(64, action_horizon),
        # heads * head_dim must equal input_embedding_dim (DiT) and backbone_embedding_dim (VL self-attention)
        diffusion_model_cfg={"positional_embeddings": None, "num_layers": 2, "num_attention_heads": 2,
                             "attention_head_dim": 32, "norm_type": "ada_norm", "dropout": 0.2,
                             "final_dropout": True, "output_dim": 64, "interleave_self_attention": True},
        vl_self_attention_cfg={"positional_embeddings": None, "num_layers": 1, "num_attention_heads": 2,
                               "attention_head_dim": 32, "dropout": 0.2, "final_dropout": True},
    )
    torch.manual_seed(seed)
    GR00TN17(config, load_backbone_weights=False).save_pretrained(out_dir)
    crop = VLM_IMAGE_SIZE - VLM_IMAGE_SIZE // 8  # lerobot centre-crops, then the Qwen processor resizes
    geometry = {"image_target_size": [VLM_IMAGE_SIZE, VLM_IMAGE_SIZE], "image_crop_size": [crop, crop]}
    (out_dir / "processor_config.json").write_text(json.dumps({"processor_kwargs": geometry}, indent=2))
    (out_dir / lerobot_tiny_groot_hooks.MARKER).write_text(json.dumps(
        {"built_by": "scripts/tiny_groot.py", "backbone": str(backbone_dir), "seed": seed}, indent=2))
    return out_dir


def build_tiny_groot_checkpoint(
    out_dir: Path,
    *,
    image_shape: tuple[int, int, int] = (3, 96, 128),
    state_dim: int = 14,
    action_dim: int = 14,
    chunk_size: int = 16,
    n_action_steps: int = 8,
    num_steps: int = 4,
    seed: int = 0,
) -> Path:
    """Write a tiny LeRobot GR00T checkpoint into ``out_dir`` (base model in ``out_dir/base``); returns it.

    The action head's horizon is ``chunk_size``; ``num_steps`` is its number of flow steps (lerobot's 4 by
    default). Weights are drawn with ``torch.manual_seed(seed)``.
    """
    from lerobot.policies.groot import GrootConfig, GrootPolicy
    from lerobot.policies.groot import processor_groot

    lerobot_tiny_groot_hooks.install()
    out_dir = Path(out_dir).expanduser().resolve()
    max_dim = max(16, state_dim, action_dim)
    base = build_tiny_groot_base(out_dir / "base", max_state_dim=max_dim, max_action_dim=max_dim,
                                 action_horizon=chunk_size, num_steps=num_steps, seed=seed)
    inputs, outputs = aloha_features(image_shape, state_dim, action_dim)
    config = GrootConfig(
        base_model_path=str(base), input_features=inputs, output_features=outputs, chunk_size=chunk_size,
        n_action_steps=n_action_steps, max_state_dim=max_dim, max_action_dim=max_dim, use_bf16=False,
        device="cpu", push_to_hub=False, license="apache-2.0", tags=["lerobot-sdn-tiny-test-checkpoint"],
    )
    stats = aloha_dataset_stats(tuple(image_shape), state_dim, action_dim, seed=seed)
    stats = {key: {name: torch.as_tensor(value) for name, value in entry.items()}
             for key, entry in stats.items()}
    preprocessor, postprocessor = processor_groot.make_groot_pre_post_processors(config, dataset_stats=stats)
    policy = GrootPolicy(config).eval()
    policy.save_pretrained(out_dir)
    preprocessor.save_pretrained(out_dir)
    postprocessor.save_pretrained(out_dir)
    return out_dir


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--out", type=Path, required=True, help="checkpoint folder (base model in OUT/base)")
    parser.add_argument("--image-size", type=int, nargs=2, metavar=("H", "W"), default=(96, 128))
    parser.add_argument("--chunk-size", type=int, default=16)
    parser.add_argument("--n-action-steps", type=int, default=8)
    parser.add_argument("--seed", type=int, default=0)
    args = parser.parse_args(argv)
    torch.set_num_threads(1)
    start = time.perf_counter()
    out = build_tiny_groot_checkpoint(args.out, image_shape=(3, *args.image_size), chunk_size=args.chunk_size,
                                      n_action_steps=args.n_action_steps, seed=args.seed)
    print(f"groot: {out} (base model {out / 'base'}, {time.perf_counter() - start:.1f} s)")
    return 0


if __name__ == "__main__":
    sys.exit(main())
