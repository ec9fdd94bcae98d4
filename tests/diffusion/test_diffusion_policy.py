"""SDN inside lerobot's Diffusion Policy (DDPM and DDIM), loaded from real (tiny) checkpoint folders.

The reference is lerobot's own ``DiffusionPolicy`` loaded from the same folder and called one noise at a time
through its public ``predict_action_chunk(batch, noise=...)``; for DDPM its per-step noise comes from torch's
global generator, seeded with the candidate's per-step seed (``step_noise_seed``) right before the call.
"""

import pytest
import torch
from lerobot.configs.policies import PreTrainedConfig
from lerobot.policies.diffusion.modeling_diffusion import DiffusionPolicy as LeRobotDiffusionPolicy
from lerobot.policies.factory import get_policy_class, make_pre_post_processors

import lerobot_sdn  # noqa: F401  (registers the SDN policy types, as lerobot's CLIs do)
from lerobot_sdn.adapters.base import sample_candidates
from lerobot_sdn.adapters.diffusion import step_noise_seed
from lerobot_sdn.core.corruption import negative_observation, stack_observations
from lerobot_sdn.masking.keys import MASKS_MISSING_KEY, mask_key

IMAGE = "observation.images.top"
STATE = "observation.state"
SDN4 = ("--sdn.enable=true", "--sdn.num_samples=4", "--sdn.knn_k=2", "--sdn.top_m=2")


def load(folder, *flags):
    # the tests bring their own object masks, so no masking step joins the preprocessor
    cfg = PreTrainedConfig.from_pretrained(folder, cli_overrides=["--sdn.masking.source=observation", *flags])
    return get_policy_class(cfg.type).from_pretrained(folder, config=cfg).eval(), cfg


def frames(folder, cfg, n, b=2, seed=0):
    """``n`` preprocessed single-frame observations, each with its own object mask."""
    g = torch.Generator().manual_seed(seed)
    preprocessor, _ = make_pre_post_processors(cfg, pretrained_path=str(folder))
    c, h, w = cfg.input_features[IMAGE].shape
    out = []
    for i in range(n):
        batch = preprocessor({IMAGE: torch.rand(b, c, h, w, generator=g), STATE: torch.randn(b, 14, generator=g),
                              "task": ["pick up the cube"] * b})
        mask = torch.zeros(b, 1, h, w)
        mask[:, :, 10 + 5 * i : 40 + 5 * i, 20 + 7 * i : 60 + 7 * i] = 1
        batch[mask_key(IMAGE)] = mask
        out.append(batch)
    return out


def history(batches):
    """The (B, n_obs_steps, ...) observation that lerobot's queues hold after these frames."""
    keys = (IMAGE, STATE, mask_key(IMAGE))
    return {key: torch.stack([batch[key] for batch in batches], dim=1) for key in keys}


def lerobot_chunk(vanilla, cfg, observation, noise):
    """lerobot's own sampler on one environment's history and one initial noise (same per-step noise)."""
    vanilla.reset()
    torch.manual_seed(step_noise_seed(noise[0]))
    return vanilla.predict_action_chunk({IMAGE: observation[IMAGE], STATE: observation[STATE]}, noise=noise)


def one_env(batch, b):
    return {key: value[b : b + 1] for key, value in batch.items()}


@pytest.fixture(params=["DDPM", "DDIM"])
def checkpoint(request, tiny_diffusion):
    return request.param, tiny_diffusion[request.param]


def test_batched_candidates_equal_lerobot_one_noise_at_a_time(checkpoint):
    _, folder = checkpoint
    sdn, cfg = load(folder, *SDN4)
    vanilla = LeRobotDiffusionPolicy.from_pretrained(folder, config=cfg).eval()
    observation = history(frames(folder, cfg, cfg.n_obs_steps))
    noise = torch.randn(2, 4, cfg.horizon, 14, generator=torch.Generator().manual_seed(1))
    step = sdn.sdn_step(observation, noise)
    assert step.positives.shape == (2, 4, cfg.horizon - cfg.n_obs_steps + 1, 14)
    negative = negative_observation(observation, "mask", [IMAGE])
    # each frame of the history is masked with its own mask
    for t in range(cfg.n_obs_steps):
        masked = observation[mask_key(IMAGE)][:, t].expand_as(observation[IMAGE][:, t]).bool()
        assert (negative[IMAGE][:, t][masked] == 0).all()
        assert torch.equal(negative[IMAGE][:, t][~masked], observation[IMAGE][:, t][~masked])
    for b in range(2):
        for i in range(4):
            real = lerobot_chunk(vanilla, cfg, one_env(observation, b), noise[b : b + 1, i])
            fake = lerobot_chunk(vanilla, cfg, one_env(negative, b), noise[b : b + 1, i])
            # lerobot returns the n_action_steps executed from the current step; SDN's candidate goes on
            torch.testing.assert_close(step.positives[b, i, : cfg.n_action_steps], real[0], atol=1e-5, rtol=1e-4)
            torch.testing.assert_close(step.negatives[b, i, : cfg.n_action_steps], fake[0], atol=1e-5, rtol=1e-4)
    assert not torch.allclose(step.positives, step.negatives)  # the masks reached the model
    torch.testing.assert_close(step.chunk, step.positives[torch.arange(2), step.selection.index])


