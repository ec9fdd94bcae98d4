#!/usr/bin/env python
"""Closed-loop experiment driver: train a policy from scratch (Diffusion Policy or a reduced SmolVLA), evaluate the
arms, report them paired per seed (docs/closed_loop.md, docs/closed_loop_protocol.md).

    run.py train --dataset DIR --out DIR --arch diffusion [--steps N] [--batch-size B] [--lr 1e-4]
    run.py train --dataset DIR --out DIR --arch smolvla --vlm DIR [--init-checkpoint DIR --lr 1e-4]
    run.py eval --checkpoint DIR --out DIR [--conditions base sdn_full ...] [--n-episodes 50] [--seed 1000]
                [--task AlohaTransferCubeDistractor-v0]   # default AlohaTransferCube-v0
                [--sdn corruption=state --sdn num_samples=8 ...] [--policy num_inference_steps=50 ...]
                [--env light_shift=2 ...]   # --env.KEY=VALUE for every condition: a shifted scene
                [--part-size 50]   # in parts of 50 seeds (DIR/parts/), merged; run it again to go on after a kill
    run.py merge --parts DIR DIR ... --out DIR   # one arm evaluated in parts on consecutive seeds, as one run
    run.py table --out DIR [--reference base] [--plot PNG]   # paired tables (and plot) of <DIR>/<arm>/eval_info.json
    run.py resume --out DIR        # a train run, on from its last checkpoint (log DIR.leg<N>.log)
    run.py carry --out DIR --to CARRIED   # its last checkpoint and logs into CARRIED (commit it: outputs/ may go)
    run.py restore --carried CARRIED      # on a new machine: the carried run back where it ran, for resume
    run.py video --dataset PNG_DIR --out MP4_DIR   # a recorded dataset with the camera as h264 yuv444p mp4
    run.py curve --log DIR.log [DIR.leg2.log ... --resumed-from STEP ...] --log-freq 100 --csv CSV [--plot PNG]
                                   # lerobot-train's loss curve, joined over resumed legs
    run.py modes --run DIR/sdn_full   # decoy or two-cube run: grounded share among all candidates vs SDN's picks
    run.py modes --run DIR/parts/sdn_full_s* --out RESULTS/sdn_full   # the same over an arm's parts

Every run writes ``run_meta.json`` (argv, wall seconds, host, start time) next to lerobot's outputs.
Run with MUJOCO_GL=egl OMP_NUM_THREADS=1 HF_HUB_OFFLINE=1.
"""

from __future__ import annotations

import argparse
import json
import os
import subprocess
import sys
import time
from collections.abc import Callable
from dataclasses import replace
from pathlib import Path

from lerobot_sdn.experiments.closed_loop import (
    CONDITIONS,
    TRAIN_LOG_FIELDS,
    VIDEO_ENCODING,
    DiffusionArch,
    EvalSpec,
    SmolVLAArch,
    TrainSpec,
    checkpoint_camera,
    eval_command,
    part_specs,
    resume_command,
    train_command,
    resumed_training_curve,
    video_command,
    with_dropped_stats,
)
from lerobot_sdn.envs.configs import GYM_TASKS
from lerobot_sdn.experiments.carried_training import CARRIED_FILE, carry_run, restore_run
from lerobot_sdn.evaluation import parts
from lerobot_sdn.evaluation.lerobot_eval_hook import CANDIDATES_FILE
from lerobot_sdn.experiments.aim_modes import (
    AIM_STEPS_FILE,
    APPROACH_STEPS,
    DECOY_LABELS,
    TWO_CUBE_LABELS,
    StepModes,
    mode_places,
    step_modes,
    steps_from_lines,
    steps_to_lines,
    summarize,
)
from lerobot_sdn.reporting.plots import plot_paired, plot_training_curve
from lerobot_sdn.reporting.runs import Run, load_run
from lerobot_sdn.reporting.tables import paired_report

MODES_FILES = {"transfer_cube": "decoy_modes.json", "transfer_cube_distractor": "cube_modes.json",
               "transfer_cube_instruction": "cube_modes.json"}
"""What ``run.py modes`` writes into the run's folder, per task: the second mode is the decoy region on
TransferCube, the other cube on the two-cube tasks."""


def key_value(text: str) -> tuple[str, str]:
    """argparse type of ``--sdn`` and ``--policy``: ``KEY=VALUE``."""
    key, equals, value = text.partition("=")
    if not (key and equals):
        raise argparse.ArgumentTypeError(f"expected KEY=VALUE, got {text!r}")
    return key, value


