"""The closed-loop experiment's lerobot commands, in one place: train a policy from scratch on scripted-expert
demos with ``lerobot-train`` (a reduced SmolVLA, or Diffusion Policy), evaluate it with ``lerobot-eval`` on
``aloha_fast``, with and without SDN. ``scripts/closed_loop/run.py`` runs them; the smoke test runs them at toy
sizes.
"""

from __future__ import annotations

import json
import sys
from dataclasses import dataclass, field, replace
from pathlib import Path
from typing import ClassVar

METHOD_CONDITIONS = ("best_of_n_random", "density", "masked_input")
"""Arms that run another ``sdn.method`` than SDN's: the random best-of-N baseline (N candidates, one drawn
uniformly: SDN's cost and spread of chunks without its criterion) and the controls of
docs/closed_loop_protocol_grounding.md (the densest candidate; the policy's own sample from the negative)."""

CONDITIONS = ("base", "sdn_full", "sdn_grounding", "sdn_smoothness", *METHOD_CONDITIONS)
"""Evaluation arms: the trained policy alone, SDN with each of its stage settings, and the other methods."""


def console_script(name: str) -> str:
    """Path of a console script (``lerobot-train``, ``lerobot-eval``) of the running interpreter's env."""
    return str(Path(sys.prefix) / "bin" / name)


@dataclass
class SmolVLAArch:
    """A reduced SmolVLA trained from scratch (random VLM, every weight trained)."""

    policy_type: ClassVar[str] = "smolvla"

    vlm_dir: Path
    """SmolVLM definition (``scripts/closed_loop/make_smolvla_vlm.py``): sizes, tokenizer, processor."""

    num_vlm_layers: int = 4
    """VLM layers kept (= the SmolVLM text depth: all of them)."""

    chunk_size: int = 50
    """Actions predicted per chunk."""

    n_action_steps: int = 25
    """Actions executed per chunk (replanning every this many steps)."""

    num_steps: int = 10
    """Flow-matching Euler steps at inference."""

    @property
    def image_size(self) -> int:
        """Square side SmolVLA pads the camera to: the SmolVLM definition's vision ``image_size``, which its
        position embeddings are made for."""
        return json.loads((Path(self.vlm_dir) / "config.json").read_text())["vision_config"]["image_size"]

    def flags(self, steps: int, lr: float, warmup_steps: int) -> list[str]:
        """``--policy.*`` flags of lerobot-train for a new policy of this architecture."""
        return [
            f"--policy.vlm_model_name={Path(self.vlm_dir).resolve()}",
            "--policy.load_vlm_weights=false",
            "--policy.freeze_vision_encoder=false",  # the VLM is random: train all of it
            "--policy.train_expert_only=false",
            f"--policy.num_vlm_layers={self.num_vlm_layers}",
            f"--policy.resize_imgs_with_padding=[{self.image_size},{self.image_size}]",
            f"--policy.chunk_size={self.chunk_size}",
            f"--policy.n_action_steps={self.n_action_steps}",
            f"--policy.num_steps={self.num_steps}",
            f"--policy.optimizer_lr={lr}",
            f"--policy.scheduler_warmup_steps={warmup_steps}",
            f"--policy.scheduler_decay_steps={steps}",
            f"--policy.scheduler_decay_lr={lr / 10}",
        ]