def test_candidates_reach_past_the_executed_steps(tiny_diffusion):
    """A candidate is the horizon from the current step to its end: lerobot's generated actions from index
    n_obs_steps - 1 on (its ``conditional_sample``, uncut)."""
    folder = tiny_diffusion["DDIM"]
    sdn, cfg = load(folder, *SDN4)
    observation = history(frames(folder, cfg, cfg.n_obs_steps, b=1))
    noise = torch.randn(1, 4, cfg.horizon, 14)
    step = sdn.sdn_step(observation, noise)
    inputs = {STATE: observation[STATE], "observation.images": observation[IMAGE].unsqueeze(2)}
    with torch.no_grad():
        cond = sdn.diffusion._prepare_global_conditioning(inputs)
        whole = sdn.diffusion.conditional_sample(1, global_cond=cond, noise=noise[:, 3])
    torch.testing.assert_close(step.positives[0, 3], whole[0, cfg.n_obs_steps - 1 :], atol=1e-5, rtol=1e-4)
    assert cfg.sdn_horizons() == (cfg.n_action_steps, cfg.horizon - cfg.n_obs_steps + 1)


def test_ddpm_gives_both_sets_the_same_per_step_noise(tiny_diffusion):
    """Equal observations and equal initial noises give equal candidates, though DDPM draws noise at every
    step: the per-step noise belongs to the candidate, not to the row."""
    folder = tiny_diffusion["DDPM"]
    sdn, cfg = load(folder, *SDN4)
    observation = history(frames(folder, cfg, cfg.n_obs_steps))
    noise = torch.randn(2, 4, cfg.horizon, 14)
    sampler = sdn.sdn_runner.sampler
    with torch.no_grad():
        both = sample_candidates(sampler, stack_observations(observation, observation), torch.cat([noise, noise]))
        again = sample_candidates(sampler, observation, noise)
        swapped = sample_candidates(sampler, observation, noise[:, [1, 0, 3, 2]])
    # equal up to float rounding of different batch layouts; independent per-step noise would differ by O(1)
    torch.testing.assert_close(both[:2], both[2:], atol=1e-5, rtol=1e-5)
    torch.testing.assert_close(again, both[:2], atol=1e-5, rtol=1e-5)  # replaying initial noises replays them
    torch.testing.assert_close(swapped[:, [1, 0, 3, 2]], again, atol=1e-5, rtol=1e-5)
    spread = (again[:, 0] - again[:, 1]).abs().max()
    assert spread > 0.1  # different noises: different candidates


def test_adaptive_rounds_replay_the_fixed_n_candidates_of_their_noises(tiny_diffusion):
    """Diffusion Policy integrates with its own scheduler loop; in rounds of 2, each candidate is still the one
    fixed N samples from its noise, DDPM's per-step noise included."""
    folder = tiny_diffusion["DDPM"]
    fixed, cfg = load(folder, *SDN4)
    adaptive, _ = load(folder, *SDN4, "--sdn.adaptive=true", "--sdn.adaptive_round=2")
    observation = history(frames(folder, cfg, cfg.n_obs_steps))
    noise = torch.randn(2, 4, cfg.horizon, 14)
    f, a = fixed.sdn_step(observation, noise), adaptive.sdn_step(observation, noise)
    assert a.num_candidates == 4  # two rounds; knn_k=2 lets the selection run from 3 candidates, so only at 4
    torch.testing.assert_close(a.positives, f.positives, atol=1e-5, rtol=1e-5)
    torch.testing.assert_close(a.negatives, f.negatives, atol=1e-5, rtol=1e-5)
    assert torch.equal(a.selection.index, f.selection.index)


@pytest.mark.parametrize("scheduler", ["DDPM", "DDIM"])
def test_disabled_sdn_is_bit_identical_to_lerobot(tiny_diffusion, scheduler):
    folder = tiny_diffusion[scheduler]
    plugin, cfg = load(folder)
    vanilla = LeRobotDiffusionPolicy.from_pretrained(folder, config=cfg).eval()
    steps = frames(folder, cfg, cfg.n_action_steps + 2)
    outputs = []
    for policy in (plugin, vanilla):
        torch.manual_seed(7)
        policy.reset()
        outputs.append(torch.stack([policy.select_action(dict(batch)) for batch in steps]))
    assert torch.equal(outputs[0], outputs[1])
    assert plugin.last_sdn_step is None