def positive_int(text: str) -> int:
    """argparse type of ``--part-size``."""
    if not text.isdigit() or int(text) < 1:
        raise argparse.ArgumentTypeError(f"expected a whole number of episodes of at least 1, got {text!r}")
    return int(text)


def run_logged(argv: list[str], out_dir: Path, leg: str = "") -> float:
    """Run ``argv`` (log to ``<out_dir><leg>.log``, unbuffered so that a killed run keeps its log, with Python's
    fault handler on so that a run killed by a native crash logs where it was), write
    ``<out_dir>/run_meta<leg>.json``; return wall seconds. A failed command ends this one."""
    out_dir.parent.mkdir(parents=True, exist_ok=True)
    started = parts.utc_now()
    start = time.perf_counter()
    log_path = f"{out_dir}{leg}.log"
    with open(log_path, "w") as log:
        env = {**os.environ, "PYTHONUNBUFFERED": "1", "PYTHONFAULTHANDLER": "1"}
        done = subprocess.run(argv, stdout=log, stderr=subprocess.STDOUT, env=env, check=False)
    seconds = time.perf_counter() - start
    if done.returncode != 0:
        raise SystemExit(f"{argv[0]} failed ({done.returncode}); see {log_path}")
    out_dir.mkdir(parents=True, exist_ok=True)
    (out_dir / f"run_meta{leg}.json").write_text(json.dumps(parts.run_meta(argv, seconds, started), indent=2) + "\n")
    return seconds


def next_leg(out_dir: Path) -> str:
    """The suffix of a resumed training run's next leg: ``.leg2`` after the first run, then ``.leg3``, ..."""
    legs = [int(path.name.removesuffix(".log").rsplit(".leg", 1)[1])
            for path in out_dir.parent.glob(f"{out_dir.name}.leg*.log")]
    return f".leg{max(legs, default=1) + 1}"


def to_video(png_root: Path, video_root: Path) -> None:
    """``png_root`` with the camera as mp4 (``VIDEO_ENCODING``) in ``video_root``, its dropped stats restored."""
    if video_root.exists():
        raise SystemExit(f"--out {video_root}: exists; remove it or choose another folder")
    run_logged(video_command(png_root, video_root), video_root)
    converted = video_root / "meta" / "stats.json"
    source = json.loads((png_root / "meta" / "stats.json").read_text())
    restored = with_dropped_stats(json.loads(converted.read_text()), source)
    converted.write_text(json.dumps(restored, indent=4) + "\n")


def arm_runs(out_root: Path) -> list[Run]:
    """The arms evaluated under ``out_root`` (``<out_root>/<arm>/eval_info.json``), in ``CONDITIONS`` order."""
    return [load_run(out_root / arm, label=arm) for arm in CONDITIONS if (out_root / arm / "eval_info.json").exists()]


def reference_run(runs: list[Run], out_root: Path, reference: str | None) -> Run:
    """The arm named ``reference``; by default ``base`` when it ran, else the first arm."""
    labels = [run.label for run in runs]
    if not runs:
        raise SystemExit(f"--out {out_root}: no <arm>/eval_info.json for any arm of {', '.join(CONDITIONS)}; "
                         "run run.py eval first")
    name = reference or ("base" if "base" in labels else labels[0])
    if name not in labels:
        raise SystemExit(f"--reference {name}: {out_root} has no {name}/eval_info.json (arms there: "
                         f"{', '.join(labels)}); pick one of those")
    return runs[labels.index(name)]


def report(runs: list[Run], base: Run) -> str:
    """``runs`` paired per seed with ``base`` (one of them), with each arm's wall seconds."""
    wall = {run.label: json.loads((run.folder / parts.RUN_META).read_text())["wall_s"] for run in runs
            if (run.folder / parts.RUN_META).exists()}
    return paired_report(runs, base, wall)


def run_flag(run_dir: Path, flag: str) -> str:
    """The value of lerobot-eval's ``flag`` (``--seed``, ``--policy.path``) in the run's ``run_meta.json``."""
    try:
        return parts.run_flag(run_dir, flag)
    except ValueError as error:
        raise SystemExit(f"{error}; evaluate with run.py eval") from None


