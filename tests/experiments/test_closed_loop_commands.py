"""The closed-loop experiment's lerobot-eval arms differ only in their SDN flags."""

from pathlib import Path

import pytest

from lerobot_sdn.experiments.closed_loop import CONDITIONS, EvalSpec, eval_command


def flags(condition: str) -> list[str]:
    return eval_command(EvalSpec(Path("ckpt"), Path("out"), condition=condition, sdn_flags={"num_samples": "8"}))


def test_arms_share_everything_but_sdn_flags():
    base = flags("base")
    assert not [f for f in base if f.startswith("--policy.sdn.")]
    assert "--env.type=aloha_fast" in base and "--seed=1000" in base and "--eval.n_episodes=50" in base
    for condition, stages in (("sdn_full", "full"), ("sdn_grounding", "grounding"), ("sdn_smoothness", "smoothness")):
        arm = flags(condition)
        assert [f for f in arm if not f.startswith("--policy.sdn.")] == base
        assert [f for f in arm if f.startswith("--policy.sdn.")] == [
            "--policy.sdn.enable=true", f"--policy.sdn.stages={stages}", "--policy.sdn.num_samples=8"]
    for method in ("best_of_n_random", "density", "masked_input"):
        arm = flags(method)
        assert [f for f in arm if not f.startswith("--policy.sdn.")] == base
        assert [f for f in arm if f.startswith("--policy.sdn.")] == [
            "--policy.sdn.enable=true", f"--policy.sdn.method={method}", "--policy.sdn.num_samples=8"]
    assert set(CONDITIONS) == {"base", "sdn_full", "sdn_grounding", "sdn_smoothness", "best_of_n_random", "density",
                               "masked_input"}


def test_unknown_condition_is_rejected():
    with pytest.raises(ValueError, match="condition"):
        flags("sdn_everything")


def test_policy_settings_are_the_checkpoints_unless_set_then_every_arm_gets_them():
    policy_flags = [f for f in flags("base") if f.startswith("--policy.") and f not in (
        "--policy.path=ckpt", "--policy.device=cpu")]
    assert policy_flags == []
    for condition in CONDITIONS:
        spec = EvalSpec(Path("ckpt"), Path("out"), condition=condition,
                        policy_flags={"n_action_steps": "10", "num_inference_steps": "50"})
        argv = eval_command(spec)
        assert "--policy.n_action_steps=10" in argv and "--policy.num_inference_steps=50" in argv


def test_env_settings_are_the_envs_unless_set_then_every_arm_gets_them():
    assert [f for f in flags("base") if f.startswith("--env.") and f.split("=")[0] in (
        "--env.light_shift", "--env.table_shift")] == []
    for condition in CONDITIONS:
        argv = eval_command(EvalSpec(Path("ckpt"), Path("out"), condition=condition,
                                     env_flags={"light_shift": "2", "table_shift": "3"}))
        assert "--env.light_shift=2" in argv and "--env.table_shift=3" in argv


def test_training_curve_reads_lerobot_train_log_lines():
    from lerobot_sdn.experiments.closed_loop import training_curve

    line = "INFO 2026-12-14 21:29:09 ot_train.py:641 step:{} smpl:2K ep:4 epch:0.02 loss:{} grdn:1.1 lr:1.0e-05 " \
           "updt_s:1.136 data_s:1.487 smp/s:6"
    printed = [str(s) for s in range(500, 1000, 500)] + ["1K", "2K", "2K"]  # lerobot rounds to thousands
    log = "\rTraining: 99/20000\r".join(line.format(step, 1 / (i + 1)) for i, step in enumerate(printed))
    rows = training_curve(log + "\nINFO something else\n", log_freq=500)
    assert [row["step"] for row in rows] == [500, 1000, 1500, 2000]
    assert rows[0] == {"step": 500.0, "loss": 1.0, "lr": 1e-05, "updt_s": 1.136, "data_s": 1.487}
    with pytest.raises(ValueError, match="is log_freq 100"):
        training_curve(log, log_freq=100)


