"""lerobot-eval (subprocess) writes the plugin's metrics; scripts/compare_runs.py turns two runs into the
table and the plots; the tables against hand values."""

import json
import re
from pathlib import Path

import matplotlib.image
import pytest
from compare_runs import main as compare_runs
from test_cli_eval import run_eval

from lerobot_sdn.reporting.merge import Part, merge_infos, merged_candidate_lines
from lerobot_sdn.reporting.runs import Run, TaskResult, default_label, load_run, pick_base
from lerobot_sdn.reporting.tables import mean_success, motion_table, success_table


@pytest.fixture(scope="module")
def eval_folders(tiny_checkpoints, tmp_path_factory):
    root = tmp_path_factory.mktemp("evals")
    base_log = run_eval(tiny_checkpoints["pi0"], root / "base", "--eval.n_episodes=1", "--eval.batch_size=1")
    sdn_log = run_eval(
        tiny_checkpoints["pi0"],
        root / "sdn",
        "--eval.n_episodes=2",
        "--eval.batch_size=2",
        "--policy.sdn.enable=true",
        "--policy.sdn.corruption=state",
        "--policy.sdn.num_samples=4",
        "--policy.sdn.knn_k=2",
        "--policy.sdn.top_m=2",
    )
    return {"base": (root / "base", base_log), "sdn": (root / "sdn", sdn_log)}


def test_lerobot_eval_writes_and_prints_the_metrics(eval_folders):
    folder, log = eval_folders["sdn"]
    info = json.loads((folder / "eval_info.json").read_text())
    assert info["overall"]["n_episodes"] == 2 and "pc_success" in info["overall"]  # lerobot's own keys stay
    overall = info["overall"]["sdn_metrics"]
    assert overall["run"]["method"] == "sdn" and overall["run"]["num_candidates"] == 4
    assert overall["pc_success"] == info["overall"]["pc_success"]
    assert overall["latency"]["n"] == 2 and overall["latency"]["p50_ms"] > 0  # 8 steps, 5 per chunk
    assert 0 <= overall["stage1_changed_rate"] <= 1 and overall["grounding_margin"] is not None
    assert len(info["per_task"][0]["metrics"]["sdn_metrics"]["per_episode"]) == 2
    assert "sdn_metrics" in info["per_group"]["aloha"]
    assert "lerobot_sdn metrics [overall]: success" in log and "stage 1 changed the pick" in log
    fan = json.loads((folder / "sdn_candidate_fan.json").read_text())
    assert (len(fan["positives"]), len(fan["positives"][0]), len(fan["positives"][0][0])) == (4, 10, 14)

    base_info = json.loads((eval_folders["base"][0] / "eval_info.json").read_text())["overall"]["sdn_metrics"]
    assert base_info["run"]["method"] == "base" and base_info["latency"]["n"] == 2
    assert base_info["grounding_margin"] is None and base_info["candidate_spread"] is None
    assert not (eval_folders["base"][0] / "sdn_candidate_fan.json").exists()


def test_compare_runs_writes_the_table_and_the_plots(eval_folders, tmp_path, capsys):
    out = tmp_path / "comparison"
    assert (
        compare_runs(
            [
                str(eval_folders["base"][0]),
                f"SDN={eval_folders['sdn'][0]}",
                "--out",
                str(out),
                "--fan-dim",
                "3",
            ]
        )
        == 0
    )
    report = (out / "comparison.md").read_text()
    assert "| Method | aloha | Mean | Δ vs base |" in report
    assert "| base | 0.0 | 0.0 | (base) |" in report and "| SDN | 0.0 | 0.0 | +0.0 |" in report
    assert "| SDN | 4 | 0.0 [0.0, 65.8] | 2 |" in report
    for name in ("success", "motion", "latency_vs_n", "candidate_fan"):
        image = matplotlib.image.imread(out / f"{name}.png")
        assert image.shape[0] > 100 and image.shape[1] > 100
    assert "comparison.md" in capsys.readouterr().out


def test_compare_runs_refuses_ambiguous_labels(eval_folders, tmp_path):
    with pytest.raises(SystemExit):
        compare_runs([str(eval_folders["sdn"][0]), str(eval_folders["sdn"][0]), "--out", str(tmp_path)])
    with pytest.raises(FileNotFoundError, match="eval_info.json"):
        load_run(tmp_path)


def run_of(label, successes, method="sdn", jerk=1.0, atv=2.0, **run):
    tasks = [TaskResult(name, 10, wins) for name, wins in successes.items()]
    wins = sum(successes.values())
    overall = {
        "run": {"method": method, "num_candidates": 12, **run},
        "mean_candidates": 7.25 if run.get("adaptive") else 12,
        "pc_success": 100 * wins / (10 * len(tasks)),
        "pc_success_ci95": [10.0, 90.0],
        "n_episodes": 10 * len(tasks),
        "jerk_rms_per_s3": jerk,
        "atv_per_s": atv,
        "latency": {"n": 4, "mean_ms": 5.0, "p50_ms": 4.0, "p95_ms": 9.0},
    }
    return Run(label, Path("."), tasks, overall, [], None)


