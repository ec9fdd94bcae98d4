"""Metrics of executed trajectories and SDN's choices: hand-computed values, the policy recorder, and the
lerobot-eval hook run in-process on the ALOHA simulator against the actions it executed."""

import math

import numpy as np
import pytest
import torch

from lerobot_sdn.core.selection import jerk_rms
from lerobot_sdn.evaluation.episodes import (
    aggregate,
    episodes_from_rollout,
    executed_lengths,
    format_summary,
    masking_per_replan,
)
from lerobot_sdn.evaluation.replans import ReplanRecord, ReplanRecorder, StepDiagnostics
from lerobot_sdn.evaluation.trajectory import (
    action_total_variation,
    candidate_spread,
    grounding_margin,
    latency_summary,
    per_second,
    trajectory_jerk_rms,
)
from lerobot_sdn.reporting.statistics import wilson_interval


def test_jerk_rms_of_hand_trajectories():
    t = torch.arange(6.0)
    cubic = torch.stack([t**3, 2 * t**3], dim=1)  # third difference (6, 12) at every window
    assert trajectory_jerk_rms(cubic) == pytest.approx(math.sqrt(36 + 144))
    assert trajectory_jerk_rms(torch.stack([t**2, -t], dim=1)) == pytest.approx(0.0)
    bump = torch.tensor([0.0, 0.0, 0.0, 1.0, 0.0, 0.0])[:, None]  # windows give 1, -3, 3
    assert trajectory_jerk_rms(bump) == pytest.approx(math.sqrt((1 + 9 + 9) / 3))
    assert trajectory_jerk_rms(cubic[:3]) is None


def test_action_total_variation_of_a_hand_trajectory():
    actions = torch.tensor([[0.0, 0.0], [1.0, -2.0], [1.0, 0.0], [3.0, 0.0]])  # |steps| sum to 3, 2, 2
    assert action_total_variation(actions) == pytest.approx(7 / 3)
    assert action_total_variation(actions[:1]) is None
    with pytest.raises(ValueError, match=r"\(T, D\)"):
        action_total_variation(actions[None])


def test_per_second_units():
    assert per_second(2.0, 50, 3) == pytest.approx(2.0 * 125000)
    assert per_second(2.0, 50, 1) == pytest.approx(100.0)
    assert per_second(None, 50, 1) is None and per_second(1.0, None, 1) is None


def test_latency_summary_interpolates_percentiles():
    summary = latency_summary([0.01, 0.02, 0.03, 0.04])
    assert summary["n"] == 4
    assert summary["mean_ms"] == pytest.approx(25.0)
    assert summary["p50_ms"] == pytest.approx(25.0)
    assert summary["p95_ms"] == pytest.approx(30 + 0.85 * 10)  # rank 0.95 * 3 = 2.85
    assert latency_summary([])["mean_ms"] is None


def test_grounding_margin_and_spread_by_hand():
    grounding = torch.tensor([[1.0, 2.0, 4.0], [3.0, 0.0, 0.0]])
    assert grounding_margin(grounding, torch.tensor([2, 0])).tolist() == pytest.approx([2.5, 3.0])
    candidates = torch.zeros(1, 2, 3, 2)
    candidates[0, 1] = 2.0  # every element: values 0 and 2, population std 1
    assert candidate_spread(candidates).tolist() == pytest.approx([1.0])
    assert candidate_spread(candidates[:, :1]).tolist() == [0.0]


def test_wilson_interval_known_values():
    low, high = wilson_interval(5, 10)
    assert (low, high) == (pytest.approx(0.2366, abs=1e-4), pytest.approx(0.7634, abs=1e-4))
    assert wilson_interval(0, 2)[0] == 0.0 and wilson_interval(0, 0) == (0.0, 1.0)
    with pytest.raises(ValueError):
        wilson_interval(3, 2)


