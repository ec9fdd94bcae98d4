"""``lerobot-sdn-compare`` on a tiny Diffusion Policy in the ALOHA simulator: shards on a local Ray instance of two
workers merge into exactly what one shard per arm gives in this process; the same command run again keeps every
shard, and one with other settings is refused; a shard that raises or dies is retried once, then named in one
line."""

import json
import signal
from pathlib import Path

import pytest

from lerobot_sdn.compare.cli import main
from lerobot_sdn.compare.config import CompareConfig, parse_command_line
from lerobot_sdn.compare.evaluate import ShardResult, evaluate_shard, write_finished
from lerobot_sdn.compare.shards import plan_shards
from lerobot_sdn.evaluation.parts import merge_run


def flags(checkpoint: Path, out: Path, *more: str) -> list[str]:
    return [f"--policy.path={checkpoint}", "--policy.device=cpu", "--env.type=aloha_fast_sdn",
            "--env.task=AlohaTransferCube-v0", "--env.episode_length=10", "--env.observation_height=96",
            "--env.observation_width=128", "--env.visualization_height=48", "--env.visualization_width=64",
            "--policy.sdn.masking.source=simulator", "--policy.sdn.num_samples=4", "--policy.sdn.knn_k=2",
            "--policy.sdn.top_m=2", "--arms=base,sdn", "--n_episodes=2", f"--output_dir={out}", *more]


def episodes(folder: Path) -> list[dict]:
    info = json.loads((folder / "eval_info.json").read_text())
    return info["per_task"][0]["metrics"]["sdn_metrics"]["per_episode"]


def outcome(row: dict) -> tuple:
    return row["episode_ix"], row["success"], row["n_steps"], row["jerk_rms"], row["atv"], row["n_replans"]


@pytest.fixture(scope="module")
def local_ray():
    """One local Ray instance of two CPUs for the module (the command uses the connection its process has, as
    it would start one with --workers=2); started once, since that takes seconds."""
    import ray

    from lerobot_sdn.compare.engine import ray_session

    with ray_session(CompareConfig(arms="base,sdn", output_dir=Path("unused"), workers=2)):
        assert ray.cluster_resources()["CPU"] == 2
        yield


def test_two_local_workers_merge_into_one_shard_per_arm_and_a_rerun_keeps_or_refuses(local_ray, tiny_diffusion,
                                                                                      tmp_path, capsys):
    checkpoint, out = tiny_diffusion["DDIM"], tmp_path / "ray"
    command = flags(checkpoint, out, "--shard_size=1", "--workers=2")
    assert main(command) == 0
    assert "2 arms x 2 episodes in 4 shards (0 finished before)" in capsys.readouterr().out

    # the same arms, one shard each, in this process without Ray: lerobot-eval's loop over both seeds at once
    config, lerobot_flags = parse_command_line(flags(checkpoint, tmp_path / "one", "--shard_size=2"))
    for shard in plan_shards(config, lerobot_flags):
        write_finished(shard, evaluate_shard(shard, progress=lambda done: None))
        merge_run([shard.folder], tmp_path / "one" / shard.arm)
    for arm in ("base", "sdn"):
        sharded, whole = episodes(out / arm), episodes(tmp_path / "one" / arm)
        assert [outcome(row) for row in sharded] == [outcome(row) for row in whole]
        merged = json.loads((out / arm / "eval_info.json").read_text())["overall"]
        assert merged["parts"] == [{"seed": 1000, "n_episodes": 1}, {"seed": 1001, "n_episodes": 1}]
    base, sdn = episodes(out / "base"), episodes(out / "sdn")
    assert [row["jerk_rms"] for row in base] != [row["jerk_rms"] for row in sdn]  # SDN chose other chunks
    # SDN's arm timed the simulator's masking step: a replanning step costs its policy step plus its masking
    assert all(row["masking_ms"] is not None for row in sdn) and all(row["masking_ms"] is None for row in base)
    sdn_overall = json.loads((out / "sdn" / "eval_info.json").read_text())["overall"]["sdn_metrics"]
    totals = [p + m for row in sdn for p, m in zip(row["replan_ms"], row["masking_ms"], strict=True)]
    assert sdn_overall["total_latency"]["mean_ms"] == pytest.approx(sum(totals) / len(totals))
    report = (out / "report.md").read_text()
    assert "| sdn | 2 |" in report and "total p50 (ms)" in report and (out / "report.png").stat().st_size > 0

    logs = {log: log.read_text() for log in (out / "shards").glob("*/*.log")}
    assert len(logs) == 4
    assert main(command) == 0  # nothing left to run: Ray is not even started
    assert "(4 finished before)" in capsys.readouterr().out
    assert {log: log.read_text() for log in logs} == logs

    with pytest.raises(SystemExit):
        main([*command, "--policy.sdn.knn_k=3"])
    line = capsys.readouterr().err.strip().splitlines()[-1]
    assert line == (f"error: --output_dir: {out.resolve()}/shards/sdn/s1000-1000: was evaluated with other settings: it "
                    "ran with --policy.sdn.knn_k=2, this run needs --policy.sdn.knn_k=3; remove that shard to evaluate it "
                    "again with this run's settings, or choose another --output_dir")
    with pytest.raises(SystemExit):
        main(flags(checkpoint, out, "--shard_size=2"))
    line = capsys.readouterr().err.strip().splitlines()[-1]
    assert line.startswith(f"error: --output_dir: {out.resolve()}/shards/base/s1000-1000: is a finished shard of "
                           "seeds 1000-1000, which this run's shards (seeds 1000-1001 by --shard_size) do not tile")


