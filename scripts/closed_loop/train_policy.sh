#!/usr/bin/env bash
# A Diffusion Policy trained here with dp_tc200's recipe, end to end on one core: 200 scripted demos recorded at
# 240x320 (PNG), converted to mp4, 20000 training steps, exported. Every stage is skipped when its result exists,
# so running it again after a killed session goes on where it stopped (the training from its last checkpoint).
# On the project's 2-core machine: recording ~40-65 min, conversion ~8-13 min, training ~3 h of one core with AMX,
# ~12 h without native bfloat16 (AMP=false, below). Checkpoints every 1000 steps.
#
#   scripts/closed_loop/train_policy.sh DATASET POLICY [record_expert_dataset.py flags ...]
#
# AMP=false trains without bfloat16 autocast, on a CPU without native bfloat16 (no amx_bf16 or avx512_bf16 in
# /proc/cpuinfo), where autocast is about 2x slower than float32; a resumed run keeps the setting it started with,
# and a carried one (below) is restored only under the AMP it was trained with. FROM_SCRATCH=true trains from
# scratch even where a carried run exists.
#
# writes outputs/closed_loop/datasets/DATASET_240x320[_mp4], outputs/closed_loop/train/POLICY (loss curve:
# run.py curve) and the evaluated export docs/closed_loop_results/POLICY/checkpoint (commit it). The recording
# flags name the task and the demos' mix, e.g. `--task AlohaTransferCube-v0 --decoy-share 0.4` (dp_decoy40).
#
# A session ends before the training does, and outputs/ may be gone on the next machine: before a session ends,
# `run.py carry --out outputs/closed_loop/train/POLICY --to docs/closed_loop_results/POLICY/carried` and commit
# that folder; this script restores it (after re-recording the dataset from the same seeds) and goes on.
# CARRIED=FOLDER restores from another folder: a carry of this size (~180 MB) must not replace a committed one
# in the same submission (its removal and its replacement together pass a submission's 256 MiB of diffs), so a
# later carry goes to a new folder, the old one removed in a submission of its own.
set -euo pipefail
cd "$(dirname "$0")/../.."
export MUJOCO_GL=egl OMP_NUM_THREADS=1 LP_NUM_THREADS=1 HF_HUB_OFFLINE=1
dataset=${1:?DATASET name}; policy=${2:?POLICY name}; shift 2
PY=.venv/bin/python
RUN=scripts/closed_loop/run.py
PNG=outputs/closed_loop/datasets/${dataset}_240x320
MP4=${PNG}_mp4
TRAIN=outputs/closed_loop/train/$policy
FINAL=$TRAIN/checkpoints/020000/pretrained_model
CK=docs/closed_loop_results/$policy/checkpoint
CARRIED=${CARRIED:-docs/closed_loop_results/$policy/carried}
stage() { echo "$(date -u +%FT%TZ) $*"; }

if [ ! -f "$PNG/expert_recording.json" ]; then
  stage "recording $PNG"
  rm -rf "$PNG"
  $PY scripts/record_expert_dataset.py --root "$PNG" --episodes 200 --height 240 --width 320 "$@"
fi
if ! grep -q observation.images.top "$MP4/meta/stats.json" 2>/dev/null; then
  stage "converting to $MP4"
  rm -rf "$MP4"
  $PY $RUN video --dataset "$PNG" --out "$MP4"
fi
if [ ! -d "$TRAIN/checkpoints/last" ] && [ -f "$CARRIED/carried.json" ] && [ ! -f "$CK/export.json" ]; then
  # A carried run goes on with the precision it started with: going on from it under another AMP would mix two
  # recipes in one run, and starting afresh would throw its steps away, so either is asked for, never assumed.
  carried_amp=$($PY -c 'import json, sys; print(str(json.load(open(sys.argv[1]))["policy"]["use_amp"]).lower())' \
    "$CARRIED/checkpoint/pretrained_model/train_config.json")
  if [ "${FROM_SCRATCH:-false}" = true ]; then
    stage "not restoring $CARRIED (FROM_SCRATCH=true): training from scratch"
  elif [ "$carried_amp" != "${AMP:-true}" ]; then
    echo "error: AMP: $CARRIED was trained with AMP=$carried_amp, got AMP=${AMP:-true} (unset means true); set" \
      "AMP=$carried_amp to go on from it, or FROM_SCRATCH=true to train from scratch with AMP=${AMP:-true}" >&2
    exit 2
  else
    stage "restoring $TRAIN from $CARRIED"
    $PY $RUN restore --carried "$CARRIED"
  fi
fi
if [ ! -d "$TRAIN/checkpoints/last" ]; then
  stage "training $TRAIN from scratch"
  rm -rf "$TRAIN"
  $PY $RUN train --arch diffusion --dataset "$MP4" --out "$TRAIN" --steps 20000 --batch-size 16 --lr 1e-4 \
    --warmup-steps 500 --save-freq 1000 ${AMP:+--amp "$AMP"}  # a checkpoint within every hour of a slow CPU
elif [ ! -f "$FINAL/model.safetensors" ]; then
  stage "resuming $TRAIN from $(readlink "$TRAIN/checkpoints/last")"
  $PY $RUN resume --out "$TRAIN"
fi
if [ ! -f "$CK/export.json" ]; then
  stage "exporting $FINAL to $CK"
  $PY scripts/closed_loop/export_checkpoint.py "$FINAL" "$CK"
fi
stage "trained: $CK"
