#!/usr/bin/env bash
# The 9x9 rows on hidden episodes: every shipped MemoryMaze2D-9x9 checkpoint and the context-oracle,
# 200 episodes each, all from one secret, so the results page's differences between them are paired.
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
hidden() { pomdp-bench score MemoryMaze2D-9x9-v2 --episodes 200 --seed 0 --secret-seed-file "$secret" "$@"; }

hidden --agent context-oracle --out "$out/reference-9x9-context-oracle-secret-200.json"
for card in baselines/checkpoints/memorymaze2d-9x9-*.json; do
    name=$(basename "$card" .json)
    label=$(python -c "import json, sys; print(json.load(open(sys.argv[1]))['label'])" \
        "baselines/checkpoints/results/$name-500.json")
    hidden --agent pomdiffuser.agent:load --checkpoint "baselines/checkpoints/$name.pt" --label "$label" \
        --out "$out/$name-secret-200.json"
done
