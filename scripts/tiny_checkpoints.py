#!/usr/bin/env python
"""Tiny, offline, REAL lerobot checkpoints for pi0, pi05, smolvla, diffusion and xvla (random weights, tests).

Each checkpoint folder is written by lerobot's own vanilla classes (``PI0Config``/``PI0Policy``,
``make_pi0_pre_post_processors``, ... and ``save_pretrained``) and holds::

    config.json                      policy config (type pi0 | pi05 | smolvla | diffusion | xvla)
    model.safetensors                weights
    policy_preprocessor.json         + policy_preprocessor_step_*_normalizer_processor.safetensors (stats)
    policy_postprocessor.json        + policy_postprocessor_step_*_unnormalizer_processor.safetensors (stats)
    tokenizer/                       pi0, pi05, xvla: tiny WordLevel tokenizer (``tokenizer_name``)
    vlm/                             smolvla: tiny SmolVLMConfig + SmolVLMProcessor (``vlm_model_name``)
    (diffusion needs neither: its ResNet-18 encoder, random GroupNorm weights, and a small 1-D UNet)
    tiny_checkpoint.json             what this script built (informational, lerobot ignores it)

Features are ALOHA-shaped: ``observation.images.top`` VISUAL (3, H, W) (default 3x96x128),
``observation.state`` STATE (14,), ``action`` ACTION (14,). Dataset stats (mean/std/min/max/q01/q10/q50/
q90/q99/count) are computed from synthetic ALOHA-like samples: PI0 and SmolVLA normalise with MEAN_STD,
PI05 with QUANTILES, Diffusion Policy images with MEAN_STD and state/actions with MIN_MAX, X-VLA state/actions
with MEAN_STD (its preprocessor ImageNet-normalises the images itself).

PATHS: ``tokenizer_name`` (pi0/pi05/xvla preprocessor json, xvla config.json) and ``vlm_model_name``
(smolvla config.json, and the smolvla preprocessor's ``tokenizer_name``) are ABSOLUTE paths into the
checkpoint folder. Load the folder from where it was built; after moving it, rebuild it (it takes seconds).

HOOK: pi0/pi05 tiny checkpoints name the Gemma variants "tiny_paligemma"/"tiny_gemma_expert", which vanilla
lerobot rejects. Loading them needs the TEST-ONLY hook ``scripts/offline_tiny/lerobot_tiny_hooks.py``:
``PYTHONPATH=scripts/offline_tiny`` for a subprocess, ``lerobot_tiny_hooks.install()`` in-process (this
script installs it itself). smolvla needs no hook, nor does xvla: every size of its Florence-2 backbone
(DaViT vision tower, BART encoder) and of its action transformer is a config field (``florence_config`` is a
dict, see ``TINY_FLORENCE``).

The image features only declare key names and shapes: when lerobot-eval builds the policy with
``make_policy(cfg, env_cfg=...)``, it keeps the checkpoint's ``input_features`` (it only checks that the
camera key sets overlap), overwrites ``output_features`` from the env config (``action`` (14,)), and PI0,
PI05, SmolVLA and X-VLA resize every camera image internally (``image_resolution`` /
``resize_imgs_with_padding``). So a 96x128 checkpoint runs on the aloha env's 480x640 frames.

CLI::

    python scripts/tiny_checkpoints.py --out DIR --type pi0|pi05|smolvla|diffusion|xvla|all \
        [--image-size H W] [--seed S]

writes ``DIR`` for one type and ``DIR/<type>`` for each type with ``--type all``.
"""

from __future__ import annotations

import argparse
import contextlib
import json
import sys
import time
from pathlib import Path

import numpy as np
import torch

_HOOK_DIR = Path(__file__).resolve().parent / "offline_tiny"
if str(_HOOK_DIR) not in sys.path:
    sys.path.insert(0, str(_HOOK_DIR))

import lerobot_tiny_hooks  # noqa: E402

POLICY_TYPES = ("pi0", "pi05", "smolvla", "diffusion", "xvla")

IMAGE_KEY = "observation.images.top"
STATE_KEY = "observation.state"
ACTION_KEY = "action"

# Task strings seen in ALOHA sim (gym-aloha task names, lerobot dataset task strings).
ALOHA_TASKS = (
    "insertion",
    "transfer_cube",
    "Insert the peg into the socket.",
    "Pick up the cube with the right arm and transfer it to the left arm.",
)