def _train_log(first_step: int, n_rows: int, log_freq: int) -> str:
    """A lerobot-train log of ``n_rows`` lines every ``log_freq`` steps after ``first_step``, printed as lerobot
    does (thousands rounded), the loss being the step so that each row says where it came from."""
    def printed(step: int) -> str:
        return str(step) if step < 1000 else f"{round(step / 1000)}K"
    steps = range(first_step + log_freq, first_step + (n_rows + 1) * log_freq, log_freq)
    return "\r".join(f"INFO ot_train.py:641 step:{printed(step)} smpl:1K loss:{step} lr:1e-4 updt_s:0.6 data_s:0.02"
                     for step in steps)


def test_resumed_training_curve_drops_each_legs_steps_after_its_successors_checkpoint():
    from lerobot_sdn.experiments.closed_loop import resumed_training_curve, training_curve

    # leg 1 ran to 3500 but saved 2500; leg 2 resumed there, ran to 4000, saved 3500 ... (a killed leg 3 logged
    # nothing of use: it resumed from 3500 like leg 4)
    legs = [(_train_log(0, 35, 100), 0), (_train_log(2500, 15, 100), 2500), (_train_log(3500, 2, 100), 3500),
            (_train_log(3500, 15, 100), 3500)]
    rows = resumed_training_curve(legs, log_freq=100)
    assert [row["step"] for row in rows] == list(range(100, 5100, 100))
    assert all(row["loss"] == row["step"] for row in rows)  # each step read from the leg that kept it
    # a resumed leg's first rows print as the thousand they round to: placed by the leg's first step
    assert training_curve(_train_log(7500, 3, 100), 100, first_step=7500)[0]["step"] == 7600
    with pytest.raises(ValueError, match="did the log start at step 0"):
        training_curve(_train_log(7500, 3, 100), 100)
    with pytest.raises(ValueError, match="first steps \\[2500, 0\\]"):
        resumed_training_curve([(_train_log(2500, 3, 100), 2500), (_train_log(0, 3, 100), 0)], 100)


def test_curve_command_joins_legs_and_refuses_a_missing_resume_step(tmp_path):
    run_py = load_runner()
    (tmp_path / "t.log").write_text(_train_log(0, 30, 100))
    (tmp_path / "t.leg2.log").write_text(_train_log(2500, 10, 100))
    run_py.main(["curve", "--log", str(tmp_path / "t.log"), str(tmp_path / "t.leg2.log"), "--resumed-from", "2500",
                 "--log-freq", "100", "--csv", str(tmp_path / "c.csv")])
    lines = (tmp_path / "c.csv").read_text().splitlines()
    assert lines[0] == "step,loss,lr,updt_s,data_s" and len(lines) == 1 + 35 and lines[-1].startswith("3500.0,3500.0")
    with pytest.raises(SystemExit, match="--resumed-from: 0 steps for 1 resumed legs"):
        run_py.main(["curve", "--log", str(tmp_path / "t.log"), str(tmp_path / "t.leg2.log"),
                     "--log-freq", "100", "--csv", str(tmp_path / "d.csv")])
    with pytest.raises(SystemExit, match="--log/--resumed-from/--log-freq: .*did the log start at step 0"):
        run_py.main(["curve", "--log", str(tmp_path / "t.leg2.log"), "--log-freq", "100",
                     "--csv", str(tmp_path / "d.csv")])


def test_diffusion_recipe_is_plain_lerobot_train_flags():
    from lerobot_sdn.experiments.closed_loop import DiffusionArch, TrainSpec, train_command

    argv = train_command(TrainSpec(Path("data"), Path("out"), DiffusionArch(), steps=20000, batch_size=16, lr=1e-4,
                                   warmup_steps=500))
    assert argv[0].endswith("lerobot-train") and "--policy.type=diffusion" in argv
    for flag in ("--policy.pretrained_backbone_weights=null", "--policy.crop_shape=[128,160]",
                 "--policy.crop_is_random=false", "--policy.horizon=64", "--policy.n_action_steps=32",
                 "--policy.drop_n_last_frames=32", "--policy.down_dims=[64,128,256]", "--policy.use_amp=true",
                 "--batch_size=16", "--steps=20000", "--policy.optimizer_lr=0.0001"):
        assert flag in argv, flag
    float32 = train_command(TrainSpec(Path("data"), Path("out"), DiffusionArch(use_amp=False)))
    assert "--policy.use_amp=false" in float32 and "--policy.use_amp=true" not in float32


