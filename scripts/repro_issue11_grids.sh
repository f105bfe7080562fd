#!/usr/bin/env bash
# The sensitivity and converged-budget grids of REPRODUCTION.md, one after another (resumable: run it
# again and finished runs are skipped).
# Usage: [SEEDS="0 1 2"] [WORKERS=1] scripts/repro_issue11_grids.sh [FA_MADDPG_CMD]
set -u
FA=${1:-fa-maddpg}
read -r -a seeds <<< "${SEEDS:-0 1 2}"
common=(--scenarios 3v3 --seeds "${seeds[@]}" --workers "${WORKERS:-1}" --report '')
grid() {  # name, then reproduce's flags
    local name=$1; shift
    echo "=== $name $(date -u +%FT%TZ)"
    $FA reproduce --out "results/$name" "${common[@]}" "$@"
}
grid sensitivity/mpe_speed --algorithms fa_maddpg maddpg --set 'env={"max_speed": [1.3, 1.0], "max_force": [4.0, 3.0]}'
grid converged --algorithms fa_maddpg maddpg masked --set update_every=20
grid sensitivity/cycles50 --algorithms fa_maddpg maddpg --set 'env={"max_cycles": 50}'
grid sensitivity/radius0.05 --algorithms fa_maddpg maddpg --set 'env={"target_radius": 0.05}'
grid sensitivity/radius0.2 --algorithms fa_maddpg maddpg --set 'env={"target_radius": 0.2}'
grid sensitivity/cycles15 --algorithms fa_maddpg maddpg --set 'env={"max_cycles": 15}'
grid sensitivity/bounce --algorithms maddpg --set continue_contact=bounce
echo "=== done $(date -u +%FT%TZ)"