@dataclass
class DiffusionArch:
    """lerobot's Diffusion Policy from scratch: a ResNet-18 (GroupNorm, random init) on a centre crop of the
    camera, spatial-softmax keypoints, and a 1-D conditional UNet over the action horizon."""

    policy_type: ClassVar[str] = "diffusion"

    crop_shape: tuple[int, int] | None = (128, 160)
    """Centre crop of the camera image (at training and evaluation alike: no random crop), ``None`` for the
    whole image. The default is the table around the cube's spawn region of a 240x320 camera."""

    n_obs_steps: int = 1
    """Observed frames per chunk."""

    horizon: int = 64
    """Predicted actions per chunk (from the oldest observed frame)."""

    n_action_steps: int = 32
    """Actions executed per chunk."""

    down_dims: tuple[int, ...] = (64, 128, 256)
    """UNet widths per resolution."""

    noise_scheduler_type: str = "DDIM"
    """Scheduler at inference (training is the same for DDPM and DDIM)."""

    num_inference_steps: int = 10
    """Denoising steps at inference."""

    use_amp: bool = True
    """Train with bfloat16 autocast (lerobot-train's ``use_amp``): ~1.7x faster than float32 on a CPU with AMX,
    ~2x slower on one without native bfloat16 (no AMX or avx512_bf16), which then trains with ``False``."""

    def flags(self, steps: int, lr: float, warmup_steps: int) -> list[str]:
        """``--policy.*`` flags of lerobot-train for a new policy of this architecture (lerobot's cosine
        schedule decays over all ``steps``)."""
        crop = "null" if self.crop_shape is None else f"[{self.crop_shape[0]},{self.crop_shape[1]}]"
        return [
            "--policy.vision_backbone=resnet18",
            "--policy.pretrained_backbone_weights=null",  # nothing can be downloaded
            "--policy.use_group_norm=true",
            f"--policy.crop_shape={crop}",
            "--policy.crop_is_random=false",
            f"--policy.n_obs_steps={self.n_obs_steps}",
            f"--policy.horizon={self.horizon}",
            f"--policy.n_action_steps={self.n_action_steps}",
            f"--policy.drop_n_last_frames={self.horizon - self.n_action_steps - self.n_obs_steps + 1}",
            f"--policy.down_dims=[{','.join(str(d) for d in self.down_dims)}]",
            f"--policy.noise_scheduler_type={self.noise_scheduler_type}",
            f"--policy.num_inference_steps={self.num_inference_steps}",
            f"--policy.use_amp={str(self.use_amp).lower()}",
            f"--policy.optimizer_lr={lr}",
            f"--policy.scheduler_warmup_steps={warmup_steps}",
        ]


@dataclass
class TrainSpec:
    """One lerobot-train run on a local dataset."""

    dataset_root: Path
    """Local LeRobotDataset (``scripts/record_expert_dataset.py``)."""

    output_dir: Path
    """lerobot-train output folder (must not exist); checkpoints under ``checkpoints/<step>``."""

    arch: SmolVLAArch | DiffusionArch
    """The policy and its size."""

    steps: int = 6000
    """Gradient steps."""

    batch_size: int = 8
    """Frames per step."""

    lr: float = 3e-4
    """Peak learning rate (cosine decay to the end of training, after ``warmup_steps``)."""

    warmup_steps: int = 200
    """Linear warm-up steps."""

    save_freq: int = 1000
    """Checkpoint every this many steps (and at the end)."""

    dataset_repo_id: str = "local/aloha_scripted"
    """The dataset's repo id (a name only; nothing is fetched or pushed)."""

    init_checkpoint: Path | None = None
    """Start from this checkpoint's weights (``lerobot-train --policy.path``; fresh optimizer, schedule and
    normalisation statistics of ``dataset_root``) instead of random ones."""

    num_workers: int = 1
    """Data-loader processes (decoding the PNG frames takes most of one)."""


def train_command(spec: TrainSpec) -> list[str]:
    """``lerobot-train`` argv for ``spec``."""
    policy = (f"--policy.type={spec.arch.policy_type}" if spec.init_checkpoint is None
              else f"--policy.path={spec.init_checkpoint}")
    return [
        console_script("lerobot-train"),
        f"--dataset.repo_id={spec.dataset_repo_id}",
        f"--dataset.root={spec.dataset_root}",
        policy,
        *spec.arch.flags(spec.steps, spec.lr, spec.warmup_steps),
        "--policy.device=cpu",
        "--policy.push_to_hub=false",
        f"--batch_size={spec.batch_size}",
        f"--steps={spec.steps}",
        f"--save_freq={spec.save_freq}",
        f"--log_freq={max(1, min(100, spec.steps // 10))}",
        f"--num_workers={spec.num_workers}",
        "--wandb.enable=false",
        f"--output_dir={spec.output_dir}",
    ]


def resume_command(output_dir: Path) -> list[str]:
    """``lerobot-train`` argv that resumes the run in ``output_dir`` from its last checkpoint (weights, optimizer,
    schedule and data order restored) up to the run's own ``--steps``."""
    config = Path(output_dir) / "checkpoints" / "last" / "pretrained_model" / "train_config.json"
    if not config.exists():
        raise FileNotFoundError(f"{config}: no checkpoint to resume from; start the run with run.py train")
    return [console_script("lerobot-train"), f"--config_path={config}", "--resume=true"]


