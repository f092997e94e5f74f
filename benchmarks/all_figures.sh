#!/bin/bash
# Every figure of docs/performance.md, one script after the other, each with the load average
# before and after it (the figures of a shared machine mean little without it).
#     bash benchmarks/all_figures.sh [OUT_DIR]        # default /tmp/perf; needs the [bench] extra (MiniGrid)
set -u
out=${1:-/tmp/perf}
mkdir -p "$out"
cd "$(dirname "$0")/.."
P=${PYTHON:-python}
run() {
    name=$1
    shift
    { echo "## $name: $*"; echo "load before: $(cat /proc/loadavg)"; date -u; "$@"; echo "load after: $(cat /proc/loadavg)"; } \
        >"$out/$name.txt" 2>"$out/$name.err"
}
maze=$($P -c "import pomdp_plan_bench as p; print(max((e.id for e in p.ENTRIES if e.id.startswith('MemoryMaze2D-9x9-v')), key=lambda i: int(i.rsplit('-v', 1)[1])))")
run env_speed $P benchmarks/env_speed.py
run smnist_speed $P benchmarks/smnist_speed.py
run bcm_speed $P benchmarks/bcm_speed.py --episodes 8
run collect_speed $P benchmarks/collect_speed.py --only memorymaze2d-9x9 --episodes 32
run storage $P benchmarks/storage.py
run sampler_speed $P benchmarks/sampler_speed.py
run score_speed $P benchmarks/score_speed.py --episodes 10 --agents random,oracle,context-oracle "$maze" SMNIST-v0
run score_isolated_100 $P benchmarks/score_speed.py "$maze" --episodes 100 --workers 2 --agents context-oracle
run score_isolated_300 $P benchmarks/score_speed.py "$maze" --episodes 300 --workers 2 --agents context-oracle
ckpt=baselines/checkpoints/smnist-1.5k-ssm-carry-x0
ckpt_env=$($P -c "import json; print(json.load(open('$ckpt.json'))['env_id'])")
score_model() {  # the fixed cost of scoring a model in its own process: 2 and 12 episodes
    for n in 2 12; do
        start=$(date +%s.%N)
        $P -m pomdp_plan_bench.cli score "$ckpt_env" --agent pomdiffuser.agent:load --checkpoint "$ckpt.pt" --episodes "$n" >/dev/null
        echo "$n episodes: $(echo "$(date +%s.%N) - $start" | bc) s"
    done
}
run score_model score_model
run train_speed $P benchmarks/train_speed.py --configs ssm tf-odometry --variants base scan-fused --steps 5 --rounds 3 --warmup 2
run train_speed_against $P benchmarks/train_speed_against.py 8dd87a2 --configs ssm tf-odometry --steps 400 --skip 100 --rounds 2  # the code at the speed issue's filing
run closed_loop_speed $P benchmarks/closed_loop_speed.py --episodes 20 200 --smnist