def test_train_amp_is_the_diffusion_policys_and_refused_for_smolvla(tmp_path):
    import subprocess
    import sys

    run = Path(__file__).resolve().parents[2] / "scripts/closed_loop/run.py"
    done = subprocess.run([sys.executable, str(run), "train", "--arch", "smolvla", "--vlm", str(tmp_path),
                           "--dataset", str(tmp_path), "--out", str(tmp_path / "out"), "--amp", "false"],
                          capture_output=True, text=True, timeout=120)
    assert done.returncode == 2 and done.stderr.strip().splitlines()[-1].endswith(
        "--amp sets the Diffusion Policy's bfloat16 autocast; the reduced SmolVLA trains in float32")


def test_evaluation_camera_is_the_checkpoints(tmp_path):
    """The runner renders the checkpoint's camera size (a 120x160 render of the 240x320 policy once ran to the end;
    lerobot-eval now refuses it, see tests/plumbing/test_startup_checks.py) and refuses a checkpoint without that camera."""
    import json
    import subprocess
    import sys

    from lerobot_sdn.experiments.closed_loop import checkpoint_camera

    committed = Path(__file__).resolve().parents[2] / "docs/closed_loop_results/dp_tc200/checkpoint"
    assert checkpoint_camera(committed) == (240, 320)
    (tmp_path / "config.json").write_text(json.dumps({"input_features": {"observation.state": {"shape": [14]}}}))
    with pytest.raises(ValueError, match="no observation.images.top input"):
        checkpoint_camera(tmp_path)
    run = Path(__file__).resolve().parents[2] / "scripts/closed_loop/run.py"
    done = subprocess.run([sys.executable, str(run), "eval", "--checkpoint", str(committed), "--out",
                           str(tmp_path / "out"), "--height", "120", "--width", "160"],
                          capture_output=True, text=True, timeout=120)
    assert done.returncode == 2 and not (tmp_path / "out").exists()
    assert done.stderr.strip().splitlines()[-1].endswith(
        "was trained on a 240x320 camera, got 120x160; leave them out to use the checkpoint's")


@pytest.mark.parametrize("flag, value, message", [
    ("--sdn", "num_samples", "argument --sdn: expected KEY=VALUE, got 'num_samples'"),
    ("--policy", "num_samples", "argument --policy: expected KEY=VALUE, got 'num_samples'"),
    ("--part-size", "0", "argument --part-size: expected a whole number of episodes of at least 1, got '0'"),
    ("--batch-size 2 --part-size", "10", "--part-size: parts are joined only at batch size 1 (their latency pools "
                                        "per replanning step), got --batch-size 2; leave --batch-size out or "
                                        "--part-size out"),
])
def test_a_bad_setting_is_refused_in_one_line(tmp_path, flag, value, message):
    import subprocess
    import sys

    run = Path(__file__).resolve().parents[2] / "scripts/closed_loop/run.py"
    done = subprocess.run([sys.executable, str(run), "eval", "--checkpoint", str(tmp_path), "--out",
                           str(tmp_path / "out"), *flag.split(), value], capture_output=True, text=True, timeout=120)
    assert done.returncode == 2 and "Traceback" not in done.stderr
    assert done.stderr.strip().splitlines()[-1].endswith(message)


def write_arm(out: Path, arm: str, successes: list[int], wall_s: float) -> None:
    """``<out>/<arm>/eval_info.json`` and ``run_meta.json`` in the layout lerobot-eval and the runner write."""
    import json

    episodes = [{"episode_ix": i, "success": bool(s), "jerk_rms": 0.1 + 0.01 * i, "atv": 0.05} for i, s in
                enumerate(successes)]
    sdn = arm != "base"
    overall = {"run": {"method": "sdn" if sdn else "base", "num_candidates": 8 if sdn else 1},
               "n_episodes": len(successes), "pc_success": 100 * sum(successes) / len(successes),
               "pc_success_ci95": [10.0, 90.0], "jerk_rms": 0.12, "atv": 0.05, "grounding_margin": 0.2 if sdn else None,
               "stage1_changed_rate": 0.5 if sdn else None, "candidate_spread": 0.03 if sdn else None,
               "latency": {"n": 4, "mean_ms": 5.0, "p50_ms": 4.0, "p95_ms": 9.0}}
    info = {"per_task": [{"task_group": "aloha", "task_id": 0, "metrics": {
        "successes": [bool(s) for s in successes], "sdn_metrics": {"per_episode": episodes}}}],
        "overall": {"avg_max_reward": 2.0, "sdn_metrics": overall}}
    (out / arm).mkdir(parents=True)
    (out / arm / "eval_info.json").write_text(json.dumps(info))
    (out / arm / "run_meta.json").write_text(json.dumps({"wall_s": wall_s}))


