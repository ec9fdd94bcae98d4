"""CFG, WNG and ACG on tiny checkpoints, against direct computations with lerobot's own policy classes.

With one Euler step (``t = 1 -> 0``, ``dt = -1``) a plain chunk is ``noise - v(noise, 1)``, so lerobot's own
``predict_action_chunk(noise=...)`` yields the velocity of each branch: the conditional one on the batch, the
perturbed one on a changed batch (CFG) or with the test's own perturbation of the vanilla model (WNG, ACG).
"""

import sys
from pathlib import Path

import pytest
import torch

sys.path.insert(0, str(Path(__file__).resolve().parents[2]))  # tests/: reuse the policy-test helpers
from test_policies import load, observation, vanilla_class

from lerobot_sdn.core.corruption import hide_instruction
from lerobot_sdn.plumbing.errors import SDNConfigError

WEIGHT = 1.5
SEED = 5


def expert_layers(policy):
    return policy.model.paligemma_with_expert.gemma_expert.model.layers


def add_known_noise(layers, std, generator):
    """The WNG perturbation written out: noise from ``generator`` added to the layers' input hidden states."""

    def hook(module, args, kwargs):
        hidden = args[0]
        return (hidden + std * torch.randn(hidden.shape, generator=generator), *args[1:]), kwargs

    return [layer.register_forward_pre_hook(hook, with_kwargs=True) for layer in layers]


def identity_attention(layers, num_actions):
    """The ACG perturbation written out: an action token's attention output is its own value, projected."""

    def hook(module, args, kwargs, output):
        hidden = args[0]
        b, s, _ = hidden.shape
        heads, kv_heads = module.config.num_attention_heads, module.config.num_key_value_heads
        value = module.v_proj(hidden).view(b, s, kv_heads, module.head_dim)
        own = module.o_proj(value.repeat_interleave(heads // kv_heads, dim=2).reshape(b, s, -1))
        attended, weights = output
        return torch.cat([attended[:, :-num_actions], own[:, -num_actions:]], dim=1), weights

    return [layer.self_attn.register_forward_hook(hook, with_kwargs=True) for layer in layers]


def one_step_velocity(policy, batch, noise):
    with torch.no_grad():
        return noise[..., :14] - policy.predict_action_chunk(batch, noise=noise)


def direct_perturbed_velocity(method, vanilla, batch, noise, cfg):
    if method == "cfg":
        return one_step_velocity(vanilla, hide_instruction(batch), noise)
    layers = expert_layers(vanilla)
    handles = (
        add_known_noise([layers[1]], 0.7, torch.Generator().manual_seed(SEED))
        if method == "wng"
        else identity_attention([layers[0], layers[1]], cfg.chunk_size)
    )
    try:
        return one_step_velocity(vanilla, batch, noise)
    finally:
        for handle in handles:
            handle.remove()


FLAGS = {
    "cfg": [],
    "wng": ["--sdn.wng.layers=[1]", "--sdn.wng.noise_std=0.7"],
    "acg": ["--sdn.acg.layers=[0,1]"],
}
STEPS_FLAG = {"pi0": "--num_inference_steps=1", "pi05": "--num_inference_steps=1", "smolvla": "--num_steps=1"}


@pytest.mark.parametrize(
    ("policy_type", "method"),
    [("pi0", "cfg"), ("pi0", "wng"), ("pi0", "acg"), ("pi05", "acg"), ("smolvla", "cfg")],
)
def test_guided_velocity_is_v_plus_w_times_v_minus_perturbed(tiny_checkpoints, policy_type, method):
    folder = tiny_checkpoints[policy_type]
    guided, cfg = load(
        folder,
        STEPS_FLAG[policy_type],
        "--sdn.enable=true",
        f"--sdn.method={method}",
        f"--sdn.{method}.weight={WEIGHT}",
        f"--sdn.seed={SEED}",
        *FLAGS[method],
    )
    vanilla = vanilla_class(policy_type).from_pretrained(folder, config=cfg).eval()
    batch = observation(folder, cfg)
    noise = torch.randn(2, 1, cfg.chunk_size, cfg.max_action_dim, generator=torch.Generator().manual_seed(1))
    with torch.no_grad():
        chunk = guided.predict_action_chunk(batch, noise=noise)
    v = one_step_velocity(vanilla, batch, noise[:, 0])
    v_perturbed = direct_perturbed_velocity(method, vanilla, batch, noise[:, 0], cfg)
    assert (v - v_perturbed).abs().max() > 1e-3  # the perturbation reached the model
    torch.testing.assert_close(
        chunk, noise[:, 0, :, :14] - (v + WEIGHT * (v - v_perturbed)), atol=2e-5, rtol=1e-4
    )
    assert guided.last_sdn_step.method == method and guided.last_sdn_step.positives.shape[1] == 1


@pytest.mark.parametrize(
    ("policy_type", "method"),
    [("pi0", "cfg"), ("pi0", "wng"), ("pi0", "acg"), ("pi05", "wng"), ("smolvla", "cfg")],
)
def test_weight_zero_reproduces_the_plain_sampler_exactly(tiny_checkpoints, policy_type, method):
    folder = tiny_checkpoints[policy_type]
    guided, cfg = load(
        folder,
        "--sdn.enable=true",
        f"--sdn.method={method}",
        f"--sdn.{method}.weight=0",
        *{"cfg": [], "wng": ["--sdn.wng.layers=[0,1]"], "acg": ["--sdn.acg.layers=[1]"]}[method],
    )
    vanilla = vanilla_class(policy_type).from_pretrained(folder, config=cfg).eval()
    batch = observation(folder, cfg)
    noise = torch.randn(2, 1, cfg.chunk_size, cfg.max_action_dim, generator=torch.Generator().manual_seed(2))
    with torch.no_grad():
        chunk = guided.predict_action_chunk(batch, noise=noise)
        plain = vanilla.predict_action_chunk(batch, noise=noise[:, 0])
    assert torch.equal(chunk, plain)


@pytest.mark.parametrize(
    ("policy_type", "method", "message"),
    [
        ("pi0", "acg", r"sdn.acg.layers: the action expert has 2 layers \(0..1\), got \[7, 9, 11\]"),
        ("pi0", "wng", r"sdn.wng.layers: the action expert has 2 layers \(0..1\), got \[7, 9, 11\]"),
    ],
)
def test_unavailable_guidance_is_a_setting_error_when_the_policy_is_built(tiny_checkpoints, policy_type, method,
                                                                          message):
    folder = tiny_checkpoints[policy_type]
    with pytest.raises(SDNConfigError, match=message) as caught:
        load(folder, "--sdn.enable=true", f"--sdn.method={method}")
    assert "\n" not in str(caught.value) and caught.value.fix


def test_guidance_samples_one_candidate_per_environment(tiny_checkpoints):
    folder = tiny_checkpoints["pi0"]
    policy, cfg = load(folder, "--sdn.enable=true", "--sdn.method=cfg", "--sdn.num_samples=6")
    assert policy.sdn_runner.noise_shape(3) == (3, 1, cfg.chunk_size, cfg.max_action_dim)
    with pytest.raises(ValueError, match="one noise per candidate"):
        policy.predict_action_chunk(observation(folder, cfg), noise=torch.randn(2, 6, cfg.chunk_size, 32))
