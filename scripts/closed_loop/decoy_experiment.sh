#!/usr/bin/env bash
# The decoy experiment of docs/closed_loop_protocol.md section 7, end to end: one core until the evaluations,
# which run both arms side by side. Every stage is skipped when its result exists, so running the script again
# after a killed session goes on where it stopped: the training from its last checkpoint, each evaluation from
# its last finished part of 25 seeds. On the project's 2-core machine: recording ~40 min, conversion ~8 min,
# training ~3 h, evaluations ~45 min.
#
#   bash scripts/closed_loop/decoy_experiment.sh > outputs/closed_loop/decoy_experiment.log 2>&1
#
# The exported checkpoint (docs/closed_loop_results/dp_decoy40/checkpoint) is the evaluated policy: commit it.
set -euo pipefail
cd "$(dirname "$0")/../.."
export MUJOCO_GL=egl OMP_NUM_THREADS=1 LP_NUM_THREADS=1 HF_HUB_OFFLINE=1
PY=.venv/bin/python
RUN=scripts/closed_loop/run.py
PNG=outputs/closed_loop/datasets/tc200_decoy40_240x320
MP4=${PNG}_mp4
TRAIN=outputs/closed_loop/train/dp_decoy40
FINAL=$TRAIN/checkpoints/020000/pretrained_model
CK=docs/closed_loop_results/dp_decoy40/checkpoint
OUT=outputs/closed_loop/eval/dp_decoy40_s20000
MASK=(--env-type aloha_fast_sdn --sdn corruption=mask --sdn masking.source=simulator --sdn num_samples=8
      --sdn knn_k=4 --sdn top_m=3)
stage() { echo "$(date -u +%FT%TZ) $*"; }

if [ ! -f "$PNG/expert_recording.json" ]; then
  stage "recording $PNG"
  rm -rf "$PNG"
  $PY scripts/record_expert_dataset.py --root "$PNG" --episodes 200 --task AlohaTransferCube-v0 --height 240 \
    --width 320 --decoy-share 0.4
fi
if ! grep -q observation.images.top "$MP4/meta/stats.json" 2>/dev/null; then
  stage "converting to $MP4"
  rm -rf "$MP4"
  $PY $RUN video --dataset "$PNG" --out "$MP4"
fi
if [ ! -d "$TRAIN/checkpoints/last" ]; then
  stage "training $TRAIN from scratch"
  rm -rf "$TRAIN"
  $PY $RUN train --arch diffusion --dataset "$MP4" --out "$TRAIN" --steps 20000 --batch-size 16 --lr 1e-4 \
    --warmup-steps 500 --save-freq 2500
elif [ ! -f "$FINAL/model.safetensors" ]; then
  stage "resuming $TRAIN from $(readlink "$TRAIN/checkpoints/last")"
  $PY $RUN resume --out "$TRAIN"
fi
if [ ! -f "$CK/export.json" ]; then
  stage "exporting $FINAL to $CK"
  $PY scripts/closed_loop/export_checkpoint.py "$FINAL" "$CK"
fi
stage "evaluating base and sdn_full on seeds 20000-20099 into $OUT"
# The two arms run side by side, one core each, as every paired comparison of the project did. A failed sdn_full
# still waits for base, so that running the script again never starts a second process on a part base is writing.
$PY $RUN eval --checkpoint "$CK" --out "$OUT" --seed 20000 --n-episodes 100 --part-size 25 --conditions base &
BASE_PID=$!
SDN_STATUS=0
$PY $RUN eval --checkpoint "$CK" --out "$OUT" --seed 20000 --n-episodes 100 --part-size 25 --conditions sdn_full \
  "${MASK[@]}" --sdn record_candidates=true || SDN_STATUS=$?
wait "$BASE_PID"
[ "$SDN_STATUS" -eq 0 ] || exit "$SDN_STATUS"
if [ ! -f "$OUT/sdn_full/decoy_modes.json" ]; then
  stage "candidate modes"
  $PY $RUN modes --run "$OUT/sdn_full"
fi
stage "done"
