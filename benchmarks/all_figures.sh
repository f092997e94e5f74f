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
full=pomdp-plan-bench/memorymaze2d-9x9/expert-v2  # the whole train card, where it is built
if $P -c "import minari, sys; sys.exit('$full' not in minari.list_local_datasets())" 2>/dev/null; then
    run sampler_full $P benchmarks/sampler_speed.py --dataset "$full" --goal dataset
    run sampler_full_stop $P benchmarks/sampler_speed.py --dataset "$full" --goal dataset --stop-at-goal
fi
run score_speed $P benchmarks/score_speed.py --episodes 10 --agents random,oracle,context-oracle "$maze" SMNIST-v0
run score_isolated_100 $P benchmarks/score_speed.py "$maze" --episodes 100 --workers 2 --agents context-oracle
run score_isolated_300 $P benchmarks/score_speed.py "$maze" --episodes 300 --workers 2 --agents context-oracle
score_model() {  # a whole `pomdp-bench score` command of a model: 2 and 12 episodes
    for ckpt in memorymaze2d-9x9-null-x0 smnist-1.5k-ssm-carry-x0; do
        ckpt_env=$($P -c "import json; print(json.load(open('baselines/checkpoints/$ckpt.json'))['env_id'])")
        for n in 2 12; do
            start=$(date +%s.%N)
            $P -m pomdp_plan_bench.cli score "$ckpt_env" --agent pomdiffuser.agent:load \
                --checkpoint "baselines/checkpoints/$ckpt.pt" --episodes "$n" >/dev/null 2>&1
            echo "$ckpt, $n episodes: $(echo "$(date +%s.%N) - $start" | bc) s"
        done
    done
}
run score_model score_model
import_times() {  # what an agent process pays before its first request
    for module in torch pomdiffuser.agent; do
        $P -c "import time; t = time.perf_counter(); import $module; print('import $module:', round(time.perf_counter() - t, 3), 's')"
    done
}
run import_times import_times
for ckpt in memorymaze2d-9x9-tf-odometry-x0 memorymaze2d-9x9-tf-odometry-x0-best32; do
    run "score_model_100_$ckpt" $P benchmarks/score_speed.py "$maze" --agents pomdiffuser.agent:load --workers 1 \
        --episodes 100 --rounds 3 --checkpoint "baselines/checkpoints/$ckpt.pt"
    run "score_model_100_fresh_$ckpt" $P benchmarks/score_speed.py "$maze" --agents pomdiffuser.agent:load --workers 1 \
        --episodes 100 --rounds 3 --fresh --checkpoint "baselines/checkpoints/$ckpt.pt"
done
run train_speed $P benchmarks/train_speed.py --configs ssm tf-odometry --variants base threads1 scan-fused compile --steps 10 --rounds 3 --warmup 3
# against the code at the speed issue's filing: as each tree's configs run, and per core
run train_speed_against $P benchmarks/train_speed_against.py 8dd87a2 --configs ssm tf-odometry --steps 400 --skip 100 --rounds 2
run train_speed_against_1thread $P benchmarks/train_speed_against.py 8dd87a2 --configs ssm tf-odometry --steps 400 --skip 100 --rounds 2 --threads 1
run closed_loop_speed $P benchmarks/closed_loop_speed.py --episodes 20 200 --smnist
run memory_scaling $P benchmarks/memory_scaling.py --out "$out/memory_scaling.png"
