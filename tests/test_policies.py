"""SDN inside lerobot's PI0 / PI05 / SmolVLA, loaded from real (tiny) checkpoint folders.

The reference everywhere is lerobot's own policy class, loaded from the same folder and called one noise at
a time through its public ``predict_action_chunk(batch, noise=...)``. The tests that need no noise argument
run X-VLA too (its candidates are checked in tests/xvla).
"""

import importlib

import pytest
import torch
from lerobot.configs.policies import PreTrainedConfig
from lerobot.policies.factory import get_policy_class, make_pre_post_processors
from lerobot.policies.rtc.configuration_rtc import RTCConfig

import lerobot_sdn  # noqa: F401  (registers the SDN policy types, as lerobot's CLIs do)
from lerobot_sdn.core.corruption import negative_observation
from lerobot_sdn.masking.keys import mask_key

IMAGE = "observation.images.top"
VANILLA = {"pi0": "PI0Policy", "pi05": "PI05Policy", "smolvla": "SmolVLAPolicy", "xvla": "XVLAPolicy"}


def vanilla_class(policy_type):
    module = importlib.import_module(f"lerobot.policies.{policy_type}.modeling_{policy_type}")
    return getattr(module, VANILLA[policy_type])


def load(folder, *flags):
    # The tests put the object masks into the batch themselves, so no masking step joins the preprocessor
    cfg = PreTrainedConfig.from_pretrained(folder, cli_overrides=["--sdn.masking.source=observation", *flags])
    cfg.device = "cpu"
    return get_policy_class(cfg.type).from_pretrained(folder, config=cfg).eval(), cfg