BACKGROUND_COMPARISON = """
import json, signal, sys, time
from pathlib import Path

import ray

from lerobot_sdn.compare.config import CompareConfig
from lerobot_sdn.compare.engine import ray_session, run_shards
from lerobot_sdn.compare.evaluate import ShardResult
from lerobot_sdn.compare.shards import plan_shards

out = Path(sys.argv[1])
started, ended = out / "started", out / "ended"

def refuse_once_the_other_runs(shard, progress):
    if shard.first_seed == 1000:
        while not started.exists():
            time.sleep(0.2)
        return ShardResult(config_error="sdn.masking.detector: cannot load it; name a local folder")
    started.touch()
    time.sleep(20)
    ended.touch()
    return ShardResult(info={"seed": shard.first_seed}, meta={})

config = CompareConfig(arms="base,sdn", output_dir=out, n_episodes=2, shard_size=1, workers=2)
shards = [shard for shard in plan_shards(config, ["--policy.path=ckpt"]) if shard.arm == "sdn"]
finished = []
with ray_session(config):
    handler = ray.get(ray.remote(lambda: repr(signal.getsignal(signal.SIGINT))).remote())  # not a shard's task
    failures = run_shards(shards, config, on_finished=lambda shard, result: finished.append(shard.name),
                          on_progress=lambda done: None, evaluate=refuse_once_the_other_runs)
print("RESULT " + json.dumps({"driver": repr(signal.getsignal(signal.SIGINT)), "worker": handler,
                              "failures": [failure.line() for failure in failures], "finished": finished,
                              "ended": ended.exists(), "log": str(shards[0].log)}))
"""


def test_a_comparison_started_in_the_background_gives_its_workers_pythons_sigint_handler(tmp_path):
    """Under `nohup ... &` the command, Ray and its workers start with SIGINT ignored, and Ray's stop of a running
    task (its KeyboardInterrupt) did nothing: a refused arm's other shard ran to its end and counted as finished,
    or, stopped while Ray deferred SIGINT around the task's start, failed with a TypeError. Here the comparison
    runs in a process started with SIGINT ignored: every worker of its Ray session has Python's handler from its
    start, and the refused arm's other shard, running when its sibling reports, is stopped."""
    import subprocess
    import sys

    done = subprocess.run([sys.executable, "-c", BACKGROUND_COMPARISON, str(tmp_path)], capture_output=True,
                          text=True, timeout=300, check=False,
                          preexec_fn=lambda: signal.signal(signal.SIGINT, signal.SIG_IGN))
    output = done.stdout + done.stderr
    assert done.returncode == 0, output[-4000:]
    result = json.loads(output.split("RESULT ")[-1].splitlines()[0])
    assert result["driver"] == "<Handlers.SIG_IGN: 1>"  # what the background start gave the command
    assert result["worker"] == "<built-in function default_int_handler>"
    refused = (f"--arms sdn: sdn.masking.detector: cannot load it; name a local folder (found by sdn seeds "
               f"1000-1000; log: {result['log']})")
    assert result["failures"] == [refused]
    assert result["finished"] == [] and not result["ended"]


def test_a_shard_that_raises_or_dies_is_retried_once_then_named_in_one_line(local_ray, tmp_path):
    from lerobot_sdn.compare.engine import run_shards

    config = CompareConfig(arms="base,sdn", output_dir=tmp_path, n_episodes=2, shard_size=1, workers=2)
    shards = plan_shards(config, ["--policy.path=ckpt"])
    attempts = str(tmp_path / "attempts")

    def flaky(shard, progress):  # defined here, so that Ray ships it to the workers by value
        import os
        import signal
        import time
        from pathlib import Path

        from lerobot_sdn.compare.evaluate import ShardResult

        tries = Path(attempts) / f"{shard.folder.parent.name}_{shard.first_seed}"
        tries.parent.mkdir(exist_ok=True)
        with tries.open("a") as file:
            file.write("attempt\n")
        attempt = len(tries.read_text().splitlines())
        if shard.arm == "sdn" and shard.first_seed == 1000:
            return ShardResult(config_error="sdn.masking.detector: cannot load it; name a local folder")
        if shard.arm == "sdn":
            time.sleep(30)  # the arm's other shard would find the same: it is stopped before it finishes
        if shard.first_seed == 1000:
            raise RuntimeError(f"boom at seed {shard.first_seed}\nsecond line")
        if attempt == 1:
            os.kill(os.getpid(), signal.SIGKILL)  # a killed worker, or a native crash
        progress(1)
        return ShardResult(info={"seed": shard.first_seed}, meta={"attempt": attempt})

    finished, progress = [], []
    failures = run_shards(shards, config, on_finished=lambda shard, result: finished.append((shard.name, result)),
                          on_progress=progress.append, evaluate=flaky)
    assert finished == [("base seeds 1001-1001", ShardResult(info={"seed": 1001}, meta={"attempt": 2}))]
    assert progress[-1] == 1
    by_arm = {arm: [failure.line() for failure in failures if failure.shard.arm == arm] for arm in ("base", "sdn")}
    assert by_arm["base"] == [f"shard base seeds 1000-1000 failed twice: RuntimeError: boom at seed 1000; log: "
                              f"{shards[0].log}"]
    assert by_arm["sdn"] == [f"--arms sdn: sdn.masking.detector: cannot load it; name a local folder (found by sdn "
                             f"seeds 1000-1000; log: {shards[2].log})"]
    tried = {path.name: len(path.read_text().splitlines()) for path in Path(attempts).iterdir()}
    assert tried["base_1000"] == 2 and tried["base_1001"] == 2  # raised, then again; killed, then done
    assert tried["sdn_1000"] == 1  # an invalid setting is not retried