def test_episodes_of_a_hand_rollout():
    # env 0 ends at step 2 (3 executed steps), env 1 runs all 5
    actions = torch.tensor([[0.0, 1.0, 3.0, 9.0, 9.0], [0.0, 1.0, 8.0, 27.0, 64.0]])[..., None]
    done = torch.tensor([[False, False, True, True, True], [False] * 5])
    assert executed_lengths(done) == [3, 5]
    replans = [
        ReplanRecord(0, 0.010, StepDiagnostics([1.0, 3.0], [True, False], [0.5, 0.7])),
        ReplanRecord(3, 0.030, StepDiagnostics([None, 5.0], [None, True], [0.1, 0.9])),
    ]
    first, second = episodes_from_rollout(actions, done, replans, fps=10)
    assert (first.n_steps, first.n_replans, first.latency_ms) == (3, 1, pytest.approx(10.0))
    assert (
        first.jerk_rms is None and first.atv == pytest.approx(1.5) and first.atv_per_s == pytest.approx(15.0)
    )
    assert (first.grounding_margin, first.stage1_changed_rate, first.candidate_spread) == (1.0, 1.0, 0.5)
    assert second.n_replans == 2 and second.latency_ms == pytest.approx(20.0)
    assert first.replan_ms == pytest.approx([10.0]) and second.replan_ms == pytest.approx([10.0, 30.0])
    assert second.jerk_rms == pytest.approx(math.sqrt((6**2 + 6**2) / 2))  # cubes: third difference 6
    assert second.jerk_rms_per_s3 == pytest.approx(second.jerk_rms * 1000)
    assert (second.grounding_margin, second.stage1_changed_rate, second.candidate_spread) == (4.0, 0.5, 0.8)

    first.success, second.success = True, False
    summary = aggregate([first, second], [0.010, 0.030])
    assert (summary["n_episodes"], summary["pc_success"]) == (2, 50.0)
    assert summary["pc_success_ci95"] == pytest.approx([100 * v for v in wilson_interval(1, 2)])
    assert summary["jerk_rms"] == pytest.approx(second.jerk_rms)  # the short episode has none
    assert summary["atv"] == pytest.approx((first.atv + second.atv) / 2)
    assert summary["latency"]["mean_ms"] == pytest.approx(20.0)
    assert aggregate([first], None)["latency"] is None


def test_candidates_per_step_averaged_per_episode_then_over_episodes():
    actions, done = torch.zeros(2, 6, 1), torch.zeros(2, 6, dtype=torch.bool)
    done[0, 1:] = True  # env 0 executes 2 steps, so only the first replanning step is its own
    replans = [ReplanRecord(0, 0.01, None, 4), ReplanRecord(2, 0.01, None, 8), ReplanRecord(4, 0.01, None, 12)]
    first, second = episodes_from_rollout(actions, done, replans, fps=None)
    assert (first.mean_candidates, second.mean_candidates) == (4.0, 8.0)
    first.success = second.success = False
    assert aggregate([first, second], None)["mean_candidates"] == 6.0
    lerobots_sampler = episodes_from_rollout(actions, done, [ReplanRecord(0, 0.01, None)], fps=None)[0]
    assert lerobots_sampler.mean_candidates is None


def test_each_replanning_step_pays_the_masking_of_the_calls_that_fed_its_chunk():
    # calls 0..6, replanning at 0, 3 and 5: step 0 pays call 0; step 3 calls 1-3 (hand-ons and the history frames
    # before it); step 5 calls 4-5; call 6 fed no chunk
    calls = [0.5, 0.001, 0.2, 0.4, 0.002, 0.3, 0.1]
    assert masking_per_replan(calls, [0, 3, 5]) == pytest.approx([0.5, 0.601, 0.302])
    assert masking_per_replan(calls, []) == []
    with pytest.raises(ValueError, match="replanning at calls \\[0, 9\\], but the masking step timed 7 calls"):
        masking_per_replan(calls, [0, 9])

    actions, done = torch.zeros(2, 6, 1), torch.zeros(2, 6, dtype=torch.bool)
    done[0, 2:] = True  # env 0 executes 3 steps: replanning steps 0 and 2 are its own, 4 is env 1's alone
    replans = [ReplanRecord(0, 0.1, None), ReplanRecord(2, 0.2, None), ReplanRecord(4, 0.4, None)]
    first, second = episodes_from_rollout(actions, done, replans, fps=None, masking_seconds=[0.01, 0.02, 0.03])
    assert first.masking_ms == pytest.approx([10.0, 20.0]) and second.masking_ms == pytest.approx([10.0, 20.0, 30.0])
    first.success = second.success = True
    summary = aggregate([first, second], [0.1, 0.2, 0.4], [0.01, 0.02, 0.03])
    assert summary["masking_latency"]["mean_ms"] == pytest.approx(20.0)
    # what a user waits per step: 110, 220, 430 ms
    assert summary["total_latency"] == {"n": 3, "mean_ms": pytest.approx(760 / 3), "p50_ms": pytest.approx(220.0),
                                        "p95_ms": pytest.approx(220 + 0.9 * 210)}
    plain = aggregate([first, second], [0.1, 0.2, 0.4])  # no masking step: the user waits for the policy alone
    assert plain["masking_latency"] is None and plain["total_latency"] == plain["latency"]
    assert "masking mean 20.0 ms per replanning step, with it p50 220.0 p95 409.0 ms" in format_summary("all", summary)


