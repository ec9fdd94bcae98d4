#!/usr/bin/env bash
# Issue #23's pre-registered arms (docs/closed_loop_protocol_grounding.md, section 3), one after another, each as
# run.py eval parts of 25 seeds under outputs/closed_loop/eval/grounding/<arm>/ (run it again to go on from the
# last finished part; parts committed under docs/closed_loop_results/dp_tc200_s4xxxx/<arm>_parts/ are copied back
# first, so a new machine goes on from them too). A finished arm's merged eval_info.json and run_meta.json are
# copied to docs/closed_loop_results/dp_tc200_s4xxxx/<arm>/. Usage: grounding_experiment.sh ARM [ARM ...], one such process per core, e.g.
#   nohup nice scripts/closed_loop/grounding_experiment.sh sdn_grounding base density > core1.log 2>&1 &
#   nohup nice scripts/closed_loop/grounding_experiment.sh sdn_grounding_sham sdn_grounding_state masked_input > core2.log 2>&1 &
set -u
cd "$(dirname "$0")/../.."
source scripts/closed_loop/arms.sh
G=outputs/closed_loop/eval/grounding
for arm in "$@"; do
  case $arm in
    sdn_full_ddim50) seed=40000 n=300 flags="--conditions sdn_full $MASK --policy num_inference_steps=50";;
    sdn_smoothness_ddim50) seed=40000 n=300 flags="--conditions sdn_smoothness --sdn num_samples=8 --policy num_inference_steps=50";;
    sdn_grounding_ddim50) seed=40000 n=100 flags="--conditions sdn_grounding $MASK --policy num_inference_steps=50";;
    base) seed=41000 n=200 flags="--conditions base";;
    sdn_grounding) seed=41000 n=200 flags="--conditions sdn_grounding $MASK";;
    sdn_grounding_sham) seed=41000 n=200 flags="--conditions sdn_grounding $MASK --sdn masking.source=sham";;
    sdn_grounding_state) seed=41000 n=200 flags="--conditions sdn_grounding --sdn corruption=state --sdn num_samples=8 --sdn knn_k=4 --sdn top_m=3";;
    density) seed=41000 n=200 flags="--conditions density --sdn num_samples=8 --sdn knn_k=4";;
    masked_input) seed=41000 n=100 flags=$MASKED_INPUT;;
    *) echo "unknown arm $arm (see docs/closed_loop_protocol_grounding.md, section 3)"; exit 2;;
  esac
  case $arm in *_ddim50) results=docs/closed_loop_results/dp_tc200_s40000;; *) results=docs/closed_loop_results/dp_tc200_s41000;; esac
  # shellcheck disable=SC2086  # the flags are words
  run_kept_arm $results $arm $G/$arm $seed $n $flags
done