def test_table_reports_the_arms_paired_and_refuses_a_reference_that_did_not_run(tmp_path):
    import subprocess
    import sys

    run = Path(__file__).resolve().parents[2] / "scripts/closed_loop/run.py"
    write_arm(tmp_path, "base", [0, 1, 0, 0], 100.0)
    write_arm(tmp_path, "sdn_full", [1, 1, 0, 1], 250.0)

    def table(*extra: str) -> subprocess.CompletedProcess:
        return subprocess.run([sys.executable, str(run), "table", "--out", str(tmp_path), *extra],
                              capture_output=True, text=True, timeout=120)

    done = table("--plot", str(tmp_path / "arms.png"))
    assert done.returncode == 0, done.stderr
    outcomes = done.stdout.split("\n\n")[0].splitlines()  # the first table
    assert [line.split(" | ")[:2] for line in outcomes[2:]] == [["| base", "4"], ["| sdn_full", "4"]]
    assert "(+2/-0 of 4, McNemar p=0.5)" in done.stdout  # 2 * (1/2)^2
    assert "- sdn_full vs base: 2 of 4 seeds discordant (50.0%); no difference is detectable" in done.stdout
    assert "| sdn_full | 8 | 4 | 9 | 0.2000 | 50.0 | 0.0300 | 250 |" in done.stdout
    assert (tmp_path / "arms.png").stat().st_size > 0
    done = table("--reference", "sdn_grounding")
    assert done.returncode == 1 and "Traceback" not in done.stderr
    assert done.stderr.strip().splitlines()[-1] == (
        f"--reference sdn_grounding: {tmp_path} has no sdn_grounding/eval_info.json (arms there: base, sdn_full); "
        "pick one of those")
    done = table("--out", str(tmp_path / "nothing"))
    assert done.returncode == 1 and done.stderr.strip().splitlines()[-1].endswith("run run.py eval first")


def test_a_run_killed_by_a_native_crash_logs_where_it_was(tmp_path):
    """The first 300-episode SDN run died of a heap corruption (SIGABRT) with nothing but glibc's line in its log;
    the runner turns on Python's fault handler, so the log also holds the Python stack of the crash."""
    import importlib.util
    import sys

    spec = importlib.util.spec_from_file_location("closed_loop_run", Path(__file__).resolve().parents[2]
                                                  / "scripts/closed_loop/run.py")
    runner = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(runner)
    crash = "import os\ndef deep_in_the_env():\n    os.abort()\ndeep_in_the_env()\n"
    with pytest.raises(SystemExit, match="failed"):
        runner.run_logged([sys.executable, "-c", crash], tmp_path / "arm")
    log = (tmp_path / "arm.log").read_text()
    assert "Fatal Python error: Aborted" in log and "deep_in_the_env" in log


def test_the_env_stress_script_steps_the_segmenting_env_without_a_policy():
    import os
    import subprocess
    import sys

    script = Path(__file__).resolve().parents[2] / "scripts/closed_loop/stress_env.py"
    done = subprocess.run([sys.executable, str(script), "--env-type", "aloha_fast_sdn", "--episodes", "2",
                           "--episode-length", "3", "--height", "24", "--width", "32"], capture_output=True,
                          text=True, timeout=300, env={**os.environ, "MUJOCO_GL": "egl"})
    assert done.returncode == 0, done.stderr[-2000:]
    lines = done.stdout.splitlines()
    assert [line.split(",")[0] for line in lines[-3:-1]] == ["episode 0 done", "episode 1 done"]
    assert lines[-1] == "2 episodes of 3 steps without a crash"