VIDEO_ENCODING = {"vcodec": "h264", "pix_fmt": "yuv444p", "crf": "10"}
"""The camera's encoding when a recorded PNG dataset becomes a video one. From PNG frames lerobot 0.6.1 loads the
image of every step of the 64-action horizon for each sample (345 ms a sample here), from mp4 27 ms; h264
yuv444p at crf 10 keeps the ~6-pixel cube within ~2/255 of the PNG frames, where lerobot's default AV1 yuv420
crf 30 smears it by 11-20/255."""


def video_command(png_root: Path, video_root: Path, repo_id: str = "local/aloha_scripted",
                  num_workers: int = 1) -> list[str]:
    """``lerobot-edit-dataset`` argv that writes ``png_root``'s episodes to ``video_root`` with the camera as mp4."""
    return [
        console_script("lerobot-edit-dataset"),
        f"--repo_id={repo_id}",
        f"--root={png_root}",
        f"--new_repo_id={repo_id}_mp4",
        f"--new_root={video_root}",
        "--operation.type=convert_image_to_video",
        f"--operation.num_workers={num_workers}",
        *(f"--operation.rgb_encoder.{key}={value}" for key, value in VIDEO_ENCODING.items()),
    ]


def with_dropped_stats(converted: dict, source: dict) -> dict:
    """``converted``'s ``meta/stats.json`` with the entries it lacks taken from the PNG dataset's (``source``).

    lerobot 0.6.1's image-to-video conversion writes the stats without the camera's entry, and lerobot-train then
    fails with a KeyError; the frames are the same, so the PNG dataset's statistics stand for them."""
    return {**converted, **{key: value for key, value in source.items() if key not in converted}}


@dataclass
class EvalSpec:
    """One lerobot-eval run of a checkpoint on the fast ALOHA env."""

    checkpoint: Path
    """``.../checkpoints/<step>/pretrained_model``."""

    output_dir: Path
    """lerobot-eval output folder (``eval_info.json``)."""

    condition: str = "base"
    """One of ``CONDITIONS``."""

    task: str = "AlohaTransferCube-v0"
    """gym-aloha task."""

    env_type: str = "aloha_fast"
    """``aloha_fast``, or ``aloha_fast_sdn`` for simulator object masks (``masking.source=simulator``)."""

    height: int = 120
    """Camera height: the checkpoint's (``checkpoint_camera``)."""

    width: int = 160
    """Camera width: the checkpoint's (``checkpoint_camera``)."""

    n_episodes: int = 50
    """Episodes; their seeds are ``seed .. seed + n_episodes - 1``."""

    seed: int = 1000
    """First episode seed (lerobot-eval's ``--seed``; 1000 is its default)."""

    batch_size: int = 1
    """Parallel envs."""

    episode_length: int = 400
    """Control steps per episode (lerobot's aloha default)."""

    policy_flags: dict[str, str] = field(default_factory=dict)
    """``--policy.<key>=<value>`` flags of every condition (``n_action_steps``, ``num_inference_steps``); the
    checkpoint's own values otherwise."""

    sdn_flags: dict[str, str] = field(default_factory=lambda: {"corruption": "state"})
    """``--policy.sdn.<key>=<value>`` flags of the SDN conditions (ignored for ``base``)."""

    env_flags: dict[str, str] = field(default_factory=dict)
    """``--env.<key>=<value>`` flags of every condition (``light_shift``, ``table_shift``); the env's defaults
    otherwise."""


CAMERA_KEY = "observation.images.top"


def checkpoint_camera(checkpoint: Path) -> tuple[int, int]:
    """``(height, width)`` of the camera a checkpoint was trained on (its ``config.json`` input features): the
    evaluation renders exactly this one (lerobot-eval refuses another for Diffusion Policy, see
    :mod:`lerobot_sdn.evaluation.run_inputs`)."""
    features = json.loads((Path(checkpoint) / "config.json").read_text())["input_features"]
    if CAMERA_KEY not in features:
        raise ValueError(f"{checkpoint}/config.json: no {CAMERA_KEY} input; the closed-loop runs use that camera")
    _, height, width = features[CAMERA_KEY]["shape"]
    return height, width


