# Sourced by the pre-registered experiment scripts (grounding_experiment.sh, shift_experiment.sh): the environment of
# every closed-loop run, the evaluated checkpoint, the main protocol's SDN settings, and the call that runs one arm.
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
