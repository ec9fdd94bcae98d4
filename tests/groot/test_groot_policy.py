"""SDN inside lerobot's GR00T N1.7, loaded from a real (tiny) checkpoint folder.

The reference is lerobot's own ``GrootPolicy`` and processors from the same folder. lerobot's action head
draws its initial noise with ``torch.randn`` from the global generator, so seeding that generator before its
call and before drawing SDN's candidate noise gives both the same noise, without touching lerobot's code.
"""

import copy

import pytest
import torch
from lerobot.configs.policies import PreTrainedConfig
from lerobot.policies.factory import get_policy_class, make_pre_post_processors
from lerobot.policies.groot import processor_groot as lerobot_groot_processors
from lerobot.policies.groot.modeling_groot import GrootPolicy as LeRobotGrootPolicy
from lerobot.policies.rtc.configuration_rtc import RTCConfig
from lerobot.processor import PolicyProcessorPipeline
from lerobot.processor.converters import batch_to_transition, transition_to_batch

import lerobot_sdn  # noqa: F401  (registers the SDN policy types, as lerobot's CLIs do)
from lerobot_sdn.adapters.groot import SDN_GROOT_INPUTS
from lerobot_sdn.masking.keys import mask_key
from lerobot_sdn.policies.groot.processor_groot import KeepCamerasStep

IMAGE = "observation.images.top"
N = 4
# the tests put the object masks into the batch themselves (no masking step in the preprocessor)
SDN = ["--sdn.enable=true", f"--sdn.num_samples={N}", "--sdn.knn_k=2", "--sdn.top_m=2",
       "--sdn.masking.source=observation"]
# Three words, like GR00T's prompt without an instruction ("perform the task"): real and negative prompts then
# have the same length, so the joint encoding pads neither and the comparison with lerobot's can be exact.
TASK = "insert the peg"


def load(folder, *flags):
    cfg = PreTrainedConfig.from_pretrained(folder, cli_overrides=list(flags))
    cfg.device = "cpu"
    return get_policy_class(cfg.type).from_pretrained(folder, config=cfg).eval(), cfg


def vanilla_preprocessor(folder):
    """lerobot's GR00T preprocessor as saved in the folder, without the plugin's wrapper."""
    return PolicyProcessorPipeline.from_pretrained(folder, config_filename="policy_preprocessor.json",
                                                   to_transition=batch_to_transition,
                                                   to_output=transition_to_batch)


def raw_observation(b=2, seed=0, task=TASK):
    """An observation as lerobot-eval hands it to the preprocessor, with object masks."""
    g = torch.Generator().manual_seed(seed)
    mask = torch.zeros(b, 1, 96, 128)
    mask[:, :, 30:60, 40:80] = 1
    return {IMAGE: torch.rand(b, 3, 96, 128, generator=g),
            "observation.state": torch.randn(b, 14, generator=g), "task": [task] * b, mask_key(IMAGE): mask}


def seeded_noise(b, horizon, width, seeds):
    noise = []
    for seed in seeds:
        torch.manual_seed(seed)
        noise.append(torch.randn(b, horizon, width))
    return torch.stack(noise, dim=1)


def lerobot_chunks(vanilla, batch, seeds, **options):
    """lerobot's whole-horizon GR00T prediction per seed: ``(B, len(seeds), H, action_dim)``."""
    chunks = []
    inputs = vanilla._filter_groot_inputs(batch, include_action=False)
    for seed in seeds:
        torch.manual_seed(seed)
        chunks.append(vanilla._groot_model.get_action(inputs, **options)["action_pred"][..., :14])
    return torch.stack(chunks, dim=1)


@pytest.fixture(scope="module")
def folder(tiny_groot_checkpoint):
    return tiny_groot_checkpoint


@pytest.mark.parametrize("corruption", ["mask", "state", "text"])
def test_candidates_equal_lerobots_action_head_for_the_same_noise(folder, corruption):
    sdn, cfg = load(folder, *SDN, f"--sdn.corruption={corruption}")
    vanilla = LeRobotGrootPolicy.from_pretrained(folder, config=cfg).eval()
    preprocessor, _ = make_pre_post_processors(cfg, pretrained_path=str(folder))
    raw = raw_observation()
    seeds = [11, 12, 13, 14]
    noise = seeded_noise(2, 16, 16, seeds)
    chunk = sdn.predict_action_chunk(preprocessor(copy.deepcopy(raw)), noise=noise)
    step = sdn.last_sdn_step

    reference = vanilla_preprocessor(folder)
    negative_raw = copy.deepcopy(raw)
    if corruption == "mask":
        negative_raw[IMAGE] = raw[IMAGE] * (1 - raw[mask_key(IMAGE)])
    elif corruption == "text":
        negative_raw["task"] = [""] * 2
    negative = reference(negative_raw)
    if corruption == "state":
        negative["state"] = torch.zeros_like(negative["state"])
    torch.testing.assert_close(step.positives, lerobot_chunks(vanilla, reference(copy.deepcopy(raw)), seeds),
                               atol=1e-5, rtol=1e-4)
    torch.testing.assert_close(step.negatives, lerobot_chunks(vanilla, negative, seeds), atol=1e-5, rtol=1e-4)
    assert not torch.allclose(step.positives, step.negatives, atol=1e-4)  # the corruption reached the model
    chosen = step.positives[torch.arange(2), step.selection.index]
    torch.testing.assert_close(chunk, chosen[:, : cfg.n_action_steps])  # cut like lerobot's: executed steps