def test_aggregate_needs_lerobots_verdict():
    with pytest.raises(ValueError, match="success"):
        aggregate(
            episodes_from_rollout(torch.zeros(1, 4, 1), torch.zeros(1, 4, dtype=torch.bool), None, None), []
        )


@pytest.fixture
def pi0_with_recorder(tiny_checkpoints):
    from test_policies import load, observation

    folder = tiny_checkpoints["pi0"]
    policy, cfg = load(folder, "--sdn.enable=true", "--sdn.num_samples=5", "--sdn.knn_k=2", "--sdn.top_m=2")
    return policy, cfg, observation(folder, cfg)


def test_policy_records_every_replanning_step_with_its_diagnostics(pi0_with_recorder):
    policy, cfg, batch = pi0_with_recorder
    steps = []
    policy.sdn_step_listeners.append(steps.append)
    recorder = ReplanRecorder()
    policy.sdn_step_listeners.append(recorder)
    recorder.start_rollout()
    policy.reset()
    with torch.no_grad():
        for _ in range(cfg.n_action_steps + 1):
            policy.select_action(dict(batch))
    assert [r.step for r in recorder.replans] == [0, cfg.n_action_steps] and len(steps) == 2
    assert [r.candidates for r in recorder.replans] == [5, 5]
    assert all(r.seconds > 0 for r in recorder.replans)
    for record, step in zip(recorder.replans, steps, strict=True):
        g, index = step.selection.grounding, step.selection.index
        others = (g.sum(-1) - g[torch.arange(2), index]) / 4
        assert record.diagnostics.grounding_margin == pytest.approx(
            (g[torch.arange(2), index] - others).tolist()
        )
        smoothest = jerk_rms(step.positives).argmin(-1)  # stage 2 alone over all N (whole chunk, paper score)
        assert record.diagnostics.stage1_changed == (index != smoothest).tolist()
        spread = step.positives.std(dim=1, correction=0).mean(dim=(1, 2))
        assert record.diagnostics.candidate_spread == pytest.approx(spread.tolist())
    fan = recorder.fan
    assert fan.step == 0 and fan.record.chosen == int(steps[0].selection.index[0])
    assert np.allclose(fan.positives, steps[0].positives[0].numpy()) and np.allclose(
        fan.chunk, steps[0].chunk[0]
    )


def test_plain_sampler_records_latency_only(tiny_checkpoints):
    from test_policies import load, observation

    folder = tiny_checkpoints["pi0"]
    policy, cfg = load(folder)
    recorder = ReplanRecorder()
    policy.sdn_step_listeners.append(recorder)
    policy.reset()
    with torch.no_grad():
        for _ in range(3):
            policy.select_action(observation(folder, cfg))
    assert [(r.step, r.diagnostics) for r in recorder.replans] == [(0, None)] and recorder.fan is None


