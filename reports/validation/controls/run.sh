#!/usr/bin/env bash
# Runs the chains of controls.toml in priority order on WORKERS parallel
# workers (one thread each), each chain through `jamming exec`, which
# reuses every stored run and resumes from a checkpoint: rerunning this
# script continues where it stopped. No analysis stage runs here; the
# tables come from `jamming validate --controls STORE`.
#
#   usage: run.sh STORE [WORKERS]        (JAMMING: the binary, default `jamming`)
#
# Stop cleanly with SIGUSR1 to the `jamming exec` processes: the running
# simulation checkpoints before it exits.
#
# Priority (the order chains are taken in). A worker's rate depends on
# what else runs: at N = 512 on this 2-core machine a worker ran 2.5e9
# particle-steps in 51 s on a quiet machine (20 ns each) and 40x slower
# under parallel builds. Done first (1-4), then what the 5 % targets need:
#   1. γ̇ ≥ 1e-4 (presets a-*), all Δt, seeds 1–3, φ by importance:
#      0.8433 (φ_J, the fits and μ(γ̇)), 0.82 (hard-core plateau), 0.838,
#      0.846, 0.86
#   2. N = 2048 at Δt = 0.1, γ̇ ≥ 1e-4, seeds 1–3: the finite-size
#      reading has no data without it
#   3. γ̇ = 4e-5 near φ_J (b-*: the chains of 1. extended), seeds 1–3
#   4. γ̇ ≥ 1e-4, seeds 4–6, the same φ order
#   5. γ̇ = 1e-5 near φ_J (c-*): Δt = 0.1 and 0.05 for seeds 1–2 first
#      (their difference is half the O(Δt) bias at 0.1; 6e9 particle-steps
#      per φ and seed), then Δt = 0.025 for those seeds (8e9 each)
#   6. γ̇ ≥ 1e-4, seeds 7–8, then γ̇ = 1e-5 near φ_J seed 3 at every Δt
#      (the third seed makes the seed scatter an error at 1e-5), then
#      γ̇ ≥ 1e-4 seeds 9–12 (~5e10 particle-steps for 7–12): the plateau
#      and φ = 0.838 need ~12 seeds per Δt for a 5 % error there
#   7. γ̇ = 1e-5 near φ_J, seeds 4–5 at every Δt (5e10 per seed; the c
#      chains contain the b runs, so b's seeds come with them)
#   8. N = 2048 at Δt = 0.1, seeds 4–6: the finite-size effect below φ_J
#      (−6.5 ± 2.4 % on three seeds) is the one reading that could change
#      a preset, so it goes before more seeds at 1e-5
#   9. N = 2048 near φ_J down to γ̇ = 1e-5 (n2048c), seeds 1–6: the
#      finite-size effect where the fits take their lowest rates (an
#      N = 2048 chain costs about 4× one at 512: ~5 min at 1e-5 on a
#      quiet worker)
#  10. N = 2048 at γ̇ ≥ 1e-4, seeds 7–12 (~1 min a chain)
#  11. the laptop grid's φ = 0.836 and 0.840 at N = 512 and 2048 down to
#      1e-5 (d, n2048d), seeds 1–4: the size of the effect found at 0.838
#  12. N = 8192 at φ = 0.838 down to 1e-5 (n8192e), seeds 1–3: whether
#      N = 2048, the laptop preset's size since item 9, is large enough
#      where N = 512 was not (~4× an N = 2048 chain)
#  13. γ̇ = 1e-5 near φ_J, seeds 6–8, then 9–12
set -u
store=${1:?usage: run.sh STORE [WORKERS]}
workers=${2:-2}
here=$(cd "$(dirname "$0")" && pwd)
config="$here/controls.toml"
jam=${JAMMING:-jamming}

all_phi="0.8433 0.82 0.838 0.846 0.86"
near_phi="0.8433 0.838 0.846"
dts="0p1 0p05 0p025"

queue() {
    local seed phi dt
    # ladder PRESET SEEDS PHIS: the chains of those seeds and φ, every Δt.
    ladder() {
        local preset=$1 seeds=$2 phis=$3
        for seed in $seeds; do for phi in $phis; do for dt in $dts; do
            echo "$preset-dt$dt chain/N=512/phi=$phi/seed=$seed"; done; done; done
    }
    # chains PRESET N SEEDS PHIS: the chains of one preset (one Δt) at size N.
    chains() {
        local preset=$1 n=$2 seeds=$3 phis=$4
        for seed in $seeds; do for phi in $phis; do
            echo "$preset chain/N=$n/phi=$phi/seed=$seed"; done; done
    }
    for phi in $all_phi; do ladder a "1 2 3" "$phi"; done
    chains n2048-dt0p1 2048 "1 2 3" "$all_phi"
    for phi in $near_phi; do ladder b "1 2 3" "$phi"; done
    ladder a "4 5 6" "$all_phi"
    for seed in 1 2; do for phi in $near_phi; do for dt in 0p1 0p05; do
        echo "c-dt$dt chain/N=512/phi=$phi/seed=$seed"; done; done; done
    for seed in 1 2; do for phi in $near_phi; do
        echo "c-dt0p025 chain/N=512/phi=$phi/seed=$seed"; done; done
    ladder a "7 8" "$all_phi"
    ladder c 3 "$near_phi"
    ladder a "9 10 11 12" "$all_phi"
    for seed in 4 5; do ladder c "$seed" "$near_phi"; done
    chains n2048-dt0p1 2048 "4 5 6" "$all_phi"
    chains n2048c-dt0p1 2048 "1 2 3 4 5 6" "$near_phi"
    chains n2048-dt0p1 2048 "7 8 9 10 11 12" "$all_phi"
    for seed in 1 2 3 4; do for phi in 0.84 0.836; do
        chains d-dt0p1 512 "$seed" "$phi"
        chains n2048d-dt0p1 2048 "$seed" "$phi"; done; done
    chains n8192e-dt0p1 8192 "1 2 3" 0.838
    for seed in 6 7 8; do ladder c "$seed" "$near_phi"; done
    for seed in 9 10 11 12; do ladder c "$seed" "$near_phi"; done
}

claims=$(mktemp -d "${TMPDIR:-/tmp}/controls-claims.XXXXXX")
worker() {
    local w=$1 i=0 preset target
    while read -r preset target; do
        i=$((i + 1))
        # mkdir is atomic: the first worker to create the claim runs the item.
        mkdir "$claims/$i" 2>/dev/null || continue
        echo "$(date -u +%FT%TZ) worker $w start $preset $target"
        "$jam" --threads 1 --store "$store" exec --config "$config" \
            --preset "$preset" --target "$target"
        echo "$(date -u +%FT%TZ) worker $w end $preset $target rc=$?"
    done < <(queue)
}
for w in $(seq 1 "$workers"); do worker "$w" & done
wait
rm -rf "$claims"
echo "$(date -u +%FT%TZ) all chains done"