_SPECIAL_TOKENS = ("<pad>", "<eos>", "<bos>", "<unk>")
_SMOLVLM_IMAGE_TOKENS = {
    "fake_image_token": "<fake_token_around_image>",
    "image_token": "<image>",
    "global_image_token": "<global-img>",
    "end_of_utterance_token": "<end_of_utterance>",
}
_WORDS = (
    # tasks
    "insertion transfer_cube transfer cube insert the peg into socket pick up with right left arm it to and "
    "a of on in at grasp place move put lift push open close red box bimanual aloha sim robot "
    # prompt scaffolding (pi05: "Task: ..., State: ...;\nAction: ")
    "task state action user assistant "
    # the two-cube instruction task ("transfer the blue cube"); last, so that every other word keeps its id
    "blue"
).split()
_PUNCTUATION = tuple(".,;:!?-_'\"()[]/")

# Tiny model settings (all configurable through build_tiny_checkpoint kwargs).
PI_IMAGE_RESOLUTION = 64  # PI0/PI05 resize+pad target (multiple of the tiny SigLIP patch size, 16)
SMOLVLA_IMAGE_SIZE = 64  # SmolVLA resize+pad target = tiny SmolVLM vision image_size
XVLA_IMAGE_SIZE = 64  # X-VLA resize+pad target: 8x8 DaViT tokens (+1 temporal) per view after strides 4 and 2
XVLA_WIDTH = 32  # projection_dim = BART d_model: X-VLA puts image tokens and word embeddings in one sequence
TINY_FLORENCE: dict[str, dict] = {
    # Florence-2 in transformers' native format (lerobot's XVLAConfig.get_florence_config builds it): a
    # two-stage DaViT and a one-layer BART encoder (XVLAModel drops the decoder after building it).
    "vision_config": dict(depths=[1, 1], patch_size=[7, 3], patch_stride=[4, 2], patch_padding=[3, 1],
                          patch_prenorm=[False, True], embed_dim=[16, XVLA_WIDTH], num_heads=[1, 2],
                          num_groups=[1, 2], window_size=4, projection_dim=XVLA_WIDTH,
                          max_position_embeddings=XVLA_IMAGE_SIZE // 8, max_temporal_embeddings=4),
    "text_config": dict(d_model=XVLA_WIDTH, encoder_layers=1, decoder_layers=1, encoder_attention_heads=2,
                        decoder_attention_heads=2, encoder_ffn_dim=64, decoder_ffn_dim=64,
                        max_position_embeddings=256),
}
TINY_XVLA_HEAD = dict(hidden_size=32, depth=2, num_heads=2, mlp_ratio=2.0, num_domains=1, len_soft_prompts=4,
                      dim_time=8, max_len_seq=256)
"""X-VLA's action transformer: the sequence holds the chunk, the VLM tokens (65 image + the instruction) and
any further views' image tokens, well under ``max_len_seq``."""


# ------------------------------------------------------------------------------------------------ tokenizer
def tiny_vocabulary(extra_words: tuple[str, ...] = ()) -> list[str]:
    """Special tokens, punctuation, digits 0..255 (pi05 state bins), task words; deduplicated, lower case."""
    tokens: list[str] = [*_SPECIAL_TOKENS, *_SMOLVLM_IMAGE_TOKENS.values()]
    tokens += list(_PUNCTUATION)
    tokens += [str(i) for i in range(256)]
    words = list(_WORDS)
    for task in (*ALOHA_TASKS, *extra_words):
        words += [w.strip(".,;:!?").lower() for w in task.split()]
    tokens += words
    seen: set[str] = set()
    vocab = [t for t in tokens if t and not (t in seen or seen.add(t))]
    if len(vocab) > lerobot_tiny_hooks.TINY_VOCAB_SIZE:
        raise ValueError(f"tiny vocabulary has {len(vocab)} tokens > {lerobot_tiny_hooks.TINY_VOCAB_SIZE}")
    return vocab


def make_tiny_tokenizer(extra_words: tuple[str, ...] = ()):
    """A WordLevel ``PreTrainedTokenizerFast``: lower-cases, splits words and punctuation, prepends <bos>."""
    from tokenizers import Tokenizer, models, normalizers, pre_tokenizers, processors
    from transformers import PreTrainedTokenizerFast

    vocab = {tok: i for i, tok in enumerate(tiny_vocabulary(extra_words))}
    backend = Tokenizer(models.WordLevel(vocab=vocab, unk_token="<unk>"))
    backend.normalizer = normalizers.Lowercase()
    # words and single punctuation marks: "socket.," -> "socket" "." ","; "-1;" -> "-" "1" ";"
    backend.pre_tokenizer = pre_tokenizers.Sequence(
        [pre_tokenizers.Whitespace(), pre_tokenizers.Punctuation(behavior="isolated")]
    )
    backend.post_processor = processors.TemplateProcessing(
        single="<bos> $A", pair="<bos> $A $B", special_tokens=[("<bos>", vocab["<bos>"])]
    )
    return PreTrainedTokenizerFast(
        tokenizer_object=backend,
        pad_token="<pad>",
        eos_token="<eos>",
        bos_token="<bos>",
        unk_token="<unk>",
        extra_special_tokens=dict(_SMOLVLM_IMAGE_TOKENS),
        model_max_length=512,
    )


# ---------------------------------------------------------------------------------------------------- stats
def aloha_dataset_stats(
    image_shape: tuple[int, int, int], state_dim: int, action_dim: int, seed: int = 0, n: int = 2000
) -> dict[str, dict[str, np.ndarray]]:
    """Plausible ALOHA-like stats computed from synthetic samples (so that min <= q01 <= ... <= max holds).

    Joints: per-dim centre in [-0.6, 0.6] and spread in [0.05, 0.5] rad; every 7th dim (index 6 and 13 for
    14 dims) is a gripper in [0, 1]. Images: per-channel stats of values in [0, 1], shape (C, 1, 1).
    """
    rng = np.random.default_rng(seed)

    def joint_samples(dim: int) -> np.ndarray:
        centre = rng.uniform(-0.6, 0.6, size=dim)
        spread = rng.uniform(0.05, 0.5, size=dim)
        x = centre + spread * rng.standard_normal((n, dim))
        grippers = np.arange(dim) % 7 == 6
        x[:, grippers] = rng.beta(2.0, 2.0, size=(n, int(grippers.sum())))
        return x.astype(np.float32)

    def summarise(x: np.ndarray, keep: tuple[int, ...] = ()) -> dict[str, np.ndarray]:
        def shape(v):
            return np.asarray(v, dtype=np.float32).reshape(keep or v.shape)

        stats = {
            "mean": shape(x.mean(0)),
            "std": shape(x.std(0)),
            "min": shape(x.min(0)),
            "max": shape(x.max(0)),
        }
        for q in (1, 10, 50, 90, 99):
            stats[f"q{q:02d}"] = shape(np.quantile(x, q / 100.0, axis=0))
        stats["count"] = np.array([n], dtype=np.int64)
        return stats

    channels = image_shape[0]
    pixels = np.clip(
        rng.uniform(0.3, 0.6, size=channels) + 0.2 * rng.standard_normal((n, channels)), 0.0, 1.0
    ).astype(np.float32)
    return {
        IMAGE_KEY: summarise(pixels, keep=(channels, 1, 1)),
        STATE_KEY: summarise(joint_samples(state_dim)),
        ACTION_KEY: summarise(joint_samples(action_dim)),
    }


# -------------------------------------------------------------------------------------------------- helpers
def aloha_features(image_shape, state_dim, action_dim):
    from lerobot.configs import FeatureType, PolicyFeature

    inputs = {
        IMAGE_KEY: PolicyFeature(type=FeatureType.VISUAL, shape=tuple(image_shape)),
        STATE_KEY: PolicyFeature(type=FeatureType.STATE, shape=(state_dim,)),
    }
    outputs = {ACTION_KEY: PolicyFeature(type=FeatureType.ACTION, shape=(action_dim,))}
    return inputs, outputs


@contextlib.contextmanager
def _local_tokenizer_in(processor_module, tokenizer_dir: Path):
    """While lerobot's processor factory runs, build its TokenizerProcessorStep from ``tokenizer_dir``.

    The step is still lerobot's own ``TokenizerProcessorStep``; only its ``tokenizer_name`` changes, so the
    saved ``policy_preprocessor.json`` names the local folder and reloads without the Hub.
    """
    original = processor_module.TokenizerProcessorStep

    def make_step(*args, **kwargs):
        kwargs["tokenizer_name"] = str(tokenizer_dir)
        return original(*args, **kwargs)

    processor_module.TokenizerProcessorStep = make_step
    try:
        yield
    finally:
        processor_module.TokenizerProcessorStep = original


def _save_tiny_smolvlm(
    vlm_dir: Path,
    tokenizer,
    *,
    image_size: int,
    vocab_size: int,
    vision_sizes: dict[str, int] | None = None,
    text_sizes: dict[str, int] | None = None,
) -> None:
    """A tiny SmolVLM (config only, weights come from the policy) plus a real SmolVLMProcessor.

    ``vision_sizes`` / ``text_sizes`` override entries of the tiny vision / llama text config (e.g.
    ``hidden_size``, ``num_hidden_layers``, ``patch_size``) for larger-than-test models.
    """
    from transformers import SmolVLMConfig, SmolVLMImageProcessor, SmolVLMProcessor, SmolVLMVideoProcessor

    vision_config = {
        **dict(
            hidden_size=32,
            intermediate_size=64,
            num_hidden_layers=1,
            num_attention_heads=2,
            image_size=image_size,
            patch_size=16,
        ),
        **(vision_sizes or {}),
    }
    scale_factor = 2
    config = SmolVLMConfig(
        vision_config=vision_config,
        text_config={
            **dict(
                model_type="llama",
                hidden_size=64,
                intermediate_size=128,
                num_hidden_layers=2,
                num_attention_heads=4,
                num_key_value_heads=2,
                head_dim=16,
                vocab_size=vocab_size,
                max_position_embeddings=512,
                pad_token_id=tokenizer.pad_token_id,
                bos_token_id=tokenizer.bos_token_id,
                eos_token_id=tokenizer.eos_token_id,
            ),
            **(text_sizes or {}),
        },
        scale_factor=scale_factor,
        image_token_id=tokenizer.convert_tokens_to_ids(_SMOLVLM_IMAGE_TOKENS["image_token"]),
        pad_token_id=tokenizer.pad_token_id,
        tie_word_embeddings=False,
    )
    config.save_pretrained(vlm_dir)
    image_processor = SmolVLMImageProcessor(
        do_resize=False, do_image_splitting=False, max_image_size={"longest_edge": image_size}
    )
    processor = SmolVLMProcessor(
        image_processor=image_processor,
        tokenizer=tokenizer,
        video_processor=SmolVLMVideoProcessor(),
        image_seq_len=(image_size // vision_config["patch_size"]) ** 2 // scale_factor**2,
    )
    processor.save_pretrained(vlm_dir)


# ---------------------------------------------------------------------------------------------------- build
def build_tiny_checkpoint(
    policy_type: str,
    out_dir: Path,
    *,
    image_shape: tuple[int, int, int] = (3, 96, 128),
    state_dim: int = 14,
    action_dim: int = 14,
    chunk_size: int | None = None,
    n_action_steps: int = 5,
    num_steps: int = 3,
    tokenizer_max_length: int | None = None,
    seed: int = 0,
    n_obs_steps: int = 2,
    noise_scheduler: str = "DDPM",
) -> Path:
    """Write a tiny, offline lerobot checkpoint for ``policy_type`` (pi0 | pi05 | smolvla | diffusion | xvla)
    into ``out_dir``.

    ``num_steps`` is the number of flow-matching Euler steps (``num_inference_steps`` for pi0/pi05,
    ``num_steps`` for smolvla, ``num_denoising_steps`` for xvla) or of denoising steps
    (``num_inference_steps`` of diffusion, DDPM by default: ``noise_scheduler`` picks DDIM). Diffusion
    Policy's horizon is ``chunk_size`` and it reads ``n_obs_steps`` frames. ``chunk_size`` defaults to 10 (16
    for diffusion, whose UNet halves it twice). ``tokenizer_max_length`` defaults to 32 (pi0, smolvla, xvla) /
    48 (pi05, whose prompt also holds one token per state dim). Weights are drawn with
    ``torch.manual_seed(seed)``.
    Returns ``out_dir`` (resolved, absolute).
    """
    if policy_type not in POLICY_TYPES:
        raise ValueError(f"policy_type must be one of {POLICY_TYPES}, got {policy_type!r}")
    lerobot_tiny_hooks.install()
    if chunk_size is None:
        chunk_size = 16 if policy_type == "diffusion" else 10
    out_dir = Path(out_dir).expanduser().resolve()
    out_dir.mkdir(parents=True, exist_ok=True)
    image_shape = tuple(int(v) for v in image_shape)
    inputs, outputs = aloha_features(image_shape, state_dim, action_dim)
    max_dim = max(32, state_dim, action_dim)
    common = dict(
        input_features=inputs,
        output_features=outputs,
        n_action_steps=n_action_steps,
        device="cpu",
        push_to_hub=False,
        license="apache-2.0",
        tags=["lerobot-sdn-tiny-test-checkpoint"],
    )
    vla = dict(chunk_size=chunk_size, max_state_dim=max_dim, max_action_dim=max_dim)
    stats = aloha_dataset_stats(image_shape, state_dim, action_dim, seed=seed)
    stats_t = {k: {s: torch.as_tensor(v) for s, v in d.items()} for k, d in stats.items()}
    tokenizer = make_tiny_tokenizer()

    if policy_type in ("pi0", "pi05"):
        tok_dir = out_dir / "tokenizer"
        tokenizer.save_pretrained(tok_dir)
        if policy_type == "pi0":
            from lerobot.policies.pi0 import PI0Config as Config
            from lerobot.policies.pi0 import PI0Policy as Policy
            from lerobot.policies.pi0 import processor_pi0 as proc_mod
            from lerobot.policies.pi0.processor_pi0 import make_pi0_pre_post_processors as make_processors
        else:
            from lerobot.policies.pi05 import PI05Config as Config
            from lerobot.policies.pi05 import PI05Policy as Policy
            from lerobot.policies.pi05 import processor_pi05 as proc_mod
            from lerobot.policies.pi05.processor_pi05 import make_pi05_pre_post_processors as make_processors
        config = Config(
            paligemma_variant=lerobot_tiny_hooks.TINY_VLM_VARIANT,
            action_expert_variant=lerobot_tiny_hooks.TINY_EXPERT_VARIANT,
            dtype="float32",
            num_inference_steps=num_steps,
            image_resolution=(PI_IMAGE_RESOLUTION, PI_IMAGE_RESOLUTION),
            tokenizer_max_length=tokenizer_max_length or (32 if policy_type == "pi0" else 48),
            **common,
            **vla,
        )
        with _local_tokenizer_in(proc_mod, tok_dir):
            preprocessor, postprocessor = make_processors(config, dataset_stats=stats_t)
        extra = {"tokenizer": str(tok_dir)}
    elif policy_type == "smolvla":
        from lerobot.policies.smolvla import SmolVLAConfig as Config
        from lerobot.policies.smolvla import SmolVLAPolicy as Policy
        from lerobot.policies.smolvla.processor_smolvla import make_smolvla_pre_post_processors

        vlm_dir = out_dir / "vlm"
        _save_tiny_smolvlm(
            vlm_dir, tokenizer, image_size=SMOLVLA_IMAGE_SIZE, vocab_size=lerobot_tiny_hooks.TINY_VOCAB_SIZE
        )
        config = Config(
            vlm_model_name=str(vlm_dir),
            load_vlm_weights=False,
            num_vlm_layers=2,
            num_expert_layers=-1,
            self_attn_every_n_layers=2,
            num_steps=num_steps,
            resize_imgs_with_padding=(SMOLVLA_IMAGE_SIZE, SMOLVLA_IMAGE_SIZE),
            tokenizer_max_length=tokenizer_max_length or 32,
            **common,
            **vla,
        )
        preprocessor, postprocessor = make_smolvla_pre_post_processors(config, dataset_stats=stats_t)
        extra = {"vlm": str(vlm_dir)}
    elif policy_type == "diffusion":
        from lerobot.policies.diffusion import DiffusionConfig as Config
        from lerobot.policies.diffusion import DiffusionPolicy as Policy
        from lerobot.policies.diffusion.processor_diffusion import make_diffusion_pre_post_processors

        config = Config(
            horizon=chunk_size,
            n_obs_steps=n_obs_steps,
            drop_n_last_frames=chunk_size - n_action_steps - n_obs_steps + 1,
            pretrained_backbone_weights=None,  # nothing is downloaded: random ResNet-18 with GroupNorm
            use_group_norm=True,
            spatial_softmax_num_keypoints=8,
            down_dims=(16, 32),
            kernel_size=3,
            n_groups=4,
            diffusion_step_embed_dim=16,
            noise_scheduler_type=noise_scheduler,
            num_inference_steps=num_steps,
            **common,
        )
        preprocessor, postprocessor = make_diffusion_pre_post_processors(config, dataset_stats=stats_t)
        extra = {}
    else:
        from lerobot.configs import NormalizationMode
        from lerobot.policies.xvla import XVLAConfig as Config
        from lerobot.policies.xvla import XVLAPolicy as Policy
        from lerobot.policies.xvla.processor_xvla import make_xvla_pre_post_processors

        tok_dir = out_dir / "tokenizer"
        tokenizer.save_pretrained(tok_dir)
        # the BART encoder's padding token is the tokenizer's, as bart-large's is for the released X-VLA
        special = dict(pad_token_id=tokenizer.pad_token_id, bos_token_id=tokenizer.bos_token_id,
                       eos_token_id=tokenizer.eos_token_id)
        text = {**TINY_FLORENCE["text_config"], "vocab_size": lerobot_tiny_hooks.TINY_VOCAB_SIZE, **special}
        config = Config(
            florence_config={"vision_config": TINY_FLORENCE["vision_config"], "text_config": text, **special},
            tokenizer_name=str(tok_dir),
            tokenizer_max_length=tokenizer_max_length or 32,
            action_mode="auto",  # X-VLA's mode for any robot: the 14 joints, padded to max_action_dim inside
            num_denoising_steps=num_steps,
            resize_imgs_with_padding=(XVLA_IMAGE_SIZE, XVLA_IMAGE_SIZE),
            normalization_mapping={"VISUAL": NormalizationMode.IDENTITY, "STATE": NormalizationMode.MEAN_STD,
                                   "ACTION": NormalizationMode.MEAN_STD},
            **TINY_XVLA_HEAD,
            **common,
            **vla,
        )
        preprocessor, postprocessor = make_xvla_pre_post_processors(config, dataset_stats=stats_t)
        extra = {"tokenizer": str(tok_dir)}

    torch.manual_seed(seed)
    policy = Policy(config)
    policy.eval()
    policy.save_pretrained(out_dir)
    preprocessor.save_pretrained(out_dir)
    postprocessor.save_pretrained(out_dir)
    n_params = sum(p.numel() for p in policy.parameters())
    meta = {
        "built_by": "scripts/tiny_checkpoints.py",
        "policy_type": policy_type,
        "random_weights": True,
        "seed": seed,
        "n_params": n_params,
        "needs_hook": policy_type in ("pi0", "pi05"),
        "hook": "PYTHONPATH=scripts/offline_tiny (or lerobot_tiny_hooks.install())",
        "absolute_paths": extra,
        "image_shape": list(image_shape),
        "state_dim": state_dim,
        "action_dim": action_dim,
        "chunk_size": chunk_size,
        "n_action_steps": n_action_steps,
        "num_steps": num_steps,
        **({"n_obs_steps": n_obs_steps, "noise_scheduler": noise_scheduler} if policy_type == "diffusion" else {}),
    }
    (out_dir / "tiny_checkpoint.json").write_text(json.dumps(meta, indent=2) + "\n")
    return out_dir


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--out", type=Path, required=True, help="output folder (DIR/<type> for --type all)")
    parser.add_argument("--type", choices=(*POLICY_TYPES, "all"), default="all")
    parser.add_argument("--image-size", type=int, nargs=2, metavar=("H", "W"), default=(96, 128))
    parser.add_argument("--seed", type=int, default=0)
    parser.add_argument("--chunk-size", type=int, default=None, help="default 10 (diffusion: 16)")
    parser.add_argument("--n-action-steps", type=int, default=5)
    parser.add_argument("--num-steps", type=int, default=3, help="flow-matching Euler steps / denoising steps")
    parser.add_argument("--n-obs-steps", type=int, default=2, help="diffusion: frames of observation history")
    parser.add_argument("--noise-scheduler", choices=("DDPM", "DDIM"), default="DDPM", help="diffusion only")
    args = parser.parse_args(argv)
    torch.set_num_threads(1)

    types = POLICY_TYPES if args.type == "all" else (args.type,)
    for policy_type in types:
        start = time.perf_counter()
        out = build_tiny_checkpoint(
            policy_type,
            args.out / policy_type if args.type == "all" else args.out,
            image_shape=(3, *args.image_size),
            chunk_size=args.chunk_size,
            n_action_steps=args.n_action_steps,
            num_steps=args.num_steps,
            seed=args.seed,
            n_obs_steps=args.n_obs_steps,
            noise_scheduler=args.noise_scheduler,
        )
        n_params = json.loads((out / "tiny_checkpoint.json").read_text())["n_params"]
        print(f"{policy_type}: {out} ({n_params / 1e6:.2f}M params, {time.perf_counter() - start:.1f} s)")
    return 0


if __name__ == "__main__":
    sys.exit(main())
