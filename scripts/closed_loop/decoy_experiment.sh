#!/usr/bin/env bash
# The decoy experiment of docs/closed_loop_protocol.md section 7, end to end: the decoy policy (train_policy.sh:
# recording, conversion, training, export on one core), then both arms side by side. Every stage is skipped when
# its result exists, so running the script again after a killed session goes on where it stopped: the training
# from its last checkpoint, each evaluation from its last finished part of 25 seeds. Evaluations ~45 min.
#
#   bash scripts/closed_loop/decoy_experiment.sh > outputs/closed_loop/decoy_experiment.log 2>&1
#
# The exported checkpoint (docs/closed_loop_results/dp_decoy40/checkpoint) is the evaluated policy: commit it.
set -euo pipefail
cd "$(dirname "$0")/../.."
export MUJOCO_GL=egl OMP_NUM_THREADS=1 LP_NUM_THREADS=1 HF_HUB_OFFLINE=1
PY=.venv/bin/python
RUN=scripts/closed_loop/run.py
CK=docs/closed_loop_results/dp_decoy40/checkpoint
OUT=outputs/closed_loop/eval/dp_decoy40_s20000
MASK=(--env-type aloha_fast_sdn --sdn corruption=mask --sdn masking.source=simulator --sdn num_samples=8
      --sdn knn_k=4 --sdn top_m=3)
stage() { echo "$(date -u +%FT%TZ) $*"; }

scripts/closed_loop/train_policy.sh tc200_decoy40 dp_decoy40 --task AlohaTransferCube-v0 --decoy-share 0.4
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
