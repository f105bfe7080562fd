#!/usr/bin/env bash
# Train the baselines shipped as the league's reference opponents on every preset (BASELINES.md,
# "Reference opponents for every preset"): IPPO attackers against the scripted defenders and agent-index +
# behaviour-cloning + PPO defenders against the scripted attackers, one run at a time, in the order
# 3v4/3v5 seed 0, seed 1, seed 2, then the 4v3 defenders of seeds 1 to 4.
# Resumable: a finished run (its summary.json exists) is skipped, an interrupted one continues from its
# checkpoint. Each run's wall and CPU time (/usr/bin/time) go to RUN/time.txt, its output to RUN/train.log;
# a finished run's actor is copied to baselines/reference/ (ippo_attacker_<preset>_s<k>.npz,
# ippo_bc_defender_<preset>_s<k>.npz) and its config.json, progress.csv, summary.json and time.txt to
# results/ppo/<run>/. Then `python scripts/export_reference_opponents.py` ships them.
# SET "residual" trains instead the residual PPO teams of BASELINES.md ("Residual PPO on the scripted
# teams"): attackers and defenders of 3v3 and 4v3, seeds 0 to 4, then of 3v4 and 3v5, seeds 0 to 2, a
# correction to the team's scripted policy against the other team's (ippo_residual_<team>_<preset>_s<k>.npz).
# Usage (from the repository root): scripts/train_reference_baselines.sh [OUT_ROOT [PYTHON [SET]]]
# (defaults: runs/reference, python, reference).
set -u
ROOT=${1:-runs/reference}
PY=${2:-python}
SET=${3:-reference}
mkdir -p "$ROOT"
attackers() {  # preset seed
    run "ippo_attackers_$1_s$2" attacker "ippo_attacker_$1_s$2" train --algo ippo --team attackers \
        --opponent scripted --preset "$1" --seed "$2" --total-steps 300000 --num-worlds 256 \
        --rollout-steps 16 --lr 1e-3 --threads 1 --checkpoint-every 10
}
defenders() {  # preset seed
    run "ippo_defenders_$1_bc_s$2" defender "ippo_bc_defender_$1_s$2" train --algo ippo --team defenders \
        --opponent scripted --preset "$1" --seed "$2" --agent-id --bc-steps 307200 --total-steps 153600 \
        --num-worlds 256 --rollout-steps 16 --epochs 10 --minibatches 8 --hidden 128 128 --lr 1e-4 \
        --init-log-std -1.5 --threads 1 --checkpoint-every 5
}
residual() {  # team preset seed
    run "ippo_residual_$1s_$2_s$3" "$1" "ippo_residual_$1_$2_s$3" train --algo ippo --team "$1s" \
        --opponent scripted --preset "$2" --seed "$3" --residual --agent-id --total-steps 1000000 \
        --num-worlds 512 --rollout-steps 16 --lr 1e-3 --init-log-std -1.5 --threads 1 --checkpoint-every 10
}
collect() {  # run directory, team, reference stem
    local name; name=$(basename "$1")
    mkdir -p "results/ppo/$name" baselines/reference
    cp "$1/config.json" "$1/progress.csv" "$1/summary.json" "$1/time.txt" "results/ppo/$name/"
    cp "$1/$2.npz" "baselines/reference/$3.npz"
}
run() {  # name, team, reference stem, then odg-baselines arguments
    local name=$1 team=$2 stem=$3; shift 3
    local out="$ROOT/$name"
    if [ ! -f "$out/summary.json" ]; then
        mkdir -p "$out"
        echo "=== $name $(date -u +%FT%TZ)"
        /usr/bin/time -f "wall_s %e user_s %U sys_s %S" -a -o "$out/time.txt" \
            "$PY" -m odg_baselines "$@" --out "$out" --no-progress >>"$out/train.log" 2>&1
        echo "=== $name exit $? $(date -u +%FT%TZ)"
    else
        echo "=== $name: done, skipped"
    fi
    if [ -f "$out/summary.json" ]; then collect "$out" "$team" "$stem"; fi
}
if [ "$SET" = residual ]; then
    for seed in 0 1 2 3 4; do
        for preset in 3v3 4v3; do
            residual defender "$preset" "$seed"
            residual attacker "$preset" "$seed"
        done
    done
    for seed in 0 1 2; do  # the other presets with the league's seeds, so that they ship in every preset
        for preset in 3v4 3v5; do
            residual defender "$preset" "$seed"
            residual attacker "$preset" "$seed"
        done
    done
    echo "=== all done $(date -u +%FT%TZ)"
    exit 0
fi
for seed in 0 1 2; do
    attackers 3v4 "$seed"
    defenders 3v4 "$seed"
    attackers 3v5 "$seed"
    defenders 3v5 "$seed"
done
defenders 4v3 1
defenders 4v3 2
defenders 4v3 3  # 4v3 defenders to 5 seeds, as the 3v3 ones (not shipped: the league takes seeds 0-2)
defenders 4v3 4
echo "=== all done $(date -u +%FT%TZ)"
