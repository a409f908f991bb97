#!/usr/bin/env bash
# The README's 100 x 100 stability maps (delay x wall stiffness, one per architecture family), run with the
# lockstep sweep engine. Usage: scripts/stability_maps.sh [RUNS_DIR] [IMG_DIR]   (defaults runs/, docs/img/)
# Each sweep resumes if interrupted; each line of output gives the wall time and the load average.
set -euo pipefail
RUNS=${1:-runs}
IMG=${2:-docs/img}
TM=${TELEOP_MJ:-teleop-mj}
GRID=(--grid channel.delay=1:400:100 --grid environment.stiffness=100:5000:100)
run() {  # name, then the sweep's own options
    local name=$1; shift
    local t0=$SECONDS
    echo "$name: start $(date -u +%H:%M:%S), load $(cut -d' ' -f1-3 /proc/loadavg)"
    $TM sweep configs/map_soft_hand.yaml "$@" "${GRID[@]}" --workers 2 --out "$RUNS/$name" --quiet
    echo "$name: $((SECONDS - t0)) s, load $(cut -d' ' -f1-3 /proc/loadavg)"
    $TM map "$RUNS/$name" --x channel.delay --y environment.stiffness --out "$IMG/$name.png"
}
run map_plain --grid architecture.type=pp,pf,four_channel
run map_wave --grid architecture.type=scattering_pf,scattering_pp
run map_two_layer --grid architecture.type=two_layer_pf,two_layer_pp --set architecture.h_m0=5.0 --set architecture.h_s0=5.0
run map_tdpa --grid architecture.type=tdpa_pf,tdpa_pp --set architecture.b_m=10.0