def test_resume_reruns_the_runs_own_config_and_refuses_a_run_without_a_checkpoint(tmp_path):
    import subprocess
    import sys

    from lerobot_sdn.experiments.closed_loop import resume_command

    config = tmp_path / "run" / "checkpoints" / "last" / "pretrained_model" / "train_config.json"
    config.parent.mkdir(parents=True)
    config.write_text("{}")
    argv = resume_command(tmp_path / "run")
    assert argv[0].endswith("lerobot-train") and argv[1:] == [f"--config_path={config}", "--resume=true"]
    script = Path(__file__).resolve().parents[2] / "scripts/closed_loop/run.py"
    done = subprocess.run([sys.executable, str(script), "resume", "--out", str(tmp_path / "fresh")],
                          capture_output=True, text=True, timeout=120)
    assert done.returncode == 1 and "Traceback" not in done.stderr
    assert done.stderr.strip().splitlines()[-1] == (
        f"--out: {tmp_path}/fresh/checkpoints/last/pretrained_model/train_config.json: no checkpoint to resume "
        "from; start the run with run.py train")


def test_video_conversion_asks_for_h264_yuv444p_crf10_and_restores_the_stats_it_drops():
    from lerobot_sdn.experiments.closed_loop import video_command, with_dropped_stats

    argv = video_command(Path("png"), Path("mp4"))
    assert argv[0].endswith("lerobot-edit-dataset") and "--operation.type=convert_image_to_video" in argv
    assert {"--root=png", "--new_root=mp4", "--operation.rgb_encoder.vcodec=h264",
            "--operation.rgb_encoder.pix_fmt=yuv444p", "--operation.rgb_encoder.crf=10"} <= set(argv)
    camera = {"mean": [[[0.5]]], "count": [80]}
    converted = {"action": {"mean": [1.0]}, "observation.state": {"mean": [2.0]}}
    source = {"action": {"mean": [9.0]}, "observation.state": {"mean": [9.0]}, "observation.images.top": camera}
    assert with_dropped_stats(converted, source) == {**converted, "observation.images.top": camera}
    assert with_dropped_stats(source, converted) == source


def test_merge_joins_parts_into_one_run_and_refuses_a_partial_set_of_candidate_files(tmp_path):
    import json
    import subprocess
    import sys

    from test_reporting import hand_part

    from lerobot_sdn.reporting.runs import load_run

    run = Path(__file__).resolve().parents[2] / "scripts/closed_loop/run.py"
    for part in (hand_part("a", 100, [True, False], [[10.0], [30.0]], [1.0, 0.0]),
                 hand_part("b", 102, [True], [[20.0]], [1.0])):
        folder = tmp_path / part.name / "sdn_full"
        folder.mkdir(parents=True)
        (folder / "eval_info.json").write_text(json.dumps(part.info))
        argv = ["lerobot-eval", "--policy.path=ckpt", f"--eval.n_episodes={part.n_episodes}", f"--seed={part.seed}",
                f"--output_dir={folder}"]
        (folder / "run_meta.json").write_text(json.dumps({"argv": argv, "wall_s": 60.0, "host": "vm"}))
        (folder / "sdn_candidates.jsonl").write_text(json.dumps({"episode_ix": 0, "step": 0}) + "\n")

    def merge(out: Path) -> subprocess.CompletedProcess:
        return subprocess.run([sys.executable, str(run), "merge", "--parts", str(tmp_path / "b/sdn_full"),
                               str(tmp_path / "a/sdn_full"), "--out", str(out)], capture_output=True, text=True,
                              timeout=120)

    out = tmp_path / "whole/sdn_full"
    done = merge(out)
    assert done.returncode == 0, done.stderr
    assert done.stdout.strip() == f"2 parts, 3 episodes (seeds 100-102) -> {out}"
    joined = load_run(out)
    assert [row["episode_ix"] for row in joined.episodes] == [0, 1, 2] and joined.tasks[0].n_successes == 2
    meta = json.loads((out / "run_meta.json").read_text())
    assert meta["argv"] == ["lerobot-eval", "--policy.path=ckpt", "--eval.n_episodes=3", "--seed=100",
                            f"--output_dir={out}"]
    assert meta["wall_s"] == 120.0 and [p["folder"] for p in meta["parts"]] == [str(tmp_path / "b/sdn_full"),
                                                                               str(tmp_path / "a/sdn_full")]
    lines = [json.loads(line)["episode_ix"] for line in (out / "sdn_candidates.jsonl").read_text().splitlines()]
    assert lines == [0, 2]  # a's episode 0, then b's (seed 102)
    done = merge(out)
    assert done.returncode == 1 and done.stderr.strip().splitlines()[-1] == (
        f"--out {out}: exists; remove it or choose another folder")
    (tmp_path / "a/sdn_full/sdn_candidates.jsonl").unlink()
    done = merge(tmp_path / "other")
    assert done.returncode == 1 and "Traceback" not in done.stderr
    assert done.stderr.strip().splitlines()[-1] == (
        f"--parts: {tmp_path / 'a/sdn_full'} recorded no sdn_candidates.jsonl but the other parts did; evaluate "
        "every part with the same --sdn flags")