def test_success_table_in_the_seeds_layout():
    base = run_of("base", {"a": 2, "b": 6}, method="base")
    sdn = run_of("sdn", {"a": 5, "b": 8})
    partial = run_of("cfg", {"a": 4})
    assert pick_base([sdn, base], None) is base
    assert mean_success(sdn, ["a", "b"]) == pytest.approx(65.0)
    lines = success_table([base, sdn, partial], base).splitlines()
    assert lines[0] == "| Method | a | b | Mean | Δ vs base |"
    assert lines[2] == "| base | 20.0 | 60.0 | 40.0 | (base) |"
    assert lines[3] == "| sdn | 50.0 | 80.0 | 65.0 | +25.0 |"
    assert lines[4] == "| cfg | 40.0 | - | - | - |"  # no mean over tasks it did not run


def test_motion_table_relative_changes():
    base = run_of("base", {"a": 2}, method="base", jerk=2.0, atv=4.0)
    sdn = run_of("sdn", {"a": 5}, jerk=1.5, atv=5.0)
    row = motion_table([base, sdn], base).splitlines()[3]
    assert row == "| sdn | 12 | 50.0 [10.0, 90.0] | 10 | 1.5 | -25.0% | 5 | +25.0% | 4.0 | 9.0 |"


def test_adaptive_runs_are_labelled_and_show_the_candidates_they_sampled():
    base = run_of("base", {"a": 2}, method="base")
    adaptive = run_of("sdn", {"a": 5}, adaptive=True)
    assert default_label(adaptive.overall) == "sdn N<=12 adaptive"
    assert default_label(run_of("sdn", {"a": 5}).overall) == "sdn N=12"  # runs from before adaptive N too
    assert motion_table([base, adaptive], base).splitlines()[3].startswith("| sdn | 7.2 (<= 12) |")


def paired_run(label, successes, jerks, atvs=None, first_episode=0, **overall):
    """A one-task run whose episode ``first_episode + i`` has the i-th success and JerkRMS (ATV: JerkRMS / 2)."""
    atvs = atvs or [None if j is None else j / 2 for j in jerks]
    episodes = [{"episode_ix": first_episode + i, "success": s, "jerk_rms": j, "atv": a}
                for i, (s, j, a) in enumerate(zip(successes, jerks, atvs, strict=True))]
    defaults = {"run": {"method": "base" if label == "base" else "sdn", "num_candidates": 1 if label == "base" else 8},
                "n_episodes": len(episodes), "pc_success": 100 * sum(successes) / len(successes),
                "pc_success_ci95": [1.0, 99.0], "jerk_rms": 0.25, "atv": 0.125, "grounding_margin": None,
                "stage1_changed_rate": None, "candidate_spread": None,
                "latency": {"n": 3, "mean_ms": 5.0, "p50_ms": 4.0, "p95_ms": 9.0}}
    tasks = [TaskResult("aloha", len(successes), sum(successes))]
    return Run(label, Path(label), tasks, {**defaults, **overall}, episodes, None, avg_max_reward=2.5)


def test_paired_table_pairs_seeds_by_hand():
    from lerobot_sdn.reporting.tables import paired_table

    base = paired_run("base", [1, 0, 0, 1, 0], [0.3, 0.4, 0.5, 0.2, None])
    sdn = paired_run("sdn_full", [1, 1, 0, 0, 1], [0.2, 0.2, 0.3, 0.1, 0.2])
    lines = paired_table([base, sdn], base).splitlines()
    assert lines[0].startswith("| condition | episodes | success % [95% Wilson CI] | Δsuccess pp vs base")
    assert lines[2] == ("| base | 5 | 40.0 [1.0, 99.0] | (reference) | 2.50 | 0.2500 | (reference) | 0.1250 | "
                        "(reference) |")
    # success diffs 0, 1, 0, -1, 1: mean 0.2, sd sqrt(0.7); seeds 1 and 4 won, 3 lost: p = 2 (1 + 3) / 8 = 1
    half = 1.96 * 0.7**0.5 / 5**0.5
    success = f"+20.0 [{100 * (0.2 - half):+.1f}, {100 * (0.2 + half):+.1f}] (+2/-1 of 5, McNemar p=1)"
    # JerkRMS only where both define it (seeds 0-3): diffs -0.1, -0.2, -0.2, -0.1, sd sqrt(0.01 / 3)
    jerk_half = 1.96 * (0.01 / 3) ** 0.5 / 2
    jerk = f"-0.1500 [{-0.15 - jerk_half:+.4f}, {-0.15 + jerk_half:+.4f}]"
    atv = f"-0.0750 [{-0.075 - jerk_half / 2:+.4f}, {-0.075 + jerk_half / 2:+.4f}]"
    assert lines[3] == f"| sdn_full | 5 | 60.0 [1.0, 99.0] | {success} | 2.50 | 0.2500 | {jerk} | 0.1250 | {atv} |"


