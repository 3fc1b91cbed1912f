#!/usr/bin/env bash
# The GPU measurement of docs/performance.md, in one run of under 10 minutes
# on a machine with a Vulkan GPU (an H100 or H200 via the `device` tool):
#   1. builds (release), unless RISKSEG_BIN names a built binary;
#   2. checks every stage against the CPU reference on the GPU, with the
#      validation layer (tests/stages.rs, tests/coherence.rs), both
#      annealing kernels included;
#   3. times every size end to end and per stage (`riskseg bench --json`)
#      with the rows kernel (the GPU default), and 1920x1080 with the tiles
#      kernel for comparison.
# Writes $OUT (default target/gpu) / {machine.txt, devices.json, tests.log,
# bench_rows.json, bench_tiles.json} and prints the rows kernel's table.
#
#   scripts/gpu.sh                       # default sizes and frames
#   SIZES="1920x1080:2000" scripts/gpu.sh
set -uo pipefail
cd "$(dirname "$0")/.."

OUT=${OUT:-target/gpu}
SIZES=${SIZES:-"320x240:2000 640x480:2000 1280x720:1000 1920x1080:1000"}
mkdir -p "$OUT"

if [ -z "${RISKSEG_BIN:-}" ]; then
    cargo build --release --quiet || exit 1
    RISKSEG_BIN=target/release/riskseg
fi
{
    echo "date=$(date -u +%Y-%m-%dT%H:%M:%SZ)"
    echo "commit=$(git rev-parse --short HEAD 2>/dev/null)$(git diff --quiet HEAD -- src glsl 2>/dev/null || echo +dirty)"
    command -v nvidia-smi >/dev/null && nvidia-smi --query-gpu=name,memory.total,clocks.max.sm,clocks.max.mem --format=csv,noheader
} >"$OUT/machine.txt"
"$RISKSEG_BIN" devices --json >"$OUT/devices.json" || exit 1

status=0
if command -v cargo >/dev/null && [ "${SKIP_TESTS:-0}" != 1 ]; then
    # The default device is the GPU when one is present (discrete first).
    timeout 300 cargo test --release --test stages --test coherence >"$OUT/tests.log" 2>&1 || status=1
    grep -E "^test |test result" "$OUT/tests.log"
fi

args=()
for s in $SIZES; do
    args+=(--size "${s%%:*}" --frames "${s##*:}")
done
timeout 240 "$RISKSEG_BIN" bench --anneal rows "${args[@]}" --json >"$OUT/bench_rows.json" || status=1
timeout 120 "$RISKSEG_BIN" bench --anneal rows "${args[@]}" || status=1
echo "== the CPU tiles kernel on the same GPU, for comparison"
timeout 120 "$RISKSEG_BIN" bench --anneal tiles --size 1920x1080 --frames 200 --json >"$OUT/bench_tiles.json" || status=1
cat "$OUT/machine.txt"
exit $status
