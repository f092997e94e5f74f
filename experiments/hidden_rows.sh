#!/usr/bin/env bash
# The maze rows on hidden episodes: every shipped MemoryMaze2D checkpoint and the context-oracle of
# its task, 200 episodes each, all from one secret, so the results page's differences between rows
# of one task are paired.
#
#     head -c 32 /dev/urandom | base64 > /tmp/secret.txt     # keep it out of the repository
#     bash experiments/hidden_rows.sh /tmp/secret.txt
#
# A new secret means new episodes: score every row again (this script), never one row alone. The
# label of each row is its public score file's (results/NAME-500.json).
set -euo pipefail
cd "$(dirname "$0")/.."
secret=${1:?usage: bash experiments/hidden_rows.sh SECRET_FILE}
out=baselines/checkpoints/results/hidden
mkdir -p "$out"
field() { python -c "import json, sys; print(json.load(open(sys.argv[1]))[sys.argv[2]])" "$1" "$2"; }

declare -A oracle=([MemoryMaze2D-9x9-v2]=9x9 [MemoryMaze2D-15x15-v1]=15x15 [MemoryMaze2D-9x9-LongHorizon-v2]=longhorizon)
declare -A tasks=()
for card in baselines/checkpoints/memorymaze2d-*.json; do
    name=$(basename "$card" .json)
    env_id=$(field "$card" env_id)
    tasks[$env_id]=1
    pomdp-bench score "$env_id" --episodes 200 --seed 0 --secret-seed-file "$secret" \
        --agent pomdiffuser.agent:load --checkpoint "baselines/checkpoints/$name.pt" \
        --label "$(field "baselines/checkpoints/results/$name-500.json" label)" --out "$out/$name-secret-200.json"
done
for env_id in "${!tasks[@]}"; do
    pomdp-bench score "$env_id" --episodes 200 --seed 0 --secret-seed-file "$secret" --agent context-oracle \
        --out "$out/reference-${oracle[$env_id]}-context-oracle-secret-200.json"
done
