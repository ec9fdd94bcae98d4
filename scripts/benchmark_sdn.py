#!/usr/bin/env python
"""Latency of batched SDN against one plain call, the naive loop of 2N plain calls, and the batching floor.

``--policy pi0`` (default) builds a mid-sized random PI0 in memory (SigLIP + Gemma shrunk through the test-only
tiny-model hooks; 224x224 image, 48 prompt tokens, chunk 50, 10 Euler steps); ``--policy diffusion`` a
mid-sized random Diffusion Policy (ResNet-18 on a 128x160 centre crop of a 240x320 camera, 2 observed frames,
UNet widths 128/256/512, horizon 64, 10 DDIM steps). Per N it times:

- plain: one vanilla ``predict_action_chunk`` (prefix P at batch 1 + denoising loop E1 at batch 1; the prefix
  is the VLM's KV cache for PI0, the observation encoding for Diffusion Policy);
- SDN: one batched step (negative observation, one prefix pass over [real, negative], the prefix repeated to
  N per condition, one denoising loop over 2N rows, selection);
- naive: 2N plain calls with explicit noises (what SDN computes, without batching);
- floor: P2 + E2N, the prefix at batch 2 plus the loop at 2N rows, i.e. the batched work with no overhead.

It prints SDN / floor (target <= 1.15) and the naive-loop ratio naive / SDN next to its ideal value
2N(P + E1) / (2P + E2N). Times are medians of ``--repeats`` runs after one warm-up, with one intra-op thread by
default. N = 1 has no selection (grounding needs two candidates), so its SDN row times the sampling alone.

``--compile`` instead builds the same model twice, as lerobot builds it with ``--policy.compile_model=false``
and ``=true`` (``--compile-mode``, lerobot's ``compile_mode``), and prints per N (>= 2) one ``compiled`` row:
the eager and the compiled SDN step on the same noises in the same process, their ratio, the compile time (the
first compiled step minus an eager one) and the largest difference between their candidates.
"""

from __future__ import annotations

import argparse
import statistics
import sys
import time
from functools import partial
from pathlib import Path

import torch

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT / "scripts" / "offline_tiny"))

import lerobot_tiny_hooks as hooks  # noqa: E402


def mid_sized_pi0(width: int, depth: int, device: str = "cpu", **settings):
    """A random PI0 with a ``width``-wide, ``depth``-deep PaliGemma LM and a half-width action expert;
    ``settings`` are further ``PI0Config`` fields."""
    head_dim = width // 8
    hooks.TINY_GEMMA[hooks.TINY_VLM_VARIANT].update(width=width, depth=depth, mlp_dim=4 * width, head_dim=head_dim)
    hooks.TINY_GEMMA[hooks.TINY_EXPERT_VARIANT].update(width=width // 2, depth=depth, mlp_dim=2 * width,
                                                       head_dim=head_dim)
    hooks.TINY_SIGLIP.update(hidden_size=width // 2, intermediate_size=2 * width, num_hidden_layers=depth,
                             num_attention_heads=4, patch_size=16)
    hooks.install()
    import lerobot_sdn  # noqa: F401
    from lerobot.configs.types import FeatureType, PolicyFeature
    from lerobot_sdn.policies.pi0.configuration_pi0 import PI0Config
    from lerobot_sdn.policies.pi0.modeling_pi0 import PI0Policy

    cfg = PI0Config(
        paligemma_variant=hooks.TINY_VLM_VARIANT, action_expert_variant=hooks.TINY_EXPERT_VARIANT, device=device,
        chunk_size=50, n_action_steps=10, num_inference_steps=10,
        input_features={"observation.images.top": PolicyFeature(FeatureType.VISUAL, (3, 224, 224)),
                        "observation.state": PolicyFeature(FeatureType.STATE, (14,))},
        output_features={"action": PolicyFeature(FeatureType.ACTION, (14,))}, **settings,
    )
    torch.manual_seed(0)
    return PI0Policy(cfg).eval()


def pi0_observation(tokens: int = 48):
    mask = torch.zeros(1, 1, 224, 224)
    mask[..., 60:140, 80:160] = 1
    return {"observation.images.top": torch.rand(1, 3, 224, 224), "observation.state": torch.randn(1, 14),
            "observation.language.tokens": torch.randint(0, hooks.TINY_VOCAB_SIZE, (1, tokens)),
            "observation.language.attention_mask": torch.ones(1, tokens, dtype=torch.bool),
            "observation.sdn_masks.top": mask}