def test_merge_of_parts_that_recorded_candidates_some_restored_without_them_says_which(tmp_path):
    """Parts evaluated with --policy.sdn.record_candidates=true, one of them restored from a commit (results and
    run_meta.json, no candidates): the merge is the run without merged candidates, and its run_meta.json names the
    parts whose candidates were not kept."""
    import json

    from test_reporting import hand_part

    from lerobot_sdn.evaluation.parts import merge_run

    folders = []
    for part, candidates in ((hand_part("a", 100, [True, False], [[10.0], [30.0]], [1.0, 0.0]), False),
                             (hand_part("b", 102, [True], [[20.0]], [1.0]), True)):
        folder = tmp_path / part.name / "sdn_full"
        folder.mkdir(parents=True)
        (folder / "eval_info.json").write_text(json.dumps(part.info))
        argv = ["lerobot-eval", f"--seed={part.seed}", f"--eval.n_episodes={part.n_episodes}",
                "--policy.sdn.record_candidates=true", f"--output_dir={folder}"]
        (folder / "run_meta.json").write_text(json.dumps({"argv": argv, "wall_s": 60.0}))
        if candidates:
            (folder / "sdn_candidates.jsonl").write_text(json.dumps({"episode_ix": 0, "step": 0}) + "\n")
        folders.append(folder)
    overall = merge_run(folders, tmp_path / "whole")
    assert overall["n_episodes"] == 3 and not (tmp_path / "whole/sdn_candidates.jsonl").exists()
    meta = json.loads((tmp_path / "whole/run_meta.json").read_text())
    assert meta["candidates_not_kept"] == [str(folders[0])]


def test_a_part_that_recorded_candidates_on_a_two_cube_task_keeps_its_aim_steps(tmp_path):
    """run.py eval's part runner: after lerobot-eval (here a stand-in that writes one recorded step), the part's
    aim steps are written beside its candidates; without the record flag's file, or on a task without a second
    mode, none are."""
    import json
    import sys

    from test_aim_modes import CHECKPOINT, recorded_lines

    runner = load_runner()
    line = recorded_lines("transfer_cube_distractor", 3)[0]
    write = ("import pathlib, sys; out = pathlib.Path(sys.argv[1].split('=', 1)[1]); out.mkdir(parents=True); "
             f"(out / 'sdn_candidates.jsonl').write_text({json.dumps(json.dumps(line))} + '\\n')")
    for gym_id, kept in (("AlohaTransferCubeDistractor-v0", True), ("AlohaInsertion-v0", False)):
        out = tmp_path / gym_id
        argv = [sys.executable, "-c", write, f"--output_dir={out}", f"--policy.path={CHECKPOINT}",
                f"--env.task={gym_id}", "--seed=3"]
        runner.run_part(argv, out)
        assert (out / "run_meta.json").is_file() and (out / "aim_steps.jsonl").is_file() == kept
    steps = [json.loads(row) for row in (tmp_path / "AlohaTransferCubeDistractor-v0/aim_steps.jsonl").open()]
    assert [(row["episode"], row["step"], row["chosen"], len(row["to_target"])) for row in steps] == [(0, 0, 0, 4)]


def load_runner():
    import importlib.util

    path = Path(__file__).resolve().parents[2] / "scripts/closed_loop/run.py"
    module_spec = importlib.util.spec_from_file_location("closed_loop_run", path)
    module = importlib.util.module_from_spec(module_spec)
    module_spec.loader.exec_module(module)
    return module


