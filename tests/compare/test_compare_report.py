"""The comparison's report on a fixed table of episodes, against statistics computed here by hand; and the
seeding that makes an episode's result independent of its shard."""

import json
import math
from pathlib import Path
from types import SimpleNamespace

import pytest
import torch

from lerobot_sdn.compare.arms import parse_arms
from lerobot_sdn.compare.config import CompareConfig
from lerobot_sdn.compare.evaluate import EpisodeSeeding
from lerobot_sdn.compare.report import write_report
from lerobot_sdn.evaluation.episodes import EpisodeMetrics, aggregate, episode_rows

Z = 1.96


def write_arm(folder: Path, successes: list[int], jerks: list[float], replan_ms: list[float],
              masking_ms: list[float] | None, wall_s: float, method: str) -> None:
    """An arm's merged folder as the command writes it: one replanning step per episode."""
    episodes = [EpisodeMetrics(n_steps=10, jerk_rms=j, jerk_rms_per_s3=None, atv=j / 2, atv_per_s=None, n_replans=1,
                               latency_ms=ms, replan_ms=[ms], masking_ms=None if masking_ms is None else [masking_ms[i]],
                               mean_candidates=None if method == "base" else 8.0, success=bool(s))
                for i, (s, j, ms) in enumerate(zip(successes, jerks, replan_ms, strict=True))]
    masking = None if masking_ms is None else [ms / 1000 for ms in masking_ms]
    overall = aggregate(episodes, [ms / 1000 for ms in replan_ms], masking)
    overall["run"] = {"policy_type": "diffusion", "method": method, "num_candidates": 1 if method == "base" else 8,
                      "adaptive": False, "n_action_steps": 8, "batch_size": 1, "fps": 50, "policy_metrics": True}
    metrics = {"successes": [bool(s) for s in successes], "max_rewards": [4.0 * s for s in successes],
               "sdn_metrics": {"per_episode": episode_rows(episodes), "aggregated": overall}}
    info = {"per_task": [{"task_group": "aloha", "task_id": 0, "metrics": metrics}],
            "overall": {"avg_max_reward": 4.0 * sum(successes) / len(successes), "sdn_metrics": overall}}
    folder.mkdir(parents=True)
    (folder / "eval_info.json").write_text(json.dumps(info))
    (folder / "run_meta.json").write_text(json.dumps({"wall_s": wall_s}))


def wilson(wins: int, n: int) -> tuple[float, float]:
    p = wins / n
    centre, half = p + Z**2 / (2 * n), Z * math.sqrt(p * (1 - p) / n + Z**2 / (4 * n**2))
    return 100 * (centre - half) / (1 + Z**2 / n), 100 * (centre + half) / (1 + Z**2 / n)


def mean_and_half_width(values: list[float]) -> tuple[float, float]:
    mean = sum(values) / len(values)
    sd = math.sqrt(sum((v - mean) ** 2 for v in values) / (len(values) - 1))
    return mean, Z * sd / math.sqrt(len(values))