def test_only_the_seeds_both_arms_ran_are_paired():
    from lerobot_sdn.reporting.paired import by_episode, success_pairs

    base = paired_run("base", [0, 0, 1, 1], [0.1] * 4)
    later = paired_run("sdn_full", [1, 1, 1, 1, 1], [0.1] * 5, first_episode=2)  # episodes 2-6
    pairs = success_pairs(later, base)
    assert (pairs.pairs, pairs.won, pairs.lost, pairs.difference) == (2, 0, 0, (0.0, 0.0, 0.0))
    twice = paired_run("base", [0, 1], [0.1, 0.1])
    twice.episodes[1]["episode_ix"] = 0
    with pytest.raises(ValueError, match="episode 0 appears twice"):
        by_episode(twice)


def test_detectability_and_cost_tables():
    from lerobot_sdn.reporting.statistics import minimum_detectable_difference
    from lerobot_sdn.reporting.tables import cost_table, detectability_lines

    n = 40
    base = paired_run("base", [0] * n, [0.1] * n)
    sdn = paired_run("sdn_full", [1] * 12 + [0] * (n - 12), [0.1] * n, grounding_margin=0.25,
                     stage1_changed_rate=0.375, candidate_spread=0.0312)
    tiny = paired_run("sdn_smoothness", [1, 0], [0.1, 0.1])
    lines = detectability_lines([base, sdn, tiny], base)
    expected = 100 * minimum_detectable_difference(n, 12 / n)
    assert lines[0] == (f"sdn_full vs base: 12 of 40 seeds discordant (30.0%); at that discordance the exact McNemar "
                        f"test (alpha 0.05) detects a difference of {expected:.1f} points with 80% power")
    assert lines[1] == ("sdn_smoothness vs base: 1 of 2 seeds discordant (50.0%); no difference is detectable with "
                        "80% power at alpha 0.05")
    rows = cost_table([base, sdn], {"sdn_full": 1234.4}).splitlines()
    assert rows[2] == "| base | 1 | 4 | 9 | - | - | - | - |"
    assert rows[3] == "| sdn_full | 8 | 4 | 9 | 0.2500 | 37.5 | 0.0312 | 1234 |"


def test_one_part_merges_into_the_run_lerobot_eval_wrote(eval_folders):
    """A real run (batch size 1) merged alone gives back every aggregate the hook wrote, latency included: the
    pooled replan_ms are exactly the steps the hook timed."""
    info = json.loads((eval_folders["base"][0] / "eval_info.json").read_text())
    merged = merge_infos([Part("base", 7, info)])
    assert merged["overall"]["sdn_metrics"] == info["overall"]["sdn_metrics"]
    assert merged["per_group"]["aloha"]["sdn_metrics"] == info["per_group"]["aloha"]["sdn_metrics"]
    for key in ("pc_success", "n_episodes", "avg_sum_reward", "avg_max_reward"):
        assert merged["overall"][key] == pytest.approx(info["overall"][key])
    assert merged["overall"]["parts"] == [{"seed": 7, "n_episodes": 1}]


def hand_part(name, seed, successes, replan_ms, sums, batch_size=1, method="sdn"):
    rows = [{"episode_ix": i, "n_steps": 10 + i, "jerk_rms": 0.1 * (i + 1), "jerk_rms_per_s3": None, "atv": 1.0,
             "atv_per_s": None, "n_replans": len(ms), "latency_ms": sum(ms) / len(ms), "replan_ms": ms,
             "grounding_margin": None, "stage1_changed_rate": None, "candidate_spread": None,
             "mean_candidates": 8.0, "success": bool(s)} for i, (s, ms) in enumerate(zip(successes, replan_ms))]
    run = {"policy_type": "diffusion", "method": method, "num_candidates": 8, "adaptive": False,
           "n_action_steps": 8, "batch_size": batch_size, "fps": 50, "policy_metrics": True}
    metrics = {"sum_rewards": sums, "max_rewards": [4.0 * s for s in successes], "successes": successes,
               "video_paths": [f"{name}/0.mp4"], "predicted_video_paths": [],
               "sdn_metrics": {"per_episode": rows}}
    return Part(name, seed, {"per_task": [{"task_group": "aloha", "task_id": 0, "metrics": metrics}],
                             "overall": {"eval_s": 10.0 * len(successes), "sdn_metrics": {"run": run}}})