def mid_sized_diffusion(width: int, depth: int, device: str = "cpu", **settings):
    """A random Diffusion Policy whose UNet has ``depth`` resolutions, ``width`` wide at the first; ``settings``
    are further ``DiffusionConfig`` fields."""
    import lerobot_sdn  # noqa: F401
    from lerobot.configs.types import FeatureType, PolicyFeature
    from lerobot_sdn.policies.diffusion.configuration_diffusion import DiffusionConfig
    from lerobot_sdn.policies.diffusion.modeling_diffusion import DiffusionPolicy

    cfg = DiffusionConfig(
        input_features={"observation.images.top": PolicyFeature(FeatureType.VISUAL, (3, 240, 320)),
                        "observation.state": PolicyFeature(FeatureType.STATE, (14,))},
        output_features={"action": PolicyFeature(FeatureType.ACTION, (14,))},
        device=device, pretrained_backbone_weights=None, use_group_norm=True, crop_shape=(128, 160),
        crop_is_random=False, n_obs_steps=2, horizon=64, n_action_steps=32,
        down_dims=tuple(width * 2**i for i in range(depth)), noise_scheduler_type="DDIM", num_inference_steps=10,
        **settings,
    )
    torch.manual_seed(0)
    return DiffusionPolicy(cfg).to(cfg.device).eval()


def diffusion_observation():
    mask = torch.zeros(1, 2, 1, 240, 320)
    mask[..., 110:170, 150:210] = 1
    return {"observation.images.top": torch.rand(1, 2, 3, 240, 320), "observation.state": torch.randn(1, 2, 14),
            "observation.sdn_masks.top": mask}


FAMILIES = {"pi0": (mid_sized_pi0, pi0_observation), "diffusion": (mid_sized_diffusion, diffusion_observation)}
"""``--policy`` -> (model builder, one observation with its object mask)."""


def enable_sdn(sdn, n: int) -> None:
    """SDN on with ``n`` candidates, k and M cut to what ``n`` allows."""
    sdn.enable, sdn.num_samples = True, n
    sdn.knn_k, sdn.top_m = min(sdn.knn_k, n - 1), min(3, n)


def timed(fn) -> float:
    """Seconds of one call, to the end of its GPU work."""
    start = time.perf_counter()
    fn()
    if torch.cuda.is_available():
        torch.cuda.synchronize()
    return time.perf_counter() - start


def median_seconds(fn, repeats: int) -> float:
    fn()
    return statistics.median(timed(fn) for _ in range(repeats))


