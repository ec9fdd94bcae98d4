# Sourced by the pre-registered experiment scripts (grounding_, shift_ and contaminated_experiment.sh): the environment
# of every closed-loop run, the evaluated checkpoint, the main protocol's SDN settings, and the calls that run one arm.
export OMP_NUM_THREADS=1 LP_NUM_THREADS=1 MKL_NUM_THREADS=1 MUJOCO_GL=egl HF_HUB_OFFLINE=1
CK=docs/closed_loop_results/dp_tc200/checkpoint
# The main protocol's settings (docs/closed_loop_protocol.md): object-mask negatives from the simulator, N=8, k=4, M=3.
MASK="--env-type aloha_fast_sdn --sdn corruption=mask --sdn masking.source=simulator --sdn num_samples=8 --sdn knn_k=4 --sdn top_m=3"
# The masking diagnostic: the policy's own sample with the target's simulator mask zero-filled in its input.
MASKED_INPUT="--conditions masked_input --env-type aloha_fast_sdn --sdn corruption=mask --sdn masking.source=simulator"

# run_arm OUT SEED N FLAGS...: run.py eval in parts of 25 seeds (kept parts are skipped), bracketed by log lines
# with the time and commit; returns run.py's exit status.
run_arm() {
  local out=$1 seed=$2 n=$3 rc
  shift 3
  echo "== $out start $(date -u +%FT%TZ) commit $(git rev-parse --short HEAD)"
  .venv/bin/python scripts/closed_loop/run.py eval --checkpoint "$CK" --out "$out" --seed "$seed" --n-episodes "$n" \
    --part-size 25 "$@"
  rc=$?
  echo "== $out end $(date -u +%FT%TZ) rc $rc"
  return $rc
}

# run_kept_arm RESULTS ARM OUT SEED N FLAGS...: run_arm OUT, going on from the parts an earlier session committed
# under RESULTS/ARM_parts/ (their results and, for an arm recording candidates, aim_steps.jsonl, copied back into
# OUT/parts/ first, so that a new machine does not run them again), and
# once every part is merged, its eval_info.json and run_meta.json copied to RESULTS/ARM/ (commit both folders).
# FLAGS start with --conditions CONDITION: the merged run is OUT/CONDITION.
run_kept_arm() {
  local results=$1 arm=$2 out=$3 part kept rc
  shift 3
  for part in "$results/${arm}_parts"/*/; do
    [ -f "$part/run_meta.json" ] || continue
    kept="$out/parts/$(basename "$part")"
    [ -f "$kept/run_meta.json" ] && continue
    mkdir -p "$kept" && cp "$part/eval_info.json" "$part/run_meta.json" "$kept/"
    [ -f "$part/aim_steps.jsonl" ] && cp "$part/aim_steps.jsonl" "$kept/"
  done
  run_arm "$out" "$@"
  rc=$?
  local merged=$out/$4  # "$@" is SEED N --conditions CONDITION ...
  if [ $rc -eq 0 ] && [ -f "$merged/eval_info.json" ]; then
    mkdir -p "$results/$arm" && cp "$merged/eval_info.json" "$merged/run_meta.json" "$results/$arm/"
  fi
  return $rc
}
