#!/usr/bin/env bash
# Issue #23's contaminated-demonstrations experiment (docs/closed_loop_protocol_contaminated.md), step by step; every
# step goes on from where a killed one stopped (training from its last checkpoint, evaluations from their last
# finished part of 25 seeds):
#   contaminated_experiment.sh train              recording, conversion, training, export (one core, ~4 h)
#   contaminated_experiment.sh gauge              base at 10 and 50 DDIM steps on the tuning seeds 5000-5049
#                                                 (committed as dp_tcd200_wrong30/tune/gauge_ddim{10,50}[_parts])
#   contaminated_experiment.sh eval ARM [ARM ...] base | sdn_full | sdn_grounding | sdn_smoothness | masked_input
#   contaminated_experiment.sh modes              cube_modes.json of the three SDN arms
# One evaluating process per core.
set -u
cd "$(dirname "$0")/../.."
source scripts/closed_loop/arms.sh
CK=docs/closed_loop_results/dp_tcd200_wrong30/checkpoint
TASK="--task AlohaTransferCubeDistractor-v0"
E=outputs/closed_loop/eval/contaminated
R=docs/closed_loop_results/dp_tcd200_wrong30_s70000  # committed: <arm>_parts/ as they end, <arm>/ once merged
REC="--sdn record_candidates=true"
step=${1:?train, gauge, eval or modes}; shift
case $step in
  train)
    scripts/closed_loop/train_policy.sh tcd200_wrong30 dp_tcd200_wrong30 --task AlohaTransferCubeDistractor-v0 \
      --distractor-share 0.3;;
  gauge)
    for steps in 10 50; do
      # shellcheck disable=SC2086  # the flags are words
      run_kept_arm docs/closed_loop_results/dp_tcd200_wrong30/tune gauge_ddim$steps \
        outputs/closed_loop/eval/contaminated_gauge_ddim$steps 5000 50 --conditions base $TASK \
        --policy num_inference_steps=$steps
    done;;
  eval)
    for arm in "$@"; do
      n=200
      case $arm in
        base) flags="--conditions base";;
        sdn_full|sdn_grounding) flags="--conditions $arm $MASK $REC";;
        sdn_smoothness) flags="--conditions sdn_smoothness --sdn num_samples=8 $REC";;
        masked_input) n=100 flags=$MASKED_INPUT;;
        *) echo "unknown arm $arm (see docs/closed_loop_protocol_contaminated.md, section 5)"; exit 2;;
      esac
      # shellcheck disable=SC2086  # the flags are words
      run_kept_arm $R $arm $E/$arm 70000 $n $flags $TASK
    done;;
  modes)
    for arm in sdn_full sdn_grounding sdn_smoothness; do
      # from the parts' aim steps (run.py eval keeps them per part; committed parts bring theirs)
      .venv/bin/python scripts/closed_loop/run.py modes --run "$E/$arm/parts"/*/ --out "$R/$arm" > /dev/null &&
        echo "modes of $arm: $R/$arm/cube_modes.json"
    done;;
  *) echo "unknown step $step: train, gauge, eval or modes"; exit 2;;
esac
