#!/bin/bash
# Makes the README's screenshots: runs three shipped scenarios and screenshots each recording with
# Rerun's own viewer, headless (Debian/Ubuntu: apt-get install xvfb mesa-vulkan-drivers libvulkan1;
# xdotool too, to park the pointer).
# About 30 s per shot with a software renderer. Usage: docs/screenshots/make.sh  (from the checkout)
set -euo pipefail
cd "$(dirname "$0")/../.."
bin=.venv/bin
out=$(mktemp -d)
trap 'rm -rf "$out"' EXIT
shot() {  # scenario, png name, extra run arguments...
    local name=$1 png=$2
    shift 2
    "$bin/microrobot" run "$name" --out "$out/$name" "$@" > /dev/null
    # The pointer is parked in the time panel's corner (xdotool, if installed) so that no hover
    # tooltip covers the 3D view.
    xvfb-run -a -s "-screen 0 1600x1000x24" sh -c '(sleep 1; command -v xdotool > /dev/null && \
        xdotool mousemove 1590 990) & exec "$0" --port auto --window-size 1600x1000 --screenshot-to "$1" "$2"' \
        "$bin/rerun" "$PWD/docs/screenshots/$png" "$out/$name/recording.rrd" > "$out/$name.log" 2>&1
    echo "docs/screenshots/$png"
}
shot pick_and_place_gantry pick_and_place_gantry.png
shot robot_touchdown_wafer_stage robot_touchdown_wafer_stage.png
shot force_servo_10khz force_servo_10khz.png
