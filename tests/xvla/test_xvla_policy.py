"""SDN inside lerobot's X-VLA, loaded from a real (tiny) checkpoint folder.

The reference is lerobot's own ``XVLAPolicy`` loaded from the same folder. It takes no noise argument:
``XVLAModel.generate_actions`` draws its initial noise with ``torch.randn`` from torch's global generator, as
the first random draw of the call (nothing before it draws in eval mode). So each candidate's noise is drawn
as ``torch.manual_seed(seed); torch.randn(1, chunk_size, dim_action)``, the shape, dtype (float32) and
device (CPU) lerobot draws for one environment, and the reference is ``torch.manual_seed(seed)`` followed by
lerobot's public ``predict_action_chunk`` on that one environment, which integrates exactly that noise with
lerobot's own loop. A wrong seeding or noise layout would show as O(1) differences, not rounding.

The guarantees that need no noise argument (SDN off bit-identical to lerobot, the action queue, seeding,
refused noise shapes, missing masks) run for X-VLA with the other families in tests/test_policies.py.
"""

import json
import subprocess
import sys

import pytest
import torch
from lerobot.configs.policies import PreTrainedConfig
from lerobot.policies.factory import get_policy_class, make_pre_post_processors
from lerobot.policies.xvla.modeling_xvla import XVLAPolicy as LeRobotXVLAPolicy
from lerobot.rollout.inference.rtc import supports_rtc_inference
from lerobot.utils.constants import OBS_LANGUAGE_ATTENTION_MASK, OBS_LANGUAGE_TOKENS
from transformers import AutoTokenizer

import lerobot_sdn  # noqa: F401  (registers the SDN policy types, as lerobot's CLIs do)
from lerobot_sdn.adapters.xvla import hidden_tokens_as_padding
from lerobot_sdn.core.corruption import negative_observation
from lerobot_sdn.masking.keys import mask_key
from lerobot_sdn.plumbing.persistence import SDN_CONFIG_NAME

IMAGE = "observation.images.top"
SDN4 = ("--sdn.enable=true", "--sdn.num_samples=4", "--sdn.knn_k=2", "--sdn.top_m=2")


def load(folder, *flags):
    # the tests bring their own object masks, so no masking step joins the preprocessor
    cfg = PreTrainedConfig.from_pretrained(folder, cli_overrides=["--sdn.masking.source=observation", *flags])
    return get_policy_class(cfg.type).from_pretrained(folder, config=cfg).eval(), cfg


def observation(folder, cfg, b=2, seed=0):
    """A preprocessed batch as lerobot-eval hands it to the policy, plus object masks."""
    g = torch.Generator().manual_seed(seed)
    preprocessor, _ = make_pre_post_processors(cfg, pretrained_path=str(folder))
    batch = preprocessor({IMAGE: torch.rand(b, 3, 96, 128, generator=g),
                          "observation.state": torch.randn(b, 14, generator=g),
                          "task": ["insert the peg into the socket"] * b})
    mask = torch.zeros(b, 1, 96, 128)
    mask[:, :, 20:60, 30:80] = 1
    batch[mask_key(IMAGE)] = mask
    return batch


def one_env(batch, b):
    return {k: v[b : b + 1] if isinstance(v, torch.Tensor) and v.ndim else [v[b]] if isinstance(v, list)
            else v for k, v in batch.items()}


def seeded_noise(seed, cfg):
    torch.manual_seed(seed)
    return torch.randn(1, cfg.chunk_size, cfg.max_action_dim)  # action_mode=auto: max_action_dim wide


def lerobot_chunk(vanilla, batch, seed):
    """lerobot's own sampler, whose internal ``torch.randn`` yields ``seeded_noise(seed, cfg)``."""
    torch.manual_seed(seed)
    return vanilla.predict_action_chunk(batch)


def expected_negative(batch, corruption, cfg):
    """The negative observation as lerobot's X-VLA should read it: for ``text``, every instruction token is
    the padding token of lerobot's tokenizer (X-VLA's encoder attends to every position: adapters/xvla)."""
    if corruption != "text":
        return negative_observation(batch, corruption, [IMAGE])
    pad = AutoTokenizer.from_pretrained(cfg.tokenizer_name).pad_token_id
    return {**batch, OBS_LANGUAGE_TOKENS: torch.full_like(batch[OBS_LANGUAGE_TOKENS], pad)}


@pytest.mark.parametrize("corruption", ["mask", "text", "state"])
def test_batched_candidates_equal_lerobot_one_noise_at_a_time(tiny_xvla, corruption):
    sdn, cfg = load(tiny_xvla, *SDN4, f"--sdn.corruption={corruption}")
    vanilla = LeRobotXVLAPolicy.from_pretrained(tiny_xvla, config=cfg).eval()
    batch = observation(tiny_xvla, cfg)
    seeds = [[100 + 10 * b + i for i in range(4)] for b in range(2)]
    noise = torch.stack([torch.cat([seeded_noise(seed, cfg) for seed in row]) for row in seeds])
    with torch.no_grad():
        step = sdn.sdn_step(batch, noise)
    assert step.positives.shape == (2, 4, cfg.chunk_size, 14)  # the 14 ALOHA dims of the 32 it denoises
    negative = expected_negative(batch, corruption, cfg)
    for b in range(2):
        for i in range(4):
            real = lerobot_chunk(vanilla, one_env(batch, b), seeds[b][i])
            fake = lerobot_chunk(vanilla, one_env(negative, b), seeds[b][i])
            torch.testing.assert_close(step.positives[b, i], real[0], atol=1e-5, rtol=1e-4)
            torch.testing.assert_close(step.negatives[b, i], fake[0], atol=1e-5, rtol=1e-4)
    assert not torch.allclose(step.positives, step.negatives)  # the corruption reached the model
    torch.testing.assert_close(step.chunk, step.positives[torch.arange(2), step.selection.index])