def test_lerobot_eval_hook_measures_the_executed_actions(tiny_checkpoints, tmp_path, monkeypatch):
    """lerobot's own eval loop on the ALOHA simulator, with the actions it sent to env.step captured."""
    from lerobot.configs.policies import PreTrainedConfig
    from lerobot.envs.configs import AlohaEnv
    from lerobot.envs.factory import make_env, make_env_pre_post_processors
    from lerobot.policies.factory import make_policy, make_pre_post_processors
    from lerobot.scripts import lerobot_eval

    from lerobot_sdn.plumbing import integration

    integration.install(
        ["lerobot.scripts.lerobot_eval:rollout", "lerobot.scripts.lerobot_eval:eval_policy_all"],
        import_targets=True,
    )
    captured = []
    hooked_rollout = lerobot_eval.rollout

    def capture(*args, **kwargs):
        data = hooked_rollout(*args, **kwargs)
        captured.append(data)
        return data

    monkeypatch.setattr(lerobot_eval, "rollout", capture)
    folder = tiny_checkpoints["pi0"]
    cfg = PreTrainedConfig.from_pretrained(
        folder,
        cli_overrides=[
            "--sdn.enable=true",
            "--sdn.corruption=state",
            "--sdn.num_samples=4",
            "--sdn.knn_k=2",
            "--sdn.top_m=2",
        ],
    )
    cfg.device, cfg.pretrained_path = "cpu", folder
    env_cfg = AlohaEnv(episode_length=6)
    envs = make_env(env_cfg, n_envs=2, use_async_envs=False)
    policy = make_policy(cfg, env_cfg=env_cfg)
    preprocessor, postprocessor = make_pre_post_processors(cfg, pretrained_path=str(folder))
    env_pre, env_post = make_env_pre_post_processors(env_cfg=env_cfg, policy_cfg=cfg)
    with torch.no_grad():
        info = lerobot_eval.eval_policy_all(
            envs,
            policy,
            env_pre,
            env_post,
            preprocessor,
            postprocessor,
            n_episodes=3,
            videos_dir=tmp_path / "videos",
            start_seed=0,
        )

    assert len(captured) == 2 and policy.sdn_step_listeners == []  # two batches of 2 for 3 episodes; detached
    actions = torch.cat([d["action"] for d in captured]).numpy()
    done = torch.cat([d["done"] for d in captured]).numpy()
    task = info["per_task"][0]["metrics"]
    rows = task["sdn_metrics"]["per_episode"]
    assert len(rows) == 3  # the fourth environment's episode is dropped, as lerobot drops it
    for row, a, d, success in zip(rows, actions, done, task["successes"], strict=False):
        length = int(np.argmax(d)) + 1 if d.any() else len(d)
        executed = a[:length].astype(np.float64)
        jerk = executed[3:] - 3 * executed[2:-1] + 3 * executed[1:-2] - executed[:-3]
        assert row["n_steps"] == length and row["success"] == success
        assert row["jerk_rms"] == pytest.approx(np.sqrt((jerk**2).sum(-1).mean()), rel=1e-5)
        assert row["atv"] == pytest.approx(np.abs(np.diff(executed, axis=0)).sum(-1).mean(), rel=1e-5)
        assert row["jerk_rms_per_s3"] == pytest.approx(row["jerk_rms"] * 50**3)
        assert row["n_replans"] == math.ceil(length / cfg.n_action_steps)
    overall = info["overall"]["sdn_metrics"]
    assert overall["pc_success"] == info["overall"]["pc_success"]
    assert overall["latency"]["n"] == 4  # 2 replanning steps in each of the 2 rollouts
    assert overall["run"] == {
        "policy_type": "pi0",
        "method": "sdn",
        "num_candidates": 4,
        "n_action_steps": 5,
        "batch_size": 2,
        "fps": 50,
        "policy_metrics": True,
        "adaptive": False,
    }
    assert info["per_group"]["aloha"]["sdn_metrics"]["n_episodes"] == 3
    assert (tmp_path / "sdn_candidate_fan.json").is_file()


def test_mcnemar_exact_by_hand():
    from lerobot_sdn.reporting.statistics import mcnemar_exact

    assert mcnemar_exact(0, 0) == 1.0
    assert mcnemar_exact(3, 3) == 1.0  # symmetric: the tail holds more than half
    # 5 won, 0 lost: 2 * (1/2)^5
    assert mcnemar_exact(5, 0) == mcnemar_exact(0, 5) == 2 / 32
    # 8 won, 2 lost: 2 * (C(10,0) + C(10,1) + C(10,2)) / 2^10 = 2 * 56 / 1024
    assert abs(mcnemar_exact(8, 2) - 112 / 1024) < 1e-15
    with pytest.raises(ValueError, match="discordant"):
        mcnemar_exact(-1, 2)