def observation(folder, cfg, b=2, seed=0):
    """A preprocessed batch as lerobot-eval hands it to the policy, plus object masks."""
    g = torch.Generator().manual_seed(seed)
    c, h, w = cfg.input_features[IMAGE].shape
    raw = {IMAGE: torch.rand(b, c, h, w, generator=g), "observation.state": torch.randn(b, 14, generator=g),
           "task": ["insert the peg into the socket"] * b}
    preprocessor, _ = make_pre_post_processors(cfg, pretrained_path=str(folder))
    batch = preprocessor(raw)
    mask = torch.zeros(b, 1, h, w)
    mask[:, :, h // 4 : h // 2, w // 3 : w // 2] = 1
    batch[mask_key(IMAGE)] = mask
    return batch


def one_env(batch, b):
    return {k: v[b : b + 1] if isinstance(v, torch.Tensor) else [v[b]] if isinstance(v, list) else v
            for k, v in batch.items()}


@pytest.fixture(params=["pi0", "pi05", "smolvla"])
def checkpoint(request, tiny_checkpoints):
    return request.param, tiny_checkpoints[request.param]


@pytest.fixture(params=["pi0", "pi05", "smolvla", "xvla"])
def any_checkpoint(request, tiny_checkpoints, tiny_xvla):
    return request.param, {**tiny_checkpoints, "xvla": tiny_xvla}[request.param]


def test_batched_candidates_equal_vanilla_calls_one_noise_at_a_time(checkpoint):
    policy_type, folder = checkpoint
    sdn, cfg = load(folder, "--sdn.enable=true", "--sdn.num_samples=4", "--sdn.knn_k=2", "--sdn.top_m=2")
    vanilla = vanilla_class(policy_type).from_pretrained(folder, config=cfg).eval()
    batch = observation(folder, cfg)
    noise = torch.randn(2, 4, cfg.chunk_size, cfg.max_action_dim, generator=torch.Generator().manual_seed(1))
    step = sdn.sdn_step(batch, noise)
    negative = negative_observation(batch, "mask", [IMAGE])
    for b in range(2):
        for i in range(4):
            real = vanilla.predict_action_chunk(one_env(batch, b), noise=noise[b : b + 1, i])
            masked = vanilla.predict_action_chunk(one_env(negative, b), noise=noise[b : b + 1, i])
            torch.testing.assert_close(step.positives[b, i], real[0], atol=1e-5, rtol=1e-4)
            torch.testing.assert_close(step.negatives[b, i], masked[0], atol=1e-5, rtol=1e-4)
    assert not torch.allclose(step.positives, step.negatives)  # the mask reached the model
    torch.testing.assert_close(step.chunk, step.positives[torch.arange(2), step.selection.index])


def test_disabled_sdn_is_bit_identical_to_vanilla(any_checkpoint):
    policy_type, folder = any_checkpoint
    plugin, cfg = load(folder)
    vanilla = vanilla_class(policy_type).from_pretrained(folder, config=cfg).eval()
    batch = observation(folder, cfg)
    outputs = []
    for policy in (plugin, vanilla):
        torch.manual_seed(7)
        policy.reset()
        outputs.append(torch.stack([policy.select_action(dict(batch)) for _ in range(cfg.n_action_steps + 2)]))
        torch.manual_seed(8)
        outputs.append(policy.predict_action_chunk(dict(batch)))
    assert torch.equal(outputs[0], outputs[2]) and torch.equal(outputs[1], outputs[3])
    assert plugin.last_sdn_step is None


def test_select_action_keeps_the_action_queue(any_checkpoint):
    _, folder = any_checkpoint
    policy, cfg = load(folder, "--sdn.enable=true", "--sdn.num_samples=4", "--sdn.knn_k=2", "--sdn.top_m=2",
                       "--sdn.seed=3")
    batch = observation(folder, cfg)
    first = policy.select_action(dict(batch))
    step = policy.last_sdn_step
    torch.testing.assert_close(first, step.chunk[:, 0])
    for t in range(1, cfg.n_action_steps):
        torch.testing.assert_close(policy.select_action(dict(batch)), step.chunk[:, t])
        assert policy.last_sdn_step is step  # popped from the queue, no new sampling
    policy.select_action(dict(batch))
    assert policy.last_sdn_step is not step  # queue ran dry: a new replanning step
    policy.reset()
    policy.select_action(dict(batch))
    assert policy.last_sdn_step.positives.shape == (2, 4, cfg.chunk_size, 14)


def test_seeded_sdn_is_reproducible(any_checkpoint):
    _, folder = any_checkpoint
    chunks = []
    for _ in range(2):
        policy, cfg = load(folder, "--sdn.enable=true", "--sdn.num_samples=3", "--sdn.knn_k=1", "--sdn.top_m=2",
                           "--sdn.seed=11")
        chunks.append(policy.predict_action_chunk(observation(folder, cfg)))
    assert torch.equal(chunks[0], chunks[1])


def test_mask_corruption_without_masks_is_a_clear_error(any_checkpoint):
    _, folder = any_checkpoint
    policy, cfg = load(folder, "--sdn.enable=true", "--sdn.num_samples=4", "--sdn.knn_k=2", "--sdn.top_m=2")
    batch = observation(folder, cfg)
    del batch[mask_key(IMAGE)]
    with pytest.raises(KeyError, match="observation.sdn_masks.top"):
        policy.select_action(batch)


def test_wrong_noise_shape_is_refused(any_checkpoint):
    _, folder = any_checkpoint
    policy, cfg = load(folder, "--sdn.enable=true", "--sdn.num_samples=4", "--sdn.knn_k=2", "--sdn.top_m=2")
    with pytest.raises(ValueError, match="one noise per candidate"):
        policy.predict_action_chunk(observation(folder, cfg), noise=torch.randn(2, cfg.chunk_size, cfg.max_action_dim))


@pytest.mark.parametrize("corruption", ["text", "state"])
def test_text_and_state_corruptions_reach_the_model(tiny_checkpoints, corruption):
    folder = tiny_checkpoints["pi0"]
    sdn, cfg = load(folder, "--sdn.enable=true", "--sdn.num_samples=3", "--sdn.knn_k=1", "--sdn.top_m=2",
                    f"--sdn.corruption={corruption}")
    vanilla = vanilla_class("pi0").from_pretrained(folder, config=cfg).eval()
    batch = observation(folder, cfg, b=1)
    noise = torch.randn(1, 3, cfg.chunk_size, cfg.max_action_dim)
    step = sdn.sdn_step(batch, noise)
    negative = negative_observation(batch, corruption, [IMAGE])
    expected = vanilla.predict_action_chunk(negative, noise=noise[:, 2])
    torch.testing.assert_close(step.negatives[0, 2], expected[0], atol=1e-5, rtol=1e-4)
    assert not torch.allclose(step.negatives, step.positives)


@pytest.mark.parametrize("corruption", ["text", "state"])
def test_pi05_refuses_prompt_corruptions_at_config_time(tiny_checkpoints, corruption):
    with pytest.raises(Exception) as caught:
        load(tiny_checkpoints["pi05"], "--sdn.enable=true", f"--sdn.corruption={corruption}")
    assert "sdn.corruption" in str(caught.value) + str(caught.value.__cause__ or "")


def test_rtc_guidance_composes_with_sdn(tiny_checkpoints):
    """With RTC on, every candidate is the RTC-guided chunk of its own noise, toward the same leftover."""
    folder = tiny_checkpoints["pi0"]
    sdn, cfg = load(folder, "--sdn.enable=true", "--sdn.num_samples=3", "--sdn.knn_k=1", "--sdn.top_m=2")
    vanilla = vanilla_class("pi0").from_pretrained(folder, config=cfg).eval()
    for policy in (sdn, vanilla):
        policy.config.rtc_config = RTCConfig(enabled=True, execution_horizon=4)
        policy.init_rtc_processor()
    batch = observation(folder, cfg, b=1)
    noise = torch.randn(1, 3, cfg.chunk_size, cfg.max_action_dim)
    prev = torch.randn(1, 6, 14)
    rtc = {"inference_delay": 2, "prev_chunk_left_over": prev, "execution_horizon": 4}
    chunk = sdn.predict_action_chunk(batch, noise=noise, **rtc)
    step = sdn.last_sdn_step
    for i in range(3):
        expected = vanilla.predict_action_chunk(batch, noise=noise[:, i], **rtc)
        torch.testing.assert_close(step.positives[0, i], expected[0], atol=1e-5, rtol=1e-4)
    unguided = vanilla.predict_action_chunk(batch, noise=noise[:, 0])
    assert not torch.allclose(unguided[0], step.positives[0, 0])  # guidance changed the candidates
    torch.testing.assert_close(chunk[0], step.positives[0, step.selection.index[0]])


def test_environments_without_object_masks_run_stage_two_alone(tiny_checkpoints):
    from lerobot_sdn.core.selection import select
    from lerobot_sdn.masking.keys import MASKS_MISSING_KEY

    folder = tiny_checkpoints["pi0"]
    policy, cfg = load(folder, "--sdn.enable=true", "--sdn.num_samples=6", "--sdn.knn_k=2", "--sdn.top_m=2")
    batch = observation(folder, cfg)
    batch[MASKS_MISSING_KEY] = torch.tensor([True, False])
    step = policy.sdn_step(batch)
    g, s = cfg.sdn.horizons(cfg.chunk_size, cfg.n_action_steps)
    smooth = select(step.positives[:1], None, stages="smoothness", smoothness_horizon=s)
    full = select(step.positives[1:], step.negatives[1:], knn_k=2, top_m=2, grounding_horizon=g,
                  smoothness_horizon=s)
    assert step.selection.index.tolist() == [smooth.index.item(), full.index.item()]
    assert torch.isnan(step.selection.grounding[0]).all() and not torch.isnan(step.selection.grounding[1]).any()
    torch.testing.assert_close(step.chunk, step.positives[torch.arange(2), step.selection.index])
    cfg.sdn.method = "pcd"
    with pytest.raises(RuntimeError, match="object masks are missing for environments \\[0\\]"):
        policy.sdn_step(batch)