def merge_run(part_dirs: list[Path], out: Path) -> dict:
    """The run ``part_dirs`` (``run.py eval``'s folders of one arm on consecutive seed ranges) make together,
    written into ``out`` (:func:`lerobot_sdn.evaluation.parts.merge_run`); returns its ``overall``."""
    if out.exists():
        raise SystemExit(f"--out {out}: exists; remove it or choose another folder")
    for folder in part_dirs:
        for name in ("eval_info.json", parts.RUN_META):
            if not (folder / name).is_file():
                raise SystemExit(f"--parts: {folder / name} does not exist; pass run.py eval's <out>/<arm> folders")
    try:
        return parts.merge_run(part_dirs, out)
    except parts.UnevenCandidatesError as error:
        raise SystemExit(f"--parts: {error}; evaluate every part with the same --sdn flags") from None
    except ValueError as error:
        raise SystemExit(f"--parts: {error}") from None


def recorded_steps(run_dir: Path) -> list[StepModes]:
    """The modes of the run's recorded candidates (``--sdn record_candidates=true``), episodes numbered within the
    run, kept in ``<run>/aim_steps.jsonl`` and read from there when it exists (a committed part has no candidates):
    on TransferCube the cube vs the decoy region, on a two-cube task the episode's target cube vs the other one.
    Episode ``i`` is seed ``--seed + i``, from which the env draws the objects' poses (and the target, on the
    instruction task); candidates are unnormalised with the evaluated checkpoint's own postprocessor."""
    kept = run_dir / AIM_STEPS_FILE
    if kept.is_file():
        with kept.open() as lines:
            return steps_from_lines(json.loads(line) for line in lines)
    import numpy as np
    import torch
    from lerobot.processor import PolicyProcessorPipeline
    from lerobot.processor.converters import policy_action_to_transition, transition_to_policy_action

    candidates = run_dir / CANDIDATES_FILE
    if not candidates.exists():
        raise SystemExit(f"{candidates}: no recorded candidates; evaluate with --sdn record_candidates=true")
    task, seed = moded_task(run_dir), int(run_flag(run_dir, "--seed"))
    postprocessor = PolicyProcessorPipeline.from_pretrained(
        run_flag(run_dir, "--policy.path"), config_filename="policy_postprocessor.json",
        to_transition=policy_action_to_transition, to_output=transition_to_policy_action)

    def to_env_units(chunks: np.ndarray) -> np.ndarray:
        return postprocessor(torch.from_numpy(chunks)).numpy()

    with candidates.open() as lines:
        steps = step_modes((json.loads(line) for line in lines), lambda episode: mode_places(task, seed + episode),
                           to_env_units)
    kept.write_text("".join(json.dumps(line) + "\n" for line in steps_to_lines(steps)))
    return steps


def has_modes(gym_id: str | None) -> bool:
    """Whether the task has a second mode to classify candidates against."""
    return GYM_TASKS.get(gym_id) in MODES_FILES


def moded_task(run_dir: Path) -> str:
    """The run's task, refused unless it has a second mode to classify candidates against."""
    gym_id = run_flag(run_dir, "--env.task")
    task = GYM_TASKS.get(gym_id)
    if not has_modes(gym_id):
        readable = sorted(k for k, v in GYM_TASKS.items() if v in MODES_FILES)
        raise SystemExit(f"{run_dir}: --env.task={gym_id} has no second mode to classify against; run.py modes "
                         f"reads runs of {readable}")
    return task


def aim_modes(run_dirs: list[Path]) -> tuple[str, dict]:
    """The task and the modes summary of one run's candidates, or of the parts of one arm (consecutive seeds of
    one task and checkpoint, each with its candidates or its kept steps), episodes numbered from the first seed."""
    for flag in ("--policy.path", "--env.task") if len(run_dirs) > 1 else ():
        values = {run_flag(run_dir, flag) for run_dir in run_dirs}
        if len(values) > 1:
            raise SystemExit(f"--run: the runs have different {flag} ({', '.join(sorted(values))}); pass the parts "
                             "of one arm")
    seeds = {run_dir: int(run_flag(run_dir, "--seed")) for run_dir in run_dirs}
    first = min(seeds.values())
    steps, seen = [], set()
    for run_dir in sorted(run_dirs, key=seeds.get):
        mine = [replace(s, episode=s.episode + seeds[run_dir] - first) for s in recorded_steps(run_dir)]
        overlap = seen & {(s.episode, s.step) for s in mine}
        if overlap:
            raise SystemExit(f"--run: {run_dir} repeats seed {first + min(overlap)[0]} of another run; pass each "
                             "part once")
        seen |= {(s.episode, s.step) for s in mine}
        steps += mine
    if not steps:
        raise SystemExit(f"--run: no replanning step before env step {APPROACH_STEPS} was recorded")
    task = moded_task(run_dirs[0])
    return task, summarize(steps, DECOY_LABELS if task == "transfer_cube" else TWO_CUBE_LABELS)