def compile_rows(build, width: int, depth: int, batch, samples: list[int], args) -> None:
    """The ``compiled`` rows: one model built eager and one built with ``compile_model=true``, same weights."""
    eager = build(width, depth, device=args.device)
    compiled = build(width, depth, device=args.device, compile_model=True, compile_mode=args.compile_mode)
    sampler = eager.sdn_runner.sampler
    print(f"{'':8} | {'N':>3} | {'eager ms':>8} | {'compiled ms':>11} | {'eager/compiled':>14} | "
          f"{'compile s':>9} | max |candidate difference|")
    for n in samples:
        for policy in (eager, compiled):
            enable_sdn(policy.config.sdn, n)
        noise = torch.randn(1, n, sampler.chunk_size, sampler.noise_dim, device=args.device)
        first = timed(partial(compiled.sdn_step, batch, noise))
        eager_ms = median_seconds(partial(eager.sdn_step, batch, noise), args.repeats)
        compiled_ms = median_seconds(partial(compiled.sdn_step, batch, noise), args.repeats)
        difference = (compiled.last_sdn_step.positives - eager.last_sdn_step.positives).abs().max().item()
        print(f"compiled | {n:>3} | {eager_ms * 1000:8.0f} | {compiled_ms * 1000:11.0f} | "
              f"{eager_ms / compiled_ms:14.2f} | {first - eager_ms:9.1f} | {difference:.2e}", flush=True)


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--policy", choices=sorted(FAMILIES), default="pi0")
    parser.add_argument("--samples", type=int, nargs="+", default=[1, 4, 12, 24], help="values of N")
    parser.add_argument("--width", type=int, default=None,
                        help="pi0: PaliGemma LM width (expert: half), default 256; diffusion: first UNet width, "
                             "default 128")
    parser.add_argument("--depth", type=int, default=None,
                        help="pi0: layers of the LM, the expert and SigLIP, default 4; diffusion: UNet resolutions, "
                             "default 3")
    parser.add_argument("--repeats", type=int, default=3)
    parser.add_argument("--threads", type=int, default=1)
    parser.add_argument("--naive-max-n", type=int, default=24, help="skip the naive loop above this N")
    parser.add_argument("--compile", action="store_true",
                        help="compare the SDN step compiled (compile_model=true) with the eager one instead")
    parser.add_argument("--compile-mode", default="default",
                        help="lerobot's compile_mode for --compile (lerobot's default for pi0 is max-autotune, "
                             "for diffusion reduce-overhead; both autotune or capture CUDA graphs on a GPU)")
    parser.add_argument("--device", default="cpu")
    args = parser.parse_args(argv)
    torch.set_num_threads(args.threads)

    from lerobot.policies.common.flow_matching import euler_integrate

    from lerobot_sdn.adapters.base import SelfIntegratingSampler, sample_candidates
    from lerobot_sdn.core.corruption import negative_observation, stack_observations
    from lerobot_sdn.core.selection import select

    build, observation = FAMILIES[args.policy]
    defaults = {"pi0": (256, 4), "diffusion": (128, 3)}[args.policy]
    width, depth = args.width or defaults[0], args.depth or defaults[1]
    batch = {key: value.to(args.device) if isinstance(value, torch.Tensor) else value
             for key, value in observation().items()}
    if args.compile:
        print(f"{args.policy} (width {width}, depth {depth}) on {args.device}, compile_mode={args.compile_mode!r}, "
              f"{args.threads} thread(s)")
        with torch.no_grad():
            compile_rows(build, width, depth, batch, [n for n in args.samples if n >= 2], args)
        return 0
    policy = build(width, depth, device=args.device)
    sampler = policy.sdn_runner.sampler
    cfg = policy.config
    negative = negative_observation(batch, "mask", ["observation.images.top"])
    pair = stack_observations(batch, negative)
    params = sum(p.numel() for p in policy.parameters()) / 1e6
    print(f"{args.policy} {params:.1f}M params (width {width}, depth {depth}), {sampler.chunk_size} steps per "
          f"chunk, {sampler.num_steps} denoising steps, {args.threads} thread(s)")

    def noise(rows: int, n: int):
        return torch.randn(rows, n, sampler.chunk_size, sampler.noise_dim, device=args.device)

    def integrate(prefix, x):
        if isinstance(sampler, SelfIntegratingSampler):
            return sampler.integrate(prefix, x, inference_delay=None, prev_chunk_left_over=None,
                                     execution_horizon=None)
        return euler_integrate(lambda x_t, t: sampler.velocity(prefix, x_t, t), x, sampler.num_steps)

    with torch.no_grad():
        plain = median_seconds(lambda: policy.predict_action_chunk(batch), args.repeats)
        prefix_1 = median_seconds(lambda: sampler.encode(batch), args.repeats)
        prefix_2 = median_seconds(lambda: sampler.encode(pair), args.repeats)

        def euler_seconds(obs, rows: int) -> float:
            times = []
            for _ in range(args.repeats + 1):
                prefix = sampler.encode(obs).repeat(rows // (2 if obs is pair else 1))
                x = noise(rows, 1).flatten(0, 1)
                start = time.perf_counter()
                integrate(prefix, x)
                times.append(time.perf_counter() - start)
            return statistics.median(times[1:])

        euler_1 = euler_seconds(batch, 1)
        print(f"plain call {plain * 1000:.0f} ms = prefix P {prefix_1 * 1000:.0f} ms + loop E1 {euler_1 * 1000:.0f} ms "
              f"(+ overhead); prefix at batch 2: {prefix_2 * 1000:.0f} ms\n")
        header = (f"{'N':>3} | {'SDN ms':>8} | {'SDN/plain':>9} | {'floor ms':>8} | {'SDN/floor':>9} | "
                  f"{'naive ms':>9} | {'naive/SDN':>9} | {'ideal':>6}")
        print(header)
        print("-" * len(header))
        for n in args.samples:
            euler_2n = euler_seconds(pair, 2 * n)
            floor = prefix_2 + euler_2n
            if n >= 2:
                enable_sdn(cfg.sdn, n)
                sdn = median_seconds(lambda: policy.sdn_step(batch), args.repeats)
                cfg.sdn.enable = False
            else:
                def sample_only():
                    both = sample_candidates(sampler, pair, torch.cat([noise(1, 1), noise(1, 1)]))
                    return select(both[:1], None, stages="smoothness")

                sdn = median_seconds(sample_only, args.repeats)
            ideal = 2 * n * (prefix_1 + euler_1) / (2 * prefix_1 + euler_2n)
            if n <= args.naive_max_n:
                naive = median_seconds(lambda: [policy.predict_action_chunk(o, noise=noise(1, 1)[:, 0])
                                                for o in (batch, negative) for _ in range(n)], 1)
                naive_cols = f"{naive * 1000:9.0f} | {naive / sdn:9.2f}"
            else:
                naive_cols = f"{'-':>9} | {'-':>9}"
            print(f"{n:>3} | {sdn * 1000:8.0f} | {sdn / plain:9.2f} | {floor * 1000:8.0f} | {sdn / floor:9.2f} | "
                  f"{naive_cols} | {ideal:6.2f}", flush=True)
    return 0


if __name__ == "__main__":
    sys.exit(main())
