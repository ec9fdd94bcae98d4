#!/usr/bin/env bash
# Issue #24's instruction-following VLA (docs/closed_loop.md, section 9), step by step; every step goes on from
# where a killed one stopped (the recording and conversion are redone, the training resumes from its last
# checkpoint, evaluations from their last finished part of 25 seeds):
#   instruction_experiment.sh record                 400 scripted demos on AlohaTransferCubeInstruction-v0 (each
#                                                    seed names its cube), the zoomed 128x160 camera, then mp4
#   instruction_experiment.sh train ATTEMPT          one training attempt of the reduced SmolVLA (below)
#   instruction_experiment.sh tune ATTEMPT STEP      base on the tuning seeds 5000-5049 at checkpoint STEP (6 digits)
#   instruction_experiment.sh export ATTEMPT STEP    the chosen checkpoint to docs/ (protocol section 3; commit it)
#   instruction_experiment.sh eval ARM [ARM ...]     base | sdn_text | sdn_mask | sdn_mask_text | sdn_smoothness on
#                                                    seeds 80000-80199 (docs/closed_loop_protocol_instruction.md)
#   instruction_experiment.sh modes                  the named cube's share among candidates and picks, per SDN arm
# One process per core. Every evaluation passes the recording's camera (CAMERA): a checkpoint evaluated on
# another camera sees other images.
set -euo pipefail
cd "$(dirname "$0")/../.."
source scripts/closed_loop/arms.sh
CK=docs/closed_loop_results/smolvla_instruction/checkpoint  # the protocol's choice (its section 8)
PY=.venv/bin/python
RUN=scripts/closed_loop/run.py
TASK=AlohaTransferCubeInstruction-v0
ZOOM=1.875  # the centre 128x160 of the 240x320 camera, the Diffusion Policy's crop (docs/closed_loop.md, section 1)
PNG=outputs/closed_loop/datasets/instruction400_zoom128x160
MP4=${PNG}_mp4
CAMERA="--env camera_zoom=$ZOOM"
E=outputs/closed_loop/eval/instruction_s80000
R=docs/closed_loop_results/smolvla_instruction_s80000  # committed: <arm>_parts/ as they end, <arm>/ once merged
SDN8="--sdn num_samples=8 --sdn knn_k=4 --sdn top_m=3 --sdn record_candidates=true"
SIM="--env-type aloha_fast_sdn --sdn masking.source=simulator"
stage() { echo "$(date -u +%FT%TZ) $*"; }

# The attempts, each one lever more than the one before (what each gave: docs/closed_loop.md, section 9).
#   zoom160: the cube at the Diffusion Policy's resolution (zoomed camera), padded to 160x160, 8-pixel patches
#            (20x20 patches, 100 image tokens after SmolVLM's pixel shuffle), VLM 256 wide x 4 layers
attempt_vlm() {
  case $1 in
    zoom160) echo "--image-size 160 --patch-size 8 --vision-hidden 128 --vision-layers 2 --text-hidden 256 --text-layers 4";;
    *) echo "unknown attempt $1: zoom160" >&2; exit 2;;
  esac
}
attempt_train() {
  case $1 in
    zoom160) echo "--steps 20000 --batch-size 8 --lr 3e-4 --warmup-steps 500 --save-freq 1000";;
  esac
}

step=${1:?record, train or tune}; shift
case $step in
  record)
    if [ ! -f "$PNG/expert_recording.json" ]; then
      stage "recording $PNG"
      rm -rf "$PNG"
      $PY scripts/record_expert_dataset.py --root "$PNG" --episodes 400 --height 128 --width 160 \
        --camera-zoom $ZOOM --task $TASK  # the env's instruction, "transfer the {cube} cube" per seed
    fi
    if ! grep -q observation.images.top "$MP4/meta/stats.json" 2>/dev/null; then
      stage "converting to $MP4"
      rm -rf "$MP4"
      $PY $RUN video --dataset "$PNG" --out "$MP4"
    fi
    stage "recorded: $MP4";;
  train)
    attempt=${1:?ATTEMPT}
    attempt_vlm "$attempt" > /dev/null  # an unknown attempt ends here, not with a default model
    vlm=outputs/closed_loop/vlm_$attempt
    train=outputs/closed_loop/train/smolvla_instruction_$attempt
    # shellcheck disable=SC2046  # the attempt's flags are words
    [ -f "$vlm/config.json" ] || $PY scripts/closed_loop/make_smolvla_vlm.py --out "$vlm" \
      --instruction "transfer the red cube" --instruction "transfer the blue cube" $(attempt_vlm "$attempt")
    carried=docs/closed_loop_results/smolvla_instruction_$attempt/carried  # a session's end: run.py carry, commit
    if [ ! -d "$train/checkpoints/last" ] && [ -f "$carried/carried.json" ]; then
      stage "restoring $train from $carried"
      $PY $RUN restore --carried "$carried"
    fi
    if [ ! -d "$train/checkpoints/last" ]; then
      stage "training $train from scratch"
      rm -rf "$train"
      # shellcheck disable=SC2046
      $PY $RUN train --arch smolvla --vlm "$vlm" --dataset "$MP4" --out "$train" $(attempt_train "$attempt")
    else
      stage "resuming $train from $(readlink "$train/checkpoints/last")"
      $PY $RUN resume --out "$train"
    fi
    stage "trained: $train";;
  tune)
    attempt=${1:?ATTEMPT}; at=${2:?checkpoint STEP, e.g. 020000}
    checkpoint=outputs/closed_loop/train/smolvla_instruction_$attempt/checkpoints/$at/pretrained_model
    # shellcheck disable=SC2086  # the camera's flags are words
    $PY $RUN eval --checkpoint "$checkpoint" --out "outputs/closed_loop/eval/instruction_tune/${attempt}_$at" \
      --conditions base --task $TASK --n-episodes 50 --seed 5000 --part-size 25 $CAMERA;;
  export)
    attempt=${1:?ATTEMPT}; at=${2:?checkpoint STEP}
    $PY scripts/closed_loop/export_checkpoint.py \
      "outputs/closed_loop/train/smolvla_instruction_$attempt/checkpoints/$at/pretrained_model" "$CK";;
  eval)
    for arm in "$@"; do
      case $arm in
        base) flags="--conditions base";;
        sdn_text) flags="--conditions sdn_full --sdn corruption=text $SDN8";;
        sdn_mask) flags="--conditions sdn_full --sdn corruption=mask $SIM $SDN8";;
        sdn_mask_text) flags="--conditions sdn_full --sdn corruption=mask+text $SIM $SDN8";;
        sdn_smoothness) flags="--conditions sdn_smoothness --sdn num_samples=8 --sdn record_candidates=true";;
        *) echo "unknown arm $arm (see docs/closed_loop_protocol_instruction.md, section 2)"; exit 2;;
      esac
      # shellcheck disable=SC2086  # the flags are words
      run_kept_arm $R $arm $E/$arm 80000 200 $flags --task $TASK $CAMERA || exit $?
    done;;
  modes)
    for arm in sdn_text sdn_mask sdn_mask_text sdn_smoothness; do
      $PY $RUN modes --run "$E/$arm/parts"/*/ --out "$R/$arm" > /dev/null && echo "modes of $arm: $R/$arm"
    done;;
  *) echo "unknown step $step: record, train, tune, export, eval or modes"; exit 2;;
esac
