#!/usr/bin/env bash
# Regenerates the measured tables of docs/performance.md on this machine:
# OpenCV MOG2 and GSOC fps (bgbench.py peers) right before and right after
# `riskseg bench` on the same frames of the same dataset, the riskseg
# per-stage times and their chart, the device's own copy bandwidth (the
# bandwidth the floors are divided by) and the many-streams throughput;
# then prints the markdown blocks of docs/performance.md.
#
#   scripts/perf.sh                      # everything, default sizes
#   SIZES="320x240:100" scripts/perf.sh  # WxH:FRAMES pairs
#
# Environment: DATASET (a CDnet-layout folder, default
# ../shared/data/cdnet-highway), BGBENCH (default ../shared/tools/bgbench.py),
# SIZES, WARMUP (riskseg's unmeasured frames before each size, 200: a
# formed model), STREAMS_SIZE (640x480), STREAMS ("1,2,4,8"),
# STREAMS_FRAMES (12), OUT (target/perf). Needs python3 with numpy and
# opencv-contrib-python-headless for the peers.
set -euo pipefail
cd "$(dirname "$0")/.."

DATASET=${DATASET:-../shared/data/cdnet-highway}
BGBENCH=${BGBENCH:-../shared/tools/bgbench.py}
SIZES=${SIZES:-"320x240:300 640x480:100 1280x720:40 1920x1080:20"}
WARMUP=${WARMUP:-200}
STREAMS_SIZE=${STREAMS_SIZE:-640x480}
STREAMS=${STREAMS:-1,2,4,8}
STREAMS_FRAMES=${STREAMS_FRAMES:-12}
OUT=${OUT:-target/perf}
mkdir -p "$OUT"

# The command-line tool is the workspace member cli/ (package riskseg-cli).
cargo build --release --quiet -p riskseg-cli
RISKSEG=target/release/riskseg

{
    echo "date=$(date -u +%Y-%m-%dT%H:%M:%SZ)"
    echo "cpu=$(grep -m1 'model name' /proc/cpuinfo | cut -d: -f2- | sed 's/^ *//')"
    echo "cores=$(nproc)"
    echo "load_before=$(cut -d' ' -f1-3 /proc/loadavg)"
    echo "commit=$(git rev-parse --short HEAD)$(git diff --quiet HEAD -- src glsl cli build.rs Cargo.toml || echo +dirty)"
    echo "dataset=$DATASET"
} >"$OUT/machine.txt"
"$RISKSEG" devices --json >"$OUT/devices.json"

peers() {
    : >"$1"
    for sf in $SIZES; do
        python3 "$BGBENCH" peers "$DATASET" --algos mog2,gsoc \
            --size "${sf%%:*}" --frames "${sf##*:}" | tee -a "$1"
    done
}

peers "$OUT/peers_before.txt"
args=()
for sf in $SIZES; do args+=(--size "${sf%%:*}" --frames "${sf##*:}"); done
"$RISKSEG" bench "$DATASET" "${args[@]}" --warmup "$WARMUP" --device-bandwidth \
    --json --plot "$OUT/stages.png" >"$OUT/riskseg.json"
peers "$OUT/peers_after.txt"
"$RISKSEG" bench "$DATASET" --size "$STREAMS_SIZE" --streams "$STREAMS" \
    --frames "$STREAMS_FRAMES" --json >"$OUT/streams.json"
echo "load_after=$(cut -d' ' -f1-3 /proc/loadavg)" >>"$OUT/machine.txt"

python3 scripts/perf_table.py "$OUT"
