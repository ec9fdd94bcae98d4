#!/usr/bin/env bash
# Issue #27's pre-registered runs (docs/closed_loop_protocol_shifts.md, sections 3-4), as run.py eval parts of 25
# seeds (run it again to go on from the last finished part; parts committed under docs/closed_loop_results/
# dp_tc200_shift_gauge_s5000/<shift>_<level>_parts/ and dp_tc200_shift_<shift>_s60000/<arm>_parts/ are copied back
# first, and a finished run's merge is copied next to them as <shift>_<level>/ or <arm>/):
#   shift_experiment.sh gauge SHIFT LEVEL [LEVEL ...]   base on the tuning seeds 5000-5099 at each level
#   shift_experiment.sh eval SHIFT LEVEL ARM [ARM ...]  base | sdn_full | sdn_smoothness on seeds 60000-60199
# SHIFT is light_shift or table_shift; one such process per core.
set -u
cd "$(dirname "$0")/../.."
source scripts/closed_loop/arms.sh
what=${1:?gauge or eval}; shift_name=${2:?light_shift or table_shift}; shift 2
case $shift_name in light_shift|table_shift) ;; *) echo "unknown shift $shift_name: light_shift or table_shift"; exit 2;; esac
case $what in
  gauge)
    for level in "$@"; do
      run_kept_arm docs/closed_loop_results/dp_tc200_shift_gauge_s5000 "${shift_name}_$level" \
        "outputs/closed_loop/eval/shift_gauge/${shift_name}_$level" 5000 100 --conditions base --env "$shift_name=$level"
    done;;
  eval)
    level=${1:?the level chosen by the gauge}; shift
    for arm in "$@"; do
      case $arm in
        base) flags="--conditions base";;
        sdn_full) flags="--conditions sdn_full $MASK";;
        sdn_smoothness) flags="--conditions sdn_smoothness --sdn num_samples=8";;
        *) echo "unknown arm $arm: base, sdn_full or sdn_smoothness"; exit 2;;
      esac
      # shellcheck disable=SC2086  # the flags are words
      run_kept_arm docs/closed_loop_results/dp_tc200_shift_${shift_name}_s60000 $arm \
        outputs/closed_loop/eval/shift_${shift_name}_s60000 60000 200 $flags --env "$shift_name=$level"
    done;;
  *) echo "unknown step $what: gauge or eval"; exit 2;;
esac