def run_part(argv: list[str], out_dir: Path) -> float:
    """:func:`run_logged`, then, for a part that recorded candidates on a task with a second mode, its kept steps
    (:func:`recorded_steps`): what a committed part keeps of its candidates."""
    seconds = run_logged(argv, out_dir)
    if (out_dir / CANDIDATES_FILE).is_file() and has_modes(parts.flag_value(argv, "--env.task")):
        recorded_steps(out_dir)
    return seconds


def evaluate_in_parts(spec: EvalSpec, part_size: int, run: Callable[[list[str], Path], float] = run_part) -> None:
    """``spec`` evaluated in parts (:func:`part_specs`) and merged into ``spec.output_dir``, going on where a
    killed call stopped (:func:`lerobot_sdn.evaluation.parts.evaluate_in_parts`)."""
    specs = [(eval_command(part), part.output_dir) for part in part_specs(spec, part_size)]
    try:
        parts.evaluate_in_parts(specs, spec.output_dir, spec.condition, run)
    except parts.PartMismatchError as error:
        raise SystemExit(f"{error}; remove that part or choose another --out") from None


def main(argv: list[str] | None = None) -> None:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    sub = parser.add_subparsers(dest="command", required=True)
    train = sub.add_parser("train")
    train.add_argument("--dataset", type=Path, required=True)
    train.add_argument("--arch", choices=["smolvla", "diffusion"], required=True)
    train.add_argument("--vlm", type=Path, default=None, help="smolvla: the SmolVLM definition")
    train.add_argument("--out", type=Path, required=True)
    train.add_argument("--steps", type=int, default=TrainSpec.steps)
    train.add_argument("--batch-size", type=int, default=TrainSpec.batch_size)
    train.add_argument("--save-freq", type=int, default=TrainSpec.save_freq)
    train.add_argument("--lr", type=float, default=TrainSpec.lr)
    train.add_argument("--warmup-steps", type=int, default=TrainSpec.warmup_steps)
    train.add_argument("--amp", choices=["true", "false"], default=None,
                       help="diffusion: bfloat16 autocast (default true, the recipe's); false on a CPU without "
                            "native bfloat16 (no AMX or avx512_bf16), where autocast is about 2x slower than float32")
    train.add_argument("--init-checkpoint", type=Path, default=None,
                       help="start from this .../pretrained_model instead of random weights")
    resume = sub.add_parser("resume")
    resume.add_argument("--out", type=Path, required=True, help="a run.py train --out folder")
    carry = sub.add_parser("carry")
    carry.add_argument("--out", type=Path, required=True, help="a run.py train --out folder")
    carry.add_argument("--to", type=Path, required=True, help="the folder to commit (replaced)")
    restore = sub.add_parser("restore")
    restore.add_argument("--carried", type=Path, required=True, help="a run.py carry --to folder")
    video = sub.add_parser("video")
    video.add_argument("--dataset", type=Path, required=True, help="a dataset recorded with PNG frames")
    video.add_argument("--out", type=Path, required=True, help="the video dataset to write (must not exist)")
    evaluate = sub.add_parser("eval")
    evaluate.add_argument("--checkpoint", type=Path, required=True)
    evaluate.add_argument("--out", type=Path, required=True, help="one sub-folder per condition")
    evaluate.add_argument("--conditions", nargs="+", choices=CONDITIONS, default=list(CONDITIONS))
    evaluate.add_argument("--n-episodes", type=int, default=EvalSpec.n_episodes)
    evaluate.add_argument("--seed", type=int, default=EvalSpec.seed)
    evaluate.add_argument("--batch-size", type=int, default=EvalSpec.batch_size)
    evaluate.add_argument("--part-size", type=positive_int, default=None, metavar="EPISODES",
                          help="evaluate in parts of this many seeds under OUT/parts/ and merge them (a killed run "
                               "goes on from its last finished part when run again)")
    evaluate.add_argument("--height", type=int, default=None, help="camera height (default and only choice: the "
                                                                        "checkpoint's)")
    evaluate.add_argument("--width", type=int, default=None, help="camera width (the checkpoint's)")
    evaluate.add_argument("--policy", action="append", default=[], type=key_value, metavar="KEY=VALUE",
                          help="--policy.KEY=VALUE for every condition (n_action_steps=8, num_inference_steps=50; "
                               "default: the checkpoint's)")
    evaluate.add_argument("--env", action="append", default=[], type=key_value, metavar="KEY=VALUE",
                          help="--env.KEY=VALUE for every condition (light_shift=2, table_shift=3; default: the "
                               "env's, the training scene)")
    evaluate.add_argument("--task", default=EvalSpec.task, choices=sorted(GYM_TASKS),
                          help="the env's task (e.g. the two-cube AlohaTransferCubeDistractor-v0)")
    evaluate.add_argument("--env-type", default=EvalSpec.env_type, choices=["aloha_fast", "aloha_fast_sdn"],
                          help="aloha_fast_sdn also renders the objects' masks (--sdn masking.source=simulator)")
    evaluate.add_argument("--sdn", action="append", default=[], type=key_value, metavar="KEY=VALUE",
                          help="--policy.sdn.KEY=VALUE for the SDN conditions (default: corruption=state)")
    merge = sub.add_parser("merge")
    merge.add_argument("--parts", type=Path, nargs="+", required=True,
                       help="run.py eval's <out>/<arm> folders of one arm on consecutive seed ranges")
    merge.add_argument("--out", type=Path, required=True, help="the joined run's folder (must not exist)")
    tab = sub.add_parser("table")
    tab.add_argument("--out", type=Path, required=True)
    tab.add_argument("--reference", default=None, choices=CONDITIONS,
                     help="the arm the others are paired with (default: base when it ran, else the first arm)")
    tab.add_argument("--plot", type=Path, default=None,
                     help="also write a bar plot here (success; JerkRMS and ATV paired with the reference)")
    curve = sub.add_parser("curve")
    curve.add_argument("--log", type=Path, nargs="+", required=True,
                       help="the training run's log (<out>.log), then its resumed legs' (<out>.leg<N>.log) in order")
    curve.add_argument("--resumed-from", type=int, nargs="*", default=[],
                       help="the checkpoint step each resumed leg started from, one per log after the first")
    curve.add_argument("--csv", type=Path, required=True)
    curve.add_argument("--log-freq", type=int, required=True, help="the run's --log_freq (run_meta.json's argv)")
    curve.add_argument("--plot", type=Path, default=None)
    modes = sub.add_parser("modes", help=f"writes <out>/{' or '.join(sorted(set(MODES_FILES.values())))}")
    modes.add_argument("--run", type=Path, nargs="+", required=True,
                       help=f"an SDN run's folder (with {CANDIDATES_FILE} or {AIM_STEPS_FILE}), or the parts of one arm")
    modes.add_argument("--out", type=Path, default=None, help="where the summary goes (default: the one --run)")
    args = parser.parse_args(argv)

    if args.command == "train":
        if args.arch == "smolvla" and args.vlm is None:
            parser.error("--arch smolvla needs --vlm (scripts/closed_loop/make_smolvla_vlm.py writes one)")
        if args.arch == "smolvla" and args.amp is not None:
            parser.error("--amp sets the Diffusion Policy's bfloat16 autocast; the reduced SmolVLA trains in float32")
        arch = SmolVLAArch(args.vlm) if args.arch == "smolvla" else DiffusionArch(
            use_amp=DiffusionArch.use_amp if args.amp is None else args.amp == "true")
        spec = TrainSpec(args.dataset, args.out, arch, steps=args.steps, batch_size=args.batch_size,
                         save_freq=args.save_freq, lr=args.lr, warmup_steps=args.warmup_steps,
                         init_checkpoint=args.init_checkpoint)
        print(f"trained in {run_logged(train_command(spec), args.out):.0f} s -> {args.out}")
    elif args.command == "resume":
        try:
            argv = resume_command(args.out)
        except FileNotFoundError as missing:
            raise SystemExit(f"--out: {missing}") from None
        leg = next_leg(args.out)
        print(f"{leg[1:]} trained in {run_logged(argv, args.out, leg):.0f} s -> {args.out}")
    elif args.command == "carry":
        try:
            carried = carry_run(args.out, args.to)
        except FileNotFoundError as missing:
            raise SystemExit(f"--out: {missing}") from None
        print(f"{args.out} at step {carried['step']} -> {args.to} (commit it)")
    elif args.command == "restore":
        if not (args.carried / CARRIED_FILE).exists():
            raise SystemExit(f"--carried {args.carried}: no {CARRIED_FILE}; give a folder run.py carry wrote")
        try:
            train_dir, (name, difference) = restore_run(args.carried)
        except ValueError as refused:
            raise SystemExit(f"--carried: {refused}") from None
        print(f"{args.carried} -> {train_dir} at {(train_dir / 'checkpoints' / 'last').readlink()}; the re-recorded "
              f"dataset's statistics within {difference:.2g} of the carried run's (largest: {name}); go on with "
              f"run.py resume --out {train_dir}")
    elif args.command == "video":
        to_video(args.dataset, args.out)
        print(f"{args.dataset} -> {args.out} (camera as {VIDEO_ENCODING['vcodec']} {VIDEO_ENCODING['pix_fmt']} mp4)")
    elif args.command == "eval":
        sdn_flags = dict(args.sdn) or {"corruption": "state"}
        policy_flags = dict(args.policy)
        if args.part_size is not None and args.batch_size != 1:
            parser.error(f"--part-size: parts are joined only at batch size 1 (their latency pools per replanning "
                         f"step), got --batch-size {args.batch_size}; leave --batch-size out or --part-size out")
        height, width = checkpoint_camera(args.checkpoint)
        if (args.height or height, args.width or width) != (height, width):
            parser.error(f"--height/--width: {args.checkpoint} was trained on a {height}x{width} camera, got "
                         f"{args.height or height}x{args.width or width}; leave them out to use the checkpoint's")
        for condition in args.conditions:
            spec = EvalSpec(args.checkpoint, args.out / condition, condition=condition, task=args.task,
                            n_episodes=args.n_episodes, seed=args.seed, batch_size=args.batch_size,
                            sdn_flags=sdn_flags, env_type=args.env_type, env_flags=dict(args.env),
                            policy_flags=policy_flags, height=height, width=width)
            if args.part_size is None:
                print(f"{condition}: {run_logged(eval_command(spec), spec.output_dir):.0f} s", flush=True)
            else:
                evaluate_in_parts(spec, args.part_size)
        runs = arm_runs(args.out)
        print(report(runs, reference_run(runs, args.out, None)))
    elif args.command == "curve":
        if len(args.resumed_from) != len(args.log) - 1:
            raise SystemExit(f"--resumed-from: {len(args.resumed_from)} steps for {len(args.log) - 1} resumed legs; "
                             "give the checkpoint step each log after the first resumed from")
        legs = [(log.read_text(errors="replace"), first_step)
                for log, first_step in zip(args.log, [0, *args.resumed_from])]
        try:
            rows = resumed_training_curve(legs, args.log_freq)
        except ValueError as error:
            raise SystemExit(f"--log/--resumed-from/--log-freq: {error}") from None
        lines = [",".join(TRAIN_LOG_FIELDS)] + [",".join(str(row.get(k, "")) for k in TRAIN_LOG_FIELDS) for row in rows]
        args.csv.write_text("\n".join(lines) + "\n")
        print(f"{len(rows)} logged steps -> {args.csv}")
        if args.plot:
            plot_training_curve(rows, args.plot)
    elif args.command == "merge":
        overall = merge_run(args.parts, args.out)
        print(f"{len(args.parts)} parts, {overall['n_episodes']} episodes (seeds {overall['parts'][0]['seed']}-"
              f"{overall['parts'][0]['seed'] + overall['n_episodes'] - 1}) -> {args.out}")
    elif args.command == "modes":
        if args.out is None and len(args.run) > 1:
            parser.error("modes of several parts need --out (the arm's folder)")
        try:
            task, summary = aim_modes(args.run)
        except ValueError as error:  # a run_meta.json without a flag the modes need
            raise SystemExit(f"--run: {error}") from None
        out = args.out or args.run[0]
        out.mkdir(parents=True, exist_ok=True)
        (out / MODES_FILES[task]).write_text(json.dumps(summary, indent=2) + "\n")
        print(json.dumps(summary, indent=2))
    else:
        runs = arm_runs(args.out)
        base = reference_run(runs, args.out, args.reference)
        print(report(runs, base))
        if args.plot:
            plot_paired(runs, base, args.plot)


if __name__ == "__main__":
    sys.exit(main())