def test_disabled_sdn_is_bit_identical_to_vanilla(folder):
    plugin, cfg = load(folder)
    vanilla = LeRobotGrootPolicy.from_pretrained(folder, config=cfg).eval()
    plugin_pre, _ = make_pre_post_processors(cfg, pretrained_path=str(folder))
    vanilla_pre = vanilla_preprocessor(folder)
    assert [type(s) for s in plugin_pre.steps] == [type(s) for s in vanilla_pre.steps]
    raw = raw_observation()
    outputs = []
    for policy, preprocessor in ((plugin, plugin_pre), (vanilla, vanilla_pre)):
        batch = preprocessor(copy.deepcopy(raw))
        torch.manual_seed(7)
        policy.reset()
        actions = [policy.select_action(dict(batch)) for _ in range(cfg.n_action_steps + 2)]
        outputs.append(torch.stack(actions))
        torch.manual_seed(8)
        outputs.append(policy.predict_action_chunk(dict(batch)))
    assert torch.equal(outputs[0], outputs[2]) and torch.equal(outputs[1], outputs[3])
    assert plugin.last_sdn_step is None


def test_select_action_keeps_the_action_queue(folder):
    policy, cfg = load(folder, *SDN, "--sdn.corruption=state", "--sdn.seed=3")
    preprocessor, _ = make_pre_post_processors(cfg, pretrained_path=str(folder))
    batch = preprocessor(raw_observation())
    first = policy.select_action(dict(batch))
    step = policy.last_sdn_step
    torch.testing.assert_close(first, step.chunk[:, 0])
    for t in range(1, cfg.n_action_steps):
        torch.testing.assert_close(policy.select_action(dict(batch)), step.chunk[:, t])
        assert policy.last_sdn_step is step  # popped from the queue, no new sampling
    policy.select_action(dict(batch))
    assert policy.last_sdn_step is not step  # queue ran dry: a new replanning step
    assert policy.last_sdn_step.positives.shape == (2, N, cfg.chunk_size, 14)


def test_native_rtc_guides_every_candidate_like_lerobot(folder):
    sdn, cfg = load(folder, *SDN, "--sdn.corruption=state")
    vanilla = LeRobotGrootPolicy.from_pretrained(folder, config=cfg).eval()
    for policy in (sdn, vanilla):
        policy.config.rtc_config = RTCConfig(enabled=True, execution_horizon=6)
    preprocessor, _ = make_pre_post_processors(cfg, pretrained_path=str(folder))
    batch = preprocessor(raw_observation())
    seeds = [21, 22, 23, 24]
    prev = torch.randn(2, 10, 14, generator=torch.Generator().manual_seed(5))
    rtc = {"inference_delay": 2, "prev_chunk_left_over": prev}
    sdn.predict_action_chunk(dict(batch), noise=seeded_noise(2, 16, 16, seeds), **rtc)
    step = sdn.last_sdn_step
    for i, seed in enumerate(seeds):
        torch.manual_seed(seed)
        expected = vanilla.predict_action_chunk(dict(batch), **rtc)
        torch.testing.assert_close(step.positives[:, i, : cfg.n_action_steps], expected, atol=1e-5, rtol=1e-4)
    # GR00T writes the last 6 (execution horizon) leftover steps over the noise, freezes the first 2 (delay)
    torch.testing.assert_close(step.positives[:, :, :2], prev[:, None, 4:6].expand(-1, N, -1, -1))
    unguided = lerobot_chunks(vanilla, batch, seeds)
    assert not torch.allclose(unguided, step.positives, atol=1e-4)  # the leftover steered the candidates


def test_sdn_without_its_preprocessor_step_is_a_clear_error(folder):
    policy, cfg = load(folder, *SDN, "--sdn.corruption=state")
    batch = vanilla_preprocessor(folder)(raw_observation())
    with pytest.raises(KeyError, match=SDN_GROOT_INPUTS):
        policy.select_action(batch)


def test_sdn_step_is_only_in_inference_preprocessors(folder, tmp_path):
    _, cfg = load(folder, *SDN)
    inference, _ = make_pre_post_processors(cfg, pretrained_path=str(folder))
    training, _ = make_pre_post_processors(cfg, pretrained_path=str(folder), dataset_meta=object())
    stats = {"observation.state": {"min": -torch.ones(14), "max": torch.ones(14)},
             "action": {"min": -torch.ones(14), "max": torch.ones(14)}}
    new, _ = make_pre_post_processors(cfg, dataset_stats=stats)
    for preprocessor, expected in ((inference, True), (training, False), (new, True)):
        steps = [type(step) for step in preprocessor.steps]
        assert (KeepCamerasStep in steps) is expected
        if expected:  # right before lerobot's pack step, after the batch (and masking) steps
            assert steps[steps.index(KeepCamerasStep) + 1] is lerobot_groot_processors.GrootN17PackInputsStep


def test_bf16_autocast_candidates_equal_lerobots(folder, monkeypatch):
    """N1.7's default ``use_bf16``: lerobot draws its noise in the backbone's dtype, which a seed does not
    reproduce, so the reference gets SDN's noise through ``torch.randn``, patched for its call only."""
    sdn, cfg = load(folder, *SDN, "--sdn.corruption=state", "--use_bf16=true")
    vanilla = LeRobotGrootPolicy.from_pretrained(folder, config=cfg).eval()
    preprocessor, _ = make_pre_post_processors(cfg, pretrained_path=str(folder))
    batch = preprocessor(raw_observation())
    noise = torch.randn(2, N, 16, 16, generator=torch.Generator().manual_seed(2))
    sdn.predict_action_chunk(dict(batch), noise=noise)
    for i in range(N):
        with monkeypatch.context() as patch:
            patch.setattr(torch, "randn", lambda *args, dtype, **kwargs: noise[:, i].to(dtype))
            expected = vanilla.predict_action_chunk(dict(batch))
        torch.testing.assert_close(sdn.last_sdn_step.positives[:, i, : cfg.n_action_steps], expected.float())