def test_the_report_pairs_every_arm_with_the_first_by_hand(tmp_path):
    base = [1, 0, 0, 1, 0, 1, 0, 0]
    sdn = [1, 1, 0, 1, 1, 1, 0, 1]  # wins seeds 1, 4 and 7, loses none
    base_jerk = [0.30, 0.40, 0.50, 0.20, 0.30, 0.60, 0.40, 0.50]
    sdn_jerk = [0.20, 0.20, 0.40, 0.20, 0.10, 0.30, 0.30, 0.40]
    write_arm(tmp_path / "base", base, base_jerk, [100.0] * 8, None, 80.0, "base")
    write_arm(tmp_path / "sdn_num_samples_8", sdn, sdn_jerk, [200.0, 220.0, 240.0, 260.0] * 2,
              [10.0, 30.0] * 4, 240.0, "sdn")
    config = CompareConfig(arms="base,sdn:num_samples=8", output_dir=tmp_path, n_episodes=8, seed=500, shard_size=4)
    command = ["--arms=base,sdn:num_samples=8", "--n_episodes=8", "--seed=500"]
    report = write_report(parse_arms(config.arms), config, command, n_shards=4).read_text()
    lines = report.splitlines()

    assert lines[2] == "`lerobot-sdn-compare --arms=base,sdn:num_samples=8 --n_episodes=8 --seed=500`"
    assert lines[4].startswith("8 episodes per arm on seeds 500-507, the same scenes for every arm")
    low, high = wilson(6, 8)
    # success: differences 0 1 0 0 1 0 0 1; exact McNemar on 3 discordant seeds, all won: p = 2 / 2^3
    mean, half = mean_and_half_width([s - b for s, b in zip(sdn, base, strict=True)])
    jerk, jerk_half = mean_and_half_width([s - b for s, b in zip(sdn_jerk, base_jerk, strict=True)])
    atv, atv_half = jerk / 2, jerk_half / 2
    row = (f"| sdn:num_samples=8 | 8 | 75.0 [{low:.1f}, {high:.1f}] | {100 * mean:+.1f} [{100 * (mean - half):+.1f}, "
           f"{100 * (mean + half):+.1f}] (+3/-0 of 8, McNemar p=0.25) | 3.00 | {sum(sdn_jerk) / 8:.4f} | "
           f"{jerk:+.4f} [{jerk - jerk_half:+.4f}, {jerk + jerk_half:+.4f}] | {sum(sdn_jerk) / 16:.4f} | "
           f"{atv:+.4f} [{atv - atv_half:+.4f}, {atv + atv_half:+.4f}] |")
    assert row in lines, report
    low, high = wilson(3, 8)
    assert f"| base | 8 | 37.5 [{low:.1f}, {high:.1f}] | (reference) | 1.50 |" in report
    assert "- sdn:num_samples=8 vs base: 3 of 8 seeds discordant (37.5%)" in report
    # policy steps 200, 220, 240, 260 ms, twice: median between the 4th and 5th (230), p95 at 0.95 * 7 = 6.65
    # between the 7th and 8th (both 260)
    assert "| sdn:num_samples=8 | 8 | 230 | 260 | - | - | - | 240 |" in report
    # what a user waits per step: 210, 250, 250, 290 ms (policy + masking), twice: median 250, p95 290
    assert "| sdn:num_samples=8 | 8 | 230.0 | 260.0 | 20.0 | 30.0 | 250.0 | 290.0 |" in report
    assert "| base | 1 | 100.0 | 100.0 | - | - | 100.0 | 100.0 |" in report  # no masking step: the policy alone
    assert report.rstrip().endswith("![comparison](report.png)") and (tmp_path / "report.png").stat().st_size > 0


def test_every_episode_starts_from_its_own_seed_whatever_ran_before():
    """What makes shards merge exactly: torch's stream and SDN's own generator restart at each episode."""
    generator = torch.Generator().manual_seed(11)
    policy = SimpleNamespace(config=SimpleNamespace(sdn=SimpleNamespace(seed=11)),
                             sdn_runner=SimpleNamespace(generator=generator))
    done = []
    seeding = EpisodeSeeding(done.append)
    draws = []
    for history in (0, 5):  # the episode runs first in its shard, or after others drew from both streams
        torch.rand(history)
        torch.rand(history, generator=generator)
        seeding.before_rollout(policy, [1003])
        draws.append((torch.rand(3), torch.rand(3, generator=generator)))
        seeding.after_rollout({})
    assert torch.equal(draws[0][0], draws[1][0]) and torch.equal(draws[0][1], draws[1][1])
    assert torch.equal(draws[0][0], torch.manual_seed(1003) and torch.rand(3))
    assert done == [1, 2]
    with pytest.raises(RuntimeError, match="one seeded environment per rollout, lerobot-eval gave seeds"):
        seeding.before_rollout(policy, [1003, 1004])