def eval_command(spec: EvalSpec) -> list[str]:
    """``lerobot-eval`` argv for ``spec``."""
    if spec.condition not in CONDITIONS:
        raise ValueError(f"condition must be one of {CONDITIONS}, got {spec.condition!r}")
    argv = [
        console_script("lerobot-eval"),
        f"--policy.path={spec.checkpoint}",
        "--policy.device=cpu",
        f"--env.type={spec.env_type}",
        f"--env.task={spec.task}",
        f"--env.observation_height={spec.height}",
        f"--env.observation_width={spec.width}",
        f"--env.visualization_height={spec.height}",  # cheap video frames
        f"--env.visualization_width={spec.width}",
        f"--env.episode_length={spec.episode_length}",
        f"--eval.n_episodes={spec.n_episodes}",
        f"--eval.batch_size={spec.batch_size}",
        f"--seed={spec.seed}",
        f"--output_dir={spec.output_dir}",
    ]
    argv += [f"--env.{key}={value}" for key, value in spec.env_flags.items()]
    argv += [f"--policy.{key}={value}" for key, value in spec.policy_flags.items()]
    if spec.condition in METHOD_CONDITIONS:
        argv += ["--policy.sdn.enable=true", f"--policy.sdn.method={spec.condition}"]
    elif spec.condition != "base":
        argv += ["--policy.sdn.enable=true", f"--policy.sdn.stages={spec.condition.removeprefix('sdn_')}"]
    if spec.condition != "base":
        argv += [f"--policy.sdn.{key}={value}" for key, value in spec.sdn_flags.items()]
    return argv


def part_specs(spec: EvalSpec, part_size: int) -> list[EvalSpec]:
    """``spec`` as consecutive seed ranges of ``part_size`` episodes (the last one may be shorter), each evaluated
    into ``<parent>/parts/<name>_s<first seed>`` beside ``spec.output_dir``; ``run.py merge`` joins them."""
    if part_size < 1:
        raise ValueError(f"part size must be at least 1 episode, got {part_size}")
    parts_dir = spec.output_dir.parent / "parts"
    end = spec.seed + spec.n_episodes
    return [replace(spec, seed=seed, n_episodes=min(part_size, end - seed),
                    output_dir=parts_dir / f"{spec.output_dir.name}_s{seed}")
            for seed in range(spec.seed, end, part_size)]


TRAIN_LOG_FIELDS = ("step", "loss", "lr", "updt_s", "data_s")
"""The columns of :func:`training_curve`."""

_SUFFIXES = {"": 1, "K": 1e3, "M": 1e6}


def _big_number(text: str) -> float:
    """lerobot's ``format_big_number``, read back: ``"2K"`` is 1500 to 2499, returned as 2000."""
    suffix = text[-1] if text[-1] in "KM" else ""
    return float(text.removesuffix(suffix)) * _SUFFIXES[suffix]


def training_curve(log: str, log_freq: int, first_step: int = 0) -> list[dict[str, float]]:
    """lerobot-train's logged steps (``step:100 smpl:2K ... loss:1.057 ... lr:1.0e-05 updt_s:0.979 ...``, one line
    every ``log_freq`` steps after ``first_step``: 0, or the checkpoint a resumed leg started from) as rows of
    :data:`TRAIN_LOG_FIELDS`, in log order.

    lerobot rounds step counts of 1000 and more to thousands (``step:2K``), so a row's step is its place in the
    log times ``log_freq`` after ``first_step``, checked against the rounded value lerobot printed.
    """
    rows = []
    for line in log.replace("\r", "\n").splitlines():
        if "step:" not in line or "loss:" not in line:
            continue
        values = dict(item.split(":", 1) for item in line[line.index("step:"):].split() if ":" in item)
        printed = _big_number(values["step"])
        step = first_step + (len(rows) + 1) * log_freq
        if abs(step - printed) > (500 if printed >= 1000 else 0):
            raise ValueError(f"training_curve: the {len(rows) + 1}th logged step is {values['step']}, not {step}; "
                             f"is log_freq {log_freq}, and did the log start at step {first_step}?")
        rows.append({"step": float(step),
                     **{key: float(values[key]) for key in TRAIN_LOG_FIELDS[1:] if key in values}})
    return rows


def resumed_training_curve(legs: list[tuple[str, int]], log_freq: int) -> list[dict[str, float]]:
    """The curve of a run trained in legs ``(log, first step)``, each resumed from a checkpoint of the one before:
    a leg's rows after the step its successor resumed from are left out (that work was lost with the leg)."""
    starts = [first_step for _, first_step in legs]
    if starts[0] != 0 or starts != sorted(starts):
        raise ValueError(f"resumed_training_curve: first steps {starts}; the first leg starts at 0 and each "
                         "later one where the one before saved its last checkpoint")
    ends = starts[1:] + [float("inf")]
    return [row for (log, first_step), end in zip(legs, ends)
            for row in training_curve(log, log_freq, first_step) if row["step"] <= end]
