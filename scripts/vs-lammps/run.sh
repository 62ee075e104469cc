#!/usr/bin/env bash
# Per-core speed of `jamming sim` against stock LAMMPS (Debian's `lammps`
# package, `lmp`) on the same model: N = 4096 bidisperse disks at
# phi = 0.8434, gdot = 1e-4, dt = 0.1, from random positions (`in.speed`
# beside this script is the LAMMPS side; its header says how it maps the
# model). Each program runs twice per round, 2000 + SHORT and 2000 + LONG
# steps, on one thread; the difference of the two runs' CPU seconds (user +
# system, /usr/bin/time) is the cost of LONG - SHORT steps with start-up and
# warm-up cancelled. The programs alternate within a round, so both see the
# same machine; the ratio is reported per round and as the median.
#
#   scripts/vs-lammps/run.sh [ROUNDS]        (default 3)
#
# Environment: JAMMING (default target/release/jamming), LMP (default lmp),
# SHORT and LONG (default 10000 and 20000).
set -euo pipefail

here=$(cd "$(dirname "$0")" && pwd)
root=$(cd "$here/../.." && pwd)
JAMMING=${JAMMING:-$root/target/release/jamming}
LMP=${LMP:-lmp}
SHORT=${SHORT:-10000}
LONG=${LONG:-20000}
ROUNDS=${1:-3}
N=4096
PHI=0.8434
GDOT=1e-4
WARM=2000

command -v "$LMP" >/dev/null || { echo "no LAMMPS executable '$LMP' (apt-get install lammps)" >&2; exit 2; }
[ -x "$JAMMING" ] || { echo "no $JAMMING (cargo build --release)" >&2; exit 2; }
[ -x /usr/bin/time ] || { echo "no /usr/bin/time (apt-get install time)" >&2; exit 2; }

echo "host: $(lscpu | sed -n 's/^Model name: *//p' | head -1), $(nproc) CPUs"
lscpu | grep -E '^(L1d|L2|L3) cache' | sed 's/  */ /g; s/^/  /'
echo "  load average before: $(cut -d' ' -f1-3 /proc/loadavg)"
# (`|| true`: lmp may end on SIGPIPE once sed has its line.)
echo "lammps: $( ("$LMP" -h 2>/dev/null || true) | sed -n '/^Large-scale/{p;q}')"
echo "jamming: $("$JAMMING" --version 2>/dev/null || echo "$JAMMING")"

L=$(awk -v n=$N -v phi=$PHI 'BEGIN { printf "%.17g", sqrt(atan2(0, -1) * n * 0.74 / (2 * phi)) }')
tmp=$(mktemp -d)
trap 'rm -rf "$tmp"' EXIT

# CPU seconds (user + system) of one command.
cpu() {
    /usr/bin/time -f "%U %S" -o "$tmp/t" "$@" >/dev/null 2>&1
    awk '{ printf "%.3f", $1 + $2 }' "$tmp/t"
}
lammps() {
    (cd "$tmp" && OMP_NUM_THREADS=1 cpu "$LMP" -in "$here/in.speed" -var L "$L" \
        -var NH $((N / 2)) -var SEED 1 -var GDOT $GDOT -var NSTEPS "$1" \
        -log none -screen none -nocite)
}
ours() {
    RAYON_NUM_THREADS=1 cpu "$JAMMING" sim --n $N --phi $PHI --gdot $GDOT \
        --steps $((WARM + $1)) --seed 1 --quiet
}

per=$((LONG - SHORT))
echo "CPU seconds per $per steps (runs of $WARM + $LONG minus $WARM + $SHORT steps):"
printf "%6s %10s %10s %8s\n" round LAMMPS jamming ratio
ratios=()
for r in $(seq "$ROUNDS"); do
    # Which program goes first flips every round.
    if [ $((r % 2)) -eq 1 ]; then
        ls=$(lammps "$SHORT"); os=$(ours "$SHORT"); ll=$(lammps "$LONG"); ol=$(ours "$LONG")
    else
        os=$(ours "$SHORT"); ls=$(lammps "$SHORT"); ol=$(ours "$LONG"); ll=$(lammps "$LONG")
    fi
    dl=$(awk -v a="$ll" -v b="$ls" 'BEGIN { printf "%.3f", a - b }')
    do_=$(awk -v a="$ol" -v b="$os" 'BEGIN { printf "%.3f", a - b }')
    ratio=$(awk -v a="$dl" -v b="$do_" 'BEGIN { if (b > 0) printf "%.2f", a / b; else print "nan" }')
    ratios+=("$ratio")
    printf "%6s %10s %10s %8s\n" "$r" "$dl" "$do_" "$ratio"
done
median=$(printf "%s\n" "${ratios[@]}" | sort -g | awk '{ v[NR] = $1 } END { print (NR % 2) ? v[(NR + 1) / 2] : (v[NR / 2] + v[NR / 2 + 1]) / 2 }')
echo "median ratio LAMMPS / jamming per core: $median (rounds: ${ratios[*]})"
echo "  load average after: $(cut -d' ' -f1-3 /proc/loadavg)"