def test_an_evaluation_in_parts_goes_on_where_a_killed_one_stopped_and_keeps_only_matching_parts(tmp_path):
    import json

    from test_reporting import hand_part

    from lerobot_sdn.experiments.closed_loop import part_specs
    from lerobot_sdn.reporting.runs import load_run

    runner = load_runner()
    ran = []

    def fake_lerobot_eval(argv: list[str], out_dir: Path) -> float:
        """What run_logged leaves behind: the part's eval_info.json, then its run_meta.json."""
        flag = {arg.split("=", 1)[0]: arg.split("=", 1)[1] for arg in argv if "=" in arg}
        seed, n = int(flag["--seed"]), int(flag["--eval.n_episodes"])
        ran.append((seed, n))
        part = hand_part(out_dir.name, seed, [(seed + i) % 2 == 0 for i in range(n)], [[10.0]] * n, [1.0] * n)
        out_dir.mkdir(parents=True)
        (out_dir / "eval_info.json").write_text(json.dumps(part.info))
        (out_dir / "run_meta.json").write_text(json.dumps({"argv": argv, "wall_s": 2.0}))
        return 2.0

    spec = EvalSpec(Path("ckpt"), tmp_path / "sdn_full", condition="sdn_full", n_episodes=5, seed=100)
    assert [(p.seed, p.n_episodes, p.output_dir.name) for p in part_specs(spec, 2)] == [
        (100, 2, "sdn_full_s100"), (102, 2, "sdn_full_s102"), (104, 1, "sdn_full_s104")]
    runner.evaluate_in_parts(spec, 2, fake_lerobot_eval)
    assert ran == [(100, 2), (102, 2), (104, 1)]
    whole = load_run(tmp_path / "sdn_full")
    assert [row["episode_ix"] for row in whole.episodes] == [0, 1, 2, 3, 4]
    assert [row["success"] for row in whole.episodes] == [True, False, True, False, True]  # seed parity

    # killed during the last part: the merged run and that part's run_meta.json were never written
    import shutil
    shutil.rmtree(tmp_path / "sdn_full")
    (tmp_path / "parts/sdn_full_s104/run_meta.json").unlink()
    ran.clear()
    runner.evaluate_in_parts(spec, 2, fake_lerobot_eval)
    assert ran == [(104, 1)] and load_run(tmp_path / "sdn_full").tasks[0].n_episodes == 5
    runner.evaluate_in_parts(spec, 2, fake_lerobot_eval)  # merged already: nothing runs
    assert ran == [(104, 1)]

    shutil.rmtree(tmp_path / "sdn_full")
    other = EvalSpec(Path("ckpt"), tmp_path / "sdn_full", condition="sdn_full", n_episodes=5, seed=100,
                     sdn_flags={"corruption": "mask"})
    with pytest.raises(SystemExit, match=r"sdn_full_s100: evaluated as .*corruption=state, this run needs .*"
                                         r"corruption=mask; remove that part or choose another --out"):
        runner.evaluate_in_parts(other, 2, fake_lerobot_eval)
    with pytest.raises(ValueError, match="part size must be at least 1 episode, got 0"):
        part_specs(spec, 0)


def test_the_task_flag_reaches_every_arms_lerobot_eval_and_is_the_single_task_flag(monkeypatch, tmp_path):
    runner = load_runner()
    committed = Path(__file__).resolve().parents[2] / "docs/closed_loop_results/dp_tc200/checkpoint"
    evaluated = []

    class Stop(Exception):
        pass

    def capture(spec, part_size):
        evaluated.append(eval_command(spec))
        if len(evaluated) == 2:
            raise Stop

    monkeypatch.setattr(runner, "evaluate_in_parts", capture)
    with pytest.raises(Stop):
        runner.main(["eval", "--checkpoint", str(committed), "--out", str(tmp_path), "--part-size", "25",
                     "--conditions", "base", "sdn_full", "--task", "AlohaTransferCubeDistractor-v0"])
    for argv in evaluated:
        assert [arg for arg in argv if arg.startswith("--env.task=")] == ["--env.task=AlohaTransferCubeDistractor-v0"]
    with pytest.raises(SystemExit):
        runner.main(["eval", "--checkpoint", str(committed), "--out", str(tmp_path), "--task", "Pong-v0"])