def test_mcnemar_power_by_hand_and_against_simulation():
    from lerobot_sdn.reporting.statistics import mcnemar_exact, mcnemar_power

    # 5 pairs, all discordant, every one a win: the test rejects only at 5-0 or 0-5 (p = 1/16)
    assert mcnemar_power(5, 1.0, 1.0, alpha=0.1) == 1.0
    assert mcnemar_power(5, 1.0, 0.0, alpha=0.1) == 2 / 32  # the size of the test under the null
    assert mcnemar_power(5, 1.0, 0.0, alpha=0.05) == 0.0  # 2/32 is not below 0.05
    rng = np.random.default_rng(0)
    discordant = rng.binomial(60, 0.4, size=4000)
    wins = rng.binomial(discordant, 0.5 + 0.15 / 0.8)
    simulated = np.mean([mcnemar_exact(w, n - w) < 0.05 for w, n in zip(wins, discordant)])
    assert abs(mcnemar_power(60, 0.4, 0.15) - simulated) < 0.03


def test_paired_difference_by_hand():
    from lerobot_sdn.reporting.statistics import paired_difference

    # diffs 1, 2, 3: mean 2, sd 1, half-width 1.96 / sqrt(3)
    mean, low, high = paired_difference([2.0, 4.0, 6.0], [1.0, 2.0, 3.0])
    assert mean == 2.0
    assert abs(high - mean - 1.96 / 3**0.5) < 1e-12 and abs(mean - low - 1.96 / 3**0.5) < 1e-12
    with pytest.raises(ValueError, match="paired_difference"):
        paired_difference([1.0], [0.0])
    with pytest.raises(ValueError, match="equal-length"):
        paired_difference([1.0, 2.0, 3.0], [0.0, 1.0])


def brute_force_power(pairs, discordance, difference, alpha):
    """Every (discordant, won) outcome weighed by its probability, kept where mcnemar_exact rejects."""
    from lerobot_sdn.reporting.statistics import mcnemar_exact

    win = 0.5 + difference / (2 * discordance)
    return sum(math.comb(pairs, n) * discordance**n * (1 - discordance) ** (pairs - n)
               * math.comb(n, w) * win**w * (1 - win) ** (n - w)
               for n in range(pairs + 1) for w in range(n + 1) if mcnemar_exact(w, n - w) < alpha)


@pytest.mark.parametrize("pairs, discordance, difference, alpha", [
    (30, 0.4, 0.1, 0.05), (41, 0.25, -0.2, 0.05), (25, 0.9, 0.0, 0.1), (60, 0.5, 0.3, 0.01)])
def test_mcnemar_power_matches_every_outcome_counted(pairs, discordance, difference, alpha):
    from lerobot_sdn.reporting.statistics import mcnemar_power

    assert mcnemar_power(pairs, discordance, difference, alpha) == pytest.approx(
        brute_force_power(pairs, discordance, difference, alpha), rel=1e-9, abs=1e-15)


def test_minimum_detectable_difference_is_where_the_power_crosses():
    from lerobot_sdn.reporting.statistics import mcnemar_power, minimum_detectable_difference

    # the protocol's numbers: 300 pairs, 35% discordant, power 0.62 at 8 points and 0.82 at 10
    found = minimum_detectable_difference(300, 0.35, power=0.8, tolerance=1e-4)
    assert 0.08 < found < 0.10
    assert mcnemar_power(300, 0.35, found) >= 0.8 > mcnemar_power(300, 0.35, found - 1e-4)
    # more pairs detect less; more power needs more
    assert minimum_detectable_difference(400, 0.35, tolerance=1e-3) < found
    assert found < minimum_detectable_difference(300, 0.35, power=0.9, tolerance=1e-3)
    # 5 pairs never reach p < 0.05 (the smallest p is 2/32): nothing is detectable
    assert minimum_detectable_difference(5, 1.0) is None
    with pytest.raises(ValueError, match="power"):
        minimum_detectable_difference(300, 0.35, power=1.0)