def test_select_action_masks_each_frame_of_the_history(tiny_diffusion):
    """Through select_action, the replanning step at call n_action_steps reads the last n_obs_steps frames,
    each with the mask that came with it."""
    folder = tiny_diffusion["DDIM"]
    policy, cfg = load(folder, *SDN4, "--sdn.seed=3")
    vanilla = LeRobotDiffusionPolicy.from_pretrained(folder, config=cfg).eval()
    steps = frames(folder, cfg, cfg.n_action_steps + 1, b=1)
    policy.reset()
    first = policy.select_action(dict(steps[0]))
    step0 = policy.last_sdn_step
    torch.testing.assert_close(first, step0.chunk[:, 0])
    for t in range(1, cfg.n_action_steps):
        torch.testing.assert_close(policy.select_action(dict(steps[t])), step0.chunk[:, t])
        assert policy.last_sdn_step is step0
    policy.select_action(dict(steps[cfg.n_action_steps]))
    step = policy.last_sdn_step
    assert step is not step0
    observation = history(steps[cfg.n_action_steps - cfg.n_obs_steps + 1 :])
    negative = negative_observation(observation, "mask", [IMAGE])
    for i in range(4):
        expected = lerobot_chunk(vanilla, cfg, negative, step.noise[:, i])
        torch.testing.assert_close(step.negatives[0, i, : cfg.n_action_steps], expected[0], atol=1e-5, rtol=1e-4)


def test_a_frame_without_masks_skips_stage_one_for_its_environment(tiny_diffusion):
    folder = tiny_diffusion["DDIM"]
    policy, cfg = load(folder, *SDN4)
    steps = frames(folder, cfg, 2)
    steps[0][MASKS_MISSING_KEY] = torch.tensor([False, True])  # env 1: the object was missing in the older frame
    steps[1][MASKS_MISSING_KEY] = torch.tensor([False, False])
    policy.reset()
    for batch in steps[:1]:
        policy.select_action(dict(batch))
    observation = policy._sdn_observation(steps[1])  # noqa: SLF001
    assert observation[MASKS_MISSING_KEY].tolist() == [False, True]
    assert observation[mask_key(IMAGE)].shape == (2, cfg.n_obs_steps, 1, 96, 128)


def test_single_frames_need_a_policy_that_reads_one(tiny_diffusion):
    folder = tiny_diffusion["DDIM"]
    policy, cfg = load(folder, *SDN4)
    with pytest.raises(ValueError, match="history of n_obs_steps=2 frames"):
        policy.predict_action_chunk(frames(folder, cfg, 1)[0])


@pytest.mark.parametrize("method", ["pcd", "best_of_n_random"])
def test_selecting_baselines_run(tiny_diffusion, method):
    folder = tiny_diffusion["DDPM"]
    policy, cfg = load(folder, *SDN4, f"--sdn.method={method}", "--sdn.corruption=state")
    step = policy.sdn_step(history(frames(folder, cfg, cfg.n_obs_steps)))
    assert step.chunk.shape == (2, cfg.horizon - cfg.n_obs_steps + 1, 14) and step.method == method
    assert (step.negatives is not None) == (method == "pcd")


def test_rtc_is_refused_in_one_sentence(tiny_diffusion):
    folder = tiny_diffusion["DDIM"]
    policy, cfg = load(folder, *SDN4)
    observation = history(frames(folder, cfg, cfg.n_obs_steps, b=1))
    with pytest.raises(ValueError, match="Diffusion Policy has no RTC; run it with --inference.type=sync"):
        policy.sdn_step(observation, inference_delay=2, prev_chunk_left_over=torch.zeros(1, 4, 14))


def test_masked_input_is_lerobots_sampler_on_the_masked_observation(checkpoint):
    _, folder = checkpoint
    sdn, cfg = load(folder, "--sdn.enable=true", "--sdn.method=masked_input")
    vanilla = LeRobotDiffusionPolicy.from_pretrained(folder, config=cfg).eval()
    observation = history(frames(folder, cfg, cfg.n_obs_steps))
    noise = torch.randn(2, 1, cfg.horizon, 14, generator=torch.Generator().manual_seed(3))
    step = sdn.sdn_step(observation, noise)
    assert step.negatives is None and step.num_candidates == 1 and step.method == "masked_input"
    negative = negative_observation(observation, "mask", [IMAGE])
    for b in range(2):
        masked = lerobot_chunk(vanilla, cfg, one_env(negative, b), noise[b : b + 1, 0])
        real = lerobot_chunk(vanilla, cfg, one_env(observation, b), noise[b : b + 1, 0])
        torch.testing.assert_close(step.chunk[b, : cfg.n_action_steps], masked[0], atol=1e-5, rtol=1e-4)
        assert not torch.allclose(masked, real)  # the mask reached the model

    # the cube out of sight in env 1 (no object pixels in any frame): nothing is hidden, the policy's own sample
    observation[mask_key(IMAGE)][1] = 0
    step = sdn.sdn_step(observation, noise)
    real = lerobot_chunk(vanilla, cfg, one_env(observation, 1), noise[1:2, 0])
    torch.testing.assert_close(step.chunk[1, : cfg.n_action_steps], real[0], atol=1e-5, rtol=1e-4)


def test_density_pick_samples_only_the_real_candidates(tiny_diffusion):
    folder = tiny_diffusion["DDIM"]
    sdn, cfg = load(folder, *SDN4, "--sdn.method=density")
    step = sdn.sdn_step(history(frames(folder, cfg, cfg.n_obs_steps)))
    assert step.negatives is None and step.positives.shape[:2] == (2, 4)
    densest = step.selection.density.argmax(-1)
    torch.testing.assert_close(step.chunk, step.positives[torch.arange(2), densest])
