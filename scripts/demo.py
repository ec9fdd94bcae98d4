#!/usr/bin/env python
"""The main job: ``lerobot-eval`` on the ALOHA simulator without and with SDN, and a summary of both.

By default it runs the Diffusion Policy trained here (``docs/closed_loop_results/dp_tc200/checkpoint``, its SDN
settings in the folder's ``sdn_config.json``) on TransferCube for a few seeds, once as lerobot runs it and once
with SDN (negatives: the cube's simulator mask zero-filled), and prints each episode's success, SDN's picks and
where the masked views (what SDN hides, side by side with the camera) and the episode videos are.

    python scripts/demo.py [--episodes 3] [--seed 7000]
    python scripts/demo.py --tiny                 # a tiny random PI0, one short episode (expect 0% success)
    python scripts/demo.py --policy DIR_OR_HUB_ID [--env-type aloha] [--corruption state] [-- lerobot-eval flags]

Extra arguments after ``--`` go to both lerobot-eval runs (e.g. ``-- --policy.sdn.num_samples=8``).
"""

from __future__ import annotations

import argparse
import json
import os
import re
import shutil
import subprocess
import sys
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
TRAINED = ROOT / "docs" / "closed_loop_results" / "dp_tc200" / "checkpoint"
"""The committed Diffusion Policy (see docs/closed_loop.md)."""
TRAINED_TASK = "AlohaTransferCube-v0"
"""The task its demonstrations show (lerobot's ALOHA envs default to AlohaInsertion-v0)."""

IMAGE_KEY = "observation.images.top"


def camera_size(checkpoint: Path) -> tuple[int, int] | None:
    """(height, width) of the camera a local checkpoint was trained on, ``None`` for a hub id."""
    config = checkpoint / "config.json"
    if not config.is_file():
        return None
    shape = json.loads(config.read_text())["input_features"][IMAGE_KEY]["shape"]
    return shape[1], shape[2]


def lerobot_eval(flags: list[str], out: Path, env: dict[str, str]) -> tuple[str, dict]:
    """Run lerobot-eval with ``flags`` into ``out``; its log and ``eval_info.json``'s ``overall``."""
    if out.exists():
        shutil.rmtree(out)
    cmd = [str(Path(sys.executable).parent / "lerobot-eval"), *flags, f"--output_dir={out}"]
    print("running:", " ".join(cmd), flush=True)
    done = subprocess.run(cmd, env=env, capture_output=True, text=True)
    log = done.stdout + done.stderr
    out.mkdir(parents=True, exist_ok=True)
    (out / "eval.log").write_text(log)
    if done.returncode != 0:
        print(log[-3000:])
        raise SystemExit(done.returncode)
    return log, json.loads((out / "eval_info.json").read_text())


def episode_successes(info: dict) -> list[bool]:
    return [bool(s) for task in info["per_task"] for s in task["metrics"]["successes"]]


def report(name: str, log: str, info: dict, seed: int) -> None:
    overall = info["overall"]
    successes = episode_successes(info)
    print(f"\n{name}: success {overall['pc_success']:.0f}% ({sum(successes)}/{len(successes)}); per seed: "
          + ", ".join(f"{seed + i} {'yes' if s else 'no'}" for i, s in enumerate(successes)))
    steps = re.findall(r"SDN picked \[([\d, ]+)\] of (\d+) \| grounding R=\[([^\]]*)\] \| smoothness S=\[([^\]]*)\] "
                       r"\| (\d+) ms", log)
    if steps:
        print(f"  SDN replanning steps: {len(steps)}; the first ones:")
        for picked, n, grounding, smoothness, ms in steps[:4]:
            print(f"    picked {picked} of {n}: grounding R={grounding}, smoothness S={smoothness}, {ms} ms")
    latency = overall.get("sdn_metrics", {}).get("latency") or {}
    if latency.get("p50_ms") is not None:
        print(f"  latency per replanning step: p50 {latency['p50_ms']:.0f} ms")
    print(f"  episode videos: {info['overall']['video_paths'][:1] or '-'}")


