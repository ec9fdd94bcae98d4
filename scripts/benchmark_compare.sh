#!/usr/bin/env bash
# lerobot-sdn-compare's scaling (issue #25): one 2-arm x 20-episode comparison of the committed policy run with
# --workers 1, with --workers 2, and across a two-node Ray cluster on this machine (a head and a worker started
# with `ray start` on loopback, one CPU each); then the wall times and whether every per-episode result agrees.
# Episodes are cut to --env.episode_length=${EPISODE_LENGTH:-100} steps so that the three runs take minutes.
# Run it on an otherwise idle machine: the ratio is what it measures.
set -euo pipefail
cd "$(dirname "$0")/.."
export OMP_NUM_THREADS=1 LP_NUM_THREADS=1 MUJOCO_GL=egl HF_HUB_OFFLINE=1
OUT=${OUT:-outputs/benchmark_compare}
PORT=${PORT:-6390}
rm -rf "$OUT" && mkdir -p "$OUT"
FLAGS=(--policy.path=docs/closed_loop_results/dp_tc200/checkpoint --env.type=aloha_fast_sdn
  --env.task=AlohaTransferCube-v0 --env.observation_height=240 --env.observation_width=320
  --env.episode_length="${EPISODE_LENGTH:-100}" --policy.sdn.masking.source=simulator
  --arms=base,sdn:num_samples=8:knn_k=4:top_m=3 --n_episodes=20 --seed=900000 --shard_size=10)
timed() {  # timed NAME FLAGS...: one comparison, its wall seconds in $OUT/NAME.wall_s
  local name=$1; shift
  local start=$(date +%s.%N)
  .venv/bin/lerobot-sdn-compare "${FLAGS[@]}" --output_dir="$OUT/$name" "$@" > "$OUT/$name.log" 2>&1
  .venv/bin/python -c "print($(date +%s.%N) - $start)" > "$OUT/$name.wall_s"
  echo "$name: $(cat "$OUT/$name.wall_s") s"
}
timed workers1 --workers=1
timed workers2 --workers=2
.venv/bin/ray stop --force > /dev/null 2>&1 || true
.venv/bin/ray start --head --node-ip-address=127.0.0.1 --port="$PORT" --num-cpus=1 --include-dashboard=false \
  > "$OUT/ray_head.log" 2>&1
.venv/bin/ray start --address=127.0.0.1:"$PORT" --node-ip-address=127.0.0.1 --num-cpus=1 > "$OUT/ray_worker.log" 2>&1
.venv/bin/python -c "import ray; ray.init(address='127.0.0.1:$PORT'); print('cluster nodes:', len([n for n in ray.nodes() if n['Alive']]))" \
  2>/dev/null | tee "$OUT/cluster_nodes.txt"
timed cluster --ray_address=127.0.0.1:"$PORT"
.venv/bin/ray stop --force > /dev/null 2>&1 || true
.venv/bin/python - "$OUT" <<'PY'
import json, sys
from pathlib import Path
out = Path(sys.argv[1])
TIMING = {"latency_ms", "replan_ms", "masking_ms"}  # wall clock: never equal between runs
def rows(run):
    found = {}
    for arm in sorted(p for p in (out / run).iterdir() if (p / "eval_info.json").is_file()):
        task = json.loads((arm / "eval_info.json").read_text())["per_task"][0]["metrics"]
        found[arm.name] = {"max_rewards": task["max_rewards"], "rows": [
            {k: v for k, v in row.items() if k not in TIMING} for row in task["sdn_metrics"]["per_episode"]]}
    return found
runs = {name: rows(name) for name in ("workers1", "workers2", "cluster")}
wall = {name: float((out / f"{name}.wall_s").read_text()) for name in runs}
summary = {"wall_s": wall, "speed-up workers2 vs workers1": wall["workers1"] / wall["workers2"],
           "speed-up cluster vs workers1": wall["workers1"] / wall["cluster"],
           "episodes per arm": {arm: len(r["rows"]) for arm, r in runs["workers1"].items()},
           "per-episode results equal": {name: runs[name] == runs["workers1"] for name in ("workers2", "cluster")}}
(out / "summary.json").write_text(json.dumps(summary, indent=1))
print(json.dumps(summary, indent=1))
PY