def test_predict_action_chunk_takes_the_candidates_noise(tiny_xvla):
    policy, cfg = load(tiny_xvla, *SDN4)
    batch = observation(tiny_xvla, cfg, b=1)
    noise = torch.randn(1, 4, cfg.chunk_size, cfg.max_action_dim)
    chunk = policy.predict_action_chunk(batch, noise=noise)
    assert torch.equal(policy.last_sdn_step.noise, noise)  # lerobot's own predict_action_chunk ignores noise
    torch.testing.assert_close(chunk, policy.last_sdn_step.chunk)


VANILLA_LOAD = """
import json, sys
import lerobot.policies  # lerobot's own registrations, as its CLIs import them
from lerobot.configs.policies import PreTrainedConfig
from lerobot.policies.factory import get_policy_class
cfg = PreTrainedConfig.from_pretrained(sys.argv[1])
policy = get_policy_class(cfg.type).from_pretrained(sys.argv[1], config=cfg)  # strict state-dict load
print(json.dumps({"config": type(cfg).__module__, "policy": type(policy).__module__,
                  "chunk_size": cfg.chunk_size}))
"""


def test_plugin_saved_checkpoint_loads_in_vanilla_lerobot(tiny_xvla, tmp_path):
    policy, _ = load(tiny_xvla, *SDN4, "--chunk_size=8", "--n_action_steps=4")
    policy.save_pretrained(tmp_path)
    assert "sdn" not in json.loads((tmp_path / "config.json").read_text())
    sidecar = json.loads((tmp_path / SDN_CONFIG_NAME).read_text())
    assert (sidecar["enable"], sidecar["num_samples"]) == (True, 4)
    out = subprocess.run([sys.executable, "-c", VANILLA_LOAD, str(tmp_path)], capture_output=True, text=True,
                         check=True)
    assert json.loads(out.stdout.strip().splitlines()[-1]) == {
        "config": "lerobot.policies.xvla.configuration_xvla", "policy": "lerobot.policies.xvla.modeling_xvla",
        "chunk_size": 8}
    reloaded, cfg = load(tmp_path)  # and the plugin reads the sidecar back
    assert (cfg.sdn.enable, cfg.sdn.num_samples, cfg.chunk_size) == (True, 4, 8)


def _refusal(folder, *flags):
    with pytest.raises(Exception) as caught:
        load(folder, *flags)
    return str(caught.value) + str(caught.value.__cause__ or "")


def test_state_corruption_needs_a_policy_that_reads_the_state(tiny_xvla):
    message = _refusal(tiny_xvla, "--sdn.enable=true", "--sdn.corruption=state", "--use_proprio=false")
    assert "sdn.corruption: 'state'" in message and "use_proprio=false" in message


@pytest.mark.parametrize("method", ["pcd", "best_of_n_random"])
def test_selecting_baselines_run(tiny_xvla, method):
    policy, cfg = load(tiny_xvla, *SDN4, f"--sdn.method={method}")
    with torch.no_grad():
        step = policy.sdn_step(observation(tiny_xvla, cfg))
    assert step.chunk.shape == (2, cfg.chunk_size, 14) and step.method == method
    assert (step.negatives is not None) == (method == "pcd")


def test_rtc_is_refused_in_one_sentence(tiny_xvla):
    policy, cfg = load(tiny_xvla, *SDN4)
    assert not supports_rtc_inference(policy)  # lerobot-rollout --inference.type=rtc stops before SDN runs
    with pytest.raises(ValueError, match="lerobot's X-VLA has no RTC; run it with --inference.type=sync"):
        policy.sdn_step(observation(tiny_xvla, cfg, b=1), inference_delay=2,
                        prev_chunk_left_over=torch.zeros(1, 4, 14))


def test_hidden_tokens_become_padding_and_a_padding_mismatch_is_an_error():
    tokens = torch.tensor([[5, 6, 0, 0], [7, 8, 9, 4]])
    shown = torch.tensor([[1, 1, 0, 0], [0, 0, 0, 0]])  # row 1: the instruction hidden by the text corruption
    batch = {OBS_LANGUAGE_TOKENS: tokens, OBS_LANGUAGE_ATTENTION_MASK: shown}
    assert hidden_tokens_as_padding(batch, 0)[OBS_LANGUAGE_TOKENS].tolist() == [[5, 6, 0, 0], [0, 0, 0, 0]]
    with pytest.raises(ValueError, match="pads with ids \\[0\\] where X-VLA's Florence-2 text config has "
                                         "pad_token_id=1"):
        hidden_tokens_as_padding(batch, 1)


def test_the_encoder_runs_once_over_real_and_negative(tiny_xvla, monkeypatch):
    policy, cfg = load(tiny_xvla, *SDN4)
    calls = []
    forward_vlm = policy.model.forward_vlm

    def counted(input_ids, *args):
        calls.append(input_ids.shape[0])
        return forward_vlm(input_ids, *args)

    monkeypatch.setattr(policy.model, "forward_vlm", counted)
    with torch.no_grad():
        policy.sdn_step(observation(tiny_xvla, cfg))
    assert calls == [4]  # 2 environments, real and negative stacked; the 4 candidates share them