def lerobot_eval_runs(args: argparse.Namespace, policy: str, defaults: dict) -> dict[str, list[str]]:
    """lerobot-eval flags of the two runs, the policy alone and with SDN: the command-line choices, else
    ``defaults``; a local checkpoint's camera size."""
    env_type = args.env_type or defaults["env_type"]
    corruption = args.corruption or defaults["corruption"]
    shared = [f"--policy.path={policy}", "--policy.device=cpu", f"--env.type={env_type}",
              f"--env.episode_length={args.episode_length or defaults['episode_length']}",
              f"--eval.n_episodes={defaults['episodes']}", "--eval.batch_size=1", "--eval.use_async_envs=false",
              f"--seed={args.seed}"]
    task = args.task or defaults["task"]
    if task is not None:
        shared.append(f"--env.task={task}")
    size = None if args.tiny else camera_size(Path(policy))
    if size is not None:
        shared += [f"--env.observation_height={size[0]}", f"--env.observation_width={size[1]}"]
        if env_type.startswith("aloha_fast"):
            shared += [f"--env.visualization_height={size[0]}", f"--env.visualization_width={size[1]}"]
    sdn = ["--policy.sdn.enable=true", f"--policy.sdn.corruption={corruption}"]
    if corruption == "mask" and env_type.endswith("_sdn"):
        sdn += ["--policy.sdn.masking.source=simulator",
                f"--policy.sdn.masking.debug_dir={args.out / 'masked_views'}"]
    return {"lerobot's policy": shared, "with SDN": [*shared, *sdn]}


def parse_args(argv: list[str] | None) -> argparse.Namespace:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--policy", help="checkpoint folder or hub id (default: the committed Diffusion Policy)")
    parser.add_argument("--tiny", action="store_true", help="run a tiny random PI0 built offline instead")
    parser.add_argument("--out", type=Path, default=ROOT / "outputs" / "demo", help="output folder")
    parser.add_argument("--episodes", type=int, default=3, help="episodes per run (seeds --seed, --seed + 1, ...)")
    parser.add_argument("--seed", type=int, default=7000, help="first episode seed (unused by the experiments)")
    parser.add_argument("--env-type", default=None,
                        help="lerobot env type (default: aloha_fast_sdn, which renders the object masks; --tiny: "
                             "aloha)")
    parser.add_argument("--task", default=None,
                        help="gym-aloha task, --env.task (default: AlohaTransferCube-v0, the committed policy's task; "
                             "--tiny and --policy: the env's default)")
    parser.add_argument("--episode-length", type=int, default=None, help="steps per episode (default 400; "
                        "--tiny: 20)")
    parser.add_argument("--corruption", default=None, choices=["mask", "text", "state"],
                        help="negative observation (default: mask with simulator masks; --tiny: state)")
    parser.add_argument("extra", nargs="*", help="more lerobot-eval flags, after --")
    return parser.parse_args(argv)


def trained_defaults(args: argparse.Namespace) -> dict:
    """Defaults of a run of the committed checkpoint or of ``--policy``."""
    return {"env_type": "aloha_fast_sdn", "episode_length": 400, "corruption": "mask", "episodes": args.episodes,
            "task": None if args.policy else TRAINED_TASK}


def main(argv: list[str] | None = None) -> int:
    args = parse_args(argv)
    env = {**os.environ, "MUJOCO_GL": os.environ.get("MUJOCO_GL", "egl"), "OMP_NUM_THREADS": "1",
           "HF_HUB_OFFLINE": os.environ.get("HF_HUB_OFFLINE", "1")}
    if args.tiny:
        sys.path.insert(0, str(ROOT / "scripts"))
        from tiny_checkpoints import build_tiny_checkpoint

        policy = str(build_tiny_checkpoint("pi0", args.out / "tiny_pi0"))
        env["PYTHONPATH"] = str(ROOT / "scripts" / "offline_tiny")  # the test-only tiny-model hooks
        print(f"built a tiny random PI0 at {policy} (random weights: expect 0% success)")
        defaults = {"env_type": "aloha", "episode_length": 20, "corruption": "state", "episodes": 1, "task": None}
    else:
        policy = args.policy or str(TRAINED)
        if args.policy is None and not TRAINED.is_dir():
            raise SystemExit(f"{TRAINED} is missing: this checkout lacks the committed checkpoint; run with --tiny "
                             "or --policy DIR")
        defaults = trained_defaults(args)
    runs = lerobot_eval_runs(args, policy, defaults)
    results = {}
    for (name, flags), folder in zip(runs.items(), ("base", "sdn")):
        results[name] = lerobot_eval([*flags, *args.extra], args.out / folder, env)
    for name, (log, info) in results.items():
        report(name, log, info, args.seed)
    views = sorted((args.out / "masked_views").glob("*.mp4"))
    if views:
        print(f"\nmasked views (camera with the mask tinted | what SDN's negative sees): {views[0]}"
              f"{f' (+{len(views) - 1} more)' if len(views) > 1 else ''}")
    print(f"logs: {args.out}/base/eval.log, {args.out}/sdn/eval.log")
    return 0


if __name__ == "__main__":
    sys.exit(main())