def test_parts_join_in_seed_order_and_aggregate_by_hand():
    late = hand_part("b", 102, [False, True, True], [[40.0], [50.0, 60.0], [70.0]], [0.0, 5.0, 7.0])
    early = hand_part("a", 100, [True, False], [[10.0, 20.0], [30.0]], [6.0, 1.0])
    merged = merge_infos([late, early])
    rows = merged["per_task"][0]["metrics"]["sdn_metrics"]["per_episode"]
    assert [row["episode_ix"] for row in rows] == [0, 1, 2, 3, 4]
    assert [row["n_steps"] for row in rows] == [10, 11, 10, 11, 12]  # a's two, then b's three
    assert merged["per_task"][0]["metrics"]["successes"] == [True, False, False, True, True]
    overall = merged["overall"]
    assert (overall["n_episodes"], overall["pc_success"], overall["avg_sum_reward"]) == (5, 60.0, 19.0 / 5)
    assert overall["avg_max_reward"] == pytest.approx(12.0 / 5)
    assert (overall["eval_s"], overall["eval_ep_s"]) == (50.0, 10.0)
    assert overall["video_paths"] == ["a/0.mp4", "b/0.mp4"]
    assert overall["parts"] == [{"seed": 100, "n_episodes": 2}, {"seed": 102, "n_episodes": 3}]
    sdn = overall["sdn_metrics"]
    assert (sdn["n_successes"], sdn["jerk_rms"]) == (3, pytest.approx((0.1 + 0.2 + 0.1 + 0.2 + 0.3) / 5))
    assert sdn["latency"] == {"n": 7, "mean_ms": pytest.approx(40.0), "p50_ms": pytest.approx(40.0),
                              "p95_ms": pytest.approx(67.0)}  # 10..70: 95% lies at 6 * 0.95 = 5.7 gaps
    assert sdn["run"]["method"] == "sdn" and merged["per_group"]["aloha"]["n_episodes"] == 5
    lines = {"a": [{"episode_ix": 1, "step": 0}], "b": [{"episode_ix": 0, "step": 0}, {"episode_ix": 2, "step": 8}]}
    assert [line["episode_ix"] for line in merged_candidate_lines([late, early], lambda p: lines[p.name])] == [1, 2, 4]


@pytest.mark.parametrize("second, message", [
    (dict(seed=103), "b starts at seed 103, but a covers seeds 100-101: parts must tile one range (the next one "
                     "starts at --seed 102)"),
    (dict(seed=101), "b starts at seed 101, but a covers seeds 100-101"),
    (dict(method="base"), "merge parts of one run"),
    (dict(batch_size=2), "b ran with batch size 2: its replanning steps are shared by several episodes"),
])
def test_parts_that_do_not_make_one_run_are_refused(second, message):
    first = hand_part("a", 100, [True, False], [[10.0], [30.0]], [1.0, 0.0])
    other = hand_part("b", **{"seed": 102, **second}, successes=[True], replan_ms=[[5.0]], sums=[1.0])
    with pytest.raises(ValueError, match=re.escape(message)):
        merge_infos([first, other])


def test_a_part_without_replan_times_is_refused():
    old = hand_part("old", 100, [True], [[10.0]], [1.0])
    del old.info["per_task"][0]["metrics"]["sdn_metrics"]["per_episode"][0]["replan_ms"]
    with pytest.raises(ValueError, match="old: its episodes have no replan_ms"):
        merge_infos([old])


def test_parts_pool_the_masking_step_and_refuse_a_part_that_did_not_time_it():
    early = hand_part("a", 100, [True, False], [[10.0, 20.0], [30.0]], [1.0, 0.0])
    late = hand_part("b", 102, [True], [[40.0]], [1.0])
    for part, masking in ((early, [[1.0, 3.0], [5.0]]), (late, [[7.0]])):
        for row, ms in zip(part.info["per_task"][0]["metrics"]["sdn_metrics"]["per_episode"], masking, strict=True):
            row["masking_ms"] = ms
    sdn = merge_infos([late, early])["overall"]["sdn_metrics"]
    assert sdn["masking_latency"]["n"] == 4 and sdn["masking_latency"]["mean_ms"] == pytest.approx(4.0)
    # per step: 11, 23, 35, 47 ms
    assert sdn["total_latency"]["mean_ms"] == pytest.approx(29.0) and sdn["total_latency"]["p50_ms"] == pytest.approx(29.0)
    untimed = hand_part("c", 103, [False], [[50.0]], [0.0])
    with pytest.raises(ValueError, match="a timed an object-masking step, c did not; merge parts of one run"):
        merge_infos([early, late, untimed])
