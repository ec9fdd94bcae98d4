"""lerobot's own ``lerobot-eval`` console script runs SDN on the ALOHA simulator (subprocess, tiny PI0)."""

import json
import os
import re
import subprocess
import sys
from pathlib import Path

HOOKS = Path(__file__).resolve().parents[1] / "scripts" / "offline_tiny"


def run_eval(checkpoint: Path, output_dir: Path, *flags: str, env_type: str = "aloha") -> str:
    env = {**os.environ, "MUJOCO_GL": "egl", "HF_HUB_OFFLINE": "1", "OMP_NUM_THREADS": "1",
           "PYTHONPATH": str(HOOKS)}  # the test-only tiny-model hooks, see scripts/offline_tiny
    cmd = [f"{sys.prefix}/bin/lerobot-eval", f"--policy.path={checkpoint}", f"--env.type={env_type}",
           "--env.episode_length=8", "--eval.use_async_envs=false", "--policy.device=cpu",
           f"--output_dir={output_dir}", *flags]
    done = subprocess.run(cmd, env=env, capture_output=True, text=True, timeout=600)
    log = done.stdout + done.stderr
    assert done.returncode == 0, log[-4000:]
    return log


def test_lerobot_eval_runs_sdn_per_environment(tiny_checkpoints, tmp_path):
    log = run_eval(tiny_checkpoints["pi0"], tmp_path, "--eval.n_episodes=2", "--eval.batch_size=2",
                   "--policy.sdn.enable=true", "--policy.sdn.corruption=state", "--policy.sdn.num_samples=6",
                   "--policy.sdn.knn_k=3", "--policy.sdn.top_m=2")
    picks = re.findall(r"SDN picked \[(\d+), (\d+)\] of 6", log)
    # 8 steps with n_action_steps 5: two replanning steps, each choosing for both environments
    assert len(picks) == 2, log[-4000:]
    info = json.loads((tmp_path / "eval_info.json").read_text())
    assert info["overall"]["n_episodes"] == 2


def test_lerobot_eval_runs_adaptive_sdn_and_reports_the_candidates_per_step(tiny_checkpoints, tmp_path):
    log = run_eval(tiny_checkpoints["pi0"], tmp_path, "--eval.n_episodes=2", "--eval.batch_size=1",
                   "--policy.sdn.enable=true", "--policy.sdn.corruption=state", "--policy.sdn.num_samples=8",
                   "--policy.sdn.knn_k=2", "--policy.sdn.top_m=2", "--policy.sdn.adaptive=true",
                   "--policy.sdn.adaptive_round=2")
    used = [int(n) for n in re.findall(r"SDN picked \[\d+\] of (\d+) \(adaptive, at most 8\)", log)]
    # the selection needs knn_k + 1 = 3 candidates, so rounds are compared from 4 on: a stop at 6 or 8
    assert len(used) == 4 and set(used) <= {6, 8}, log[-4000:]
    info = json.loads((tmp_path / "eval_info.json").read_text())
    metrics = info["per_task"][0]["metrics"]["sdn_metrics"]
    per_episode = [e["mean_candidates"] for e in metrics["per_episode"]]
    assert per_episode == [sum(used[:2]) / 2, sum(used[2:]) / 2]  # 2 replanning steps per episode
    assert metrics["aggregated"]["mean_candidates"] == sum(used) / 4
    run = info["overall"]["sdn_metrics"]["run"]
    assert (run["adaptive"], run["num_candidates"]) == (True, 8)
    assert "candidates per step" in log


def test_lerobot_eval_without_sdn_runs_no_selection(tiny_checkpoints, tmp_path):
    log = run_eval(tiny_checkpoints["pi0"], tmp_path, "--eval.n_episodes=1", "--eval.batch_size=1")
    assert "SDN picked" not in log


def test_lerobot_eval_with_simulator_object_masks(tiny_checkpoints, tmp_path):
    """Default corruption (mask) with ground-truth masks rendered by the simulator, across two episodes."""
    log = run_eval(tiny_checkpoints["pi0"], tmp_path, "--eval.n_episodes=2", "--eval.batch_size=1",
                   "--policy.sdn.enable=true", "--policy.sdn.masking.source=simulator", "--policy.sdn.num_samples=4",
                   "--policy.sdn.knn_k=2", "--policy.sdn.top_m=2", env_type="aloha_fast_sdn")
    assert len(re.findall(r"SDN picked \[\d+\] of 4", log)) == 4, log[-4000:]  # 2 replanning steps per episode
    assert "stage 1 skipped" not in log  # the peg and socket were found in every frame


def test_lerobot_eval_runs_sdn_on_diffusion_policy_with_simulator_masks(tiny_diffusion, tmp_path):
    """Diffusion Policy (DDPM checkpoint, run with DDIM as lerobot's flag allows) with the default mask
    corruption: 12 steps, 5 executed per chunk, so 3 replanning steps in each of the 2 episodes; with DDIM every
    step's candidates are written beside eval_info.json too."""
    for scheduler in ("DDPM", "DDIM"):
        out = tmp_path / scheduler
        log = run_eval(tiny_diffusion["DDPM"], out, "--eval.n_episodes=2", "--eval.batch_size=1",
                       "--env.episode_length=12", "--env.observation_height=96", "--env.observation_width=128",
                       f"--policy.noise_scheduler_type={scheduler}", "--policy.sdn.enable=true",
                       "--policy.sdn.masking.source=simulator", "--policy.sdn.num_samples=4",
                       "--policy.sdn.knn_k=2", "--policy.sdn.top_m=2",
                       f"--policy.sdn.record_candidates={str(scheduler == 'DDIM').lower()}", env_type="aloha_fast_sdn")
        picks = [int(i) for i in re.findall(r"SDN picked \[(\d+)\] of 4", log)]
        assert len(picks) == 6, log[-4000:]
        assert "stage 1 skipped" not in log
        run = json.loads((out / "eval_info.json").read_text())["overall"]["sdn_metrics"]["run"]
        assert (run["policy_type"], run["method"], run["num_candidates"]) == ("diffusion", "sdn", 4)
    lines = [json.loads(line) for line in (out / "sdn_candidates.jsonl").read_text().splitlines()]
    assert [(line["episode_ix"], line["step"]) for line in lines] == [(e, s) for e in (0, 1) for s in (0, 5, 10)]
    assert [line["chosen"] for line in lines] == picks
    assert all(len(line["positives"]) == 4 and len(line["positives"][0]) == 15 for line in lines)
    assert not (tmp_path / "DDPM" / "sdn_candidates.jsonl").exists()


def test_lerobot_eval_runs_sdn_on_xvla_with_simulator_masks(tiny_xvla, tmp_path):
    """X-VLA with the default mask corruption: 12 steps, 5 executed per chunk, so 3 replanning steps in each
    of the 2 episodes (the 96x128 frames are resized to the tiny model's 64x64 inside X-VLA)."""
    log = run_eval(tiny_xvla, tmp_path, "--eval.n_episodes=2", "--eval.batch_size=1",
                   "--env.episode_length=12", "--env.observation_height=96", "--env.observation_width=128",
                   "--policy.sdn.enable=true", "--policy.sdn.masking.source=simulator",
                   "--policy.sdn.num_samples=4", "--policy.sdn.knn_k=2", "--policy.sdn.top_m=2",
                   env_type="aloha_fast_sdn")
    assert len(re.findall(r"SDN picked \[\d+\] of 4", log)) == 6, log[-4000:]
    assert "stage 1 skipped" not in log
    run = json.loads((tmp_path / "eval_info.json").read_text())["overall"]["sdn_metrics"]["run"]
    assert (run["policy_type"], run["method"], run["num_candidates"]) == ("xvla", "sdn", 4)


TOKENIZED_EVAL = """
import json, sys
import lerobot.scripts.lerobot_eval as lerobot_eval
from lerobot.processor.tokenizer_processor import TokenizerProcessorStep

tokenize, seen = TokenizerProcessorStep._tokenize_text, []

def recording(self, text):  # what lerobot's own tokenizer step encodes, decoded back
    tokens = tokenize(self, text)
    seen.extend(self.input_tokenizer.decode(ids, skip_special_tokens=True) for ids in tokens["input_ids"].tolist())
    return tokens

TokenizerProcessorStep._tokenize_text = recording
sys.argv = ["lerobot-eval", *json.loads(sys.argv[1])]
try:
    lerobot_eval.main()
finally:
    print("TOKENIZED " + json.dumps(seen))
"""


def test_lerobot_eval_tokenizes_each_episodes_instruction_and_runs_the_mask_plus_text_negative(tiny_checkpoints,
                                                                                               tmp_path):
    """The instruction task names a cube per seed (seed 3: blue, seed 4: red); lerobot-eval hands the env's task
    string to the policy's tokenizer at every step of that episode, and SDN runs with the combined negative."""
    env = {**os.environ, "MUJOCO_GL": "egl", "HF_HUB_OFFLINE": "1", "OMP_NUM_THREADS": "1", "PYTHONPATH": str(HOOKS)}
    flags = [f"--policy.path={tiny_checkpoints['smolvla']}", "--policy.device=cpu", "--env.type=aloha_fast_sdn",
             "--env.task=AlohaTransferCubeInstruction-v0", "--env.observation_height=96",
             "--env.observation_width=128", "--env.episode_length=6", "--eval.n_episodes=2", "--eval.batch_size=1",
             "--eval.use_async_envs=false", "--seed=3", f"--output_dir={tmp_path}", "--policy.sdn.enable=true",
             "--policy.sdn.corruption=mask+text", "--policy.sdn.masking.source=simulator",
             "--policy.sdn.num_samples=4", "--policy.sdn.knn_k=2", "--policy.sdn.top_m=2"]
    done = subprocess.run([sys.executable, "-c", TOKENIZED_EVAL, json.dumps(flags)], env=env, capture_output=True,
                          text=True, timeout=600)
    log = done.stdout + done.stderr
    assert done.returncode == 0, log[-4000:]
    seen = json.loads(log.split("TOKENIZED ")[-1].splitlines()[0])
    # 6 steps per episode, each preprocessed once
    assert seen == ["transfer the blue cube"] * 6 + ["transfer the red cube"] * 6, seen
    assert len(re.findall(r"SDN picked \[\d+\] of 4", log)) == 4, log[-4000:]  # replanning at steps 0 and 5
    info = json.loads((tmp_path / "eval_info.json").read_text())
    assert [row["wrong_object"] for row in info["per_task"][0]["metrics"]["sdn_metrics"]["per_episode"]] == [
        False, False]
