#!/usr/bin/env bash
# The GPU measurement of docs/performance.md, in one run of under 10 minutes
# on a machine with a Vulkan GPU (an H100 or H200 via the `device` tool):
#   1. builds (release) with cargo, or, where there is no cargo (the device
#      tool's machines, or with GPU_BUNDLE=1), takes the binaries of
#      scripts/gpu_bundle.sh from .gpu/; where the machine lacks them it
#      installs the bundled Vulkan loader and GL dispatch libraries into /
#      and unpacks the validation layer into .gpu/root, found through
#      VK_LAYER_PATH (RISKSEG_BIN=PATH takes that binary instead of both);
#   2. checks every stage against the CPU reference on the GPU, with the
#      validation layer (tests/stages.rs, tests/coherence.rs), the frame
#      path's staging copies and frames in flight under synchronization
#      validation (tests/io.rs), and the whole pipeline frame by frame
#      against one reference step from the GPU's own model
#      (tests/sequence.rs);
#   3. times every size end to end and per stage (`riskseg bench --json`),
#      with the device's own copy bandwidth (`--device-bandwidth`) and each
#      stage's time over its floor at that bandwidth (scripts/perf_table.py's
#      byte counts), and 1920x1080 with the portable annealing kernel
#      (`--no-subgroups`) for comparison.
# Writes $OUT (default target/gpu) / {machine.txt, devices.json, tests.log,
# bench.json, bench_portable.json} and prints the first run's table.
# Fails if the device picked is not a GPU, unless ALLOW_CPU=1 (a dry run on
# lavapipe). SKIP_TESTS=1 leaves out step 2.
#
#   scripts/gpu.sh                       # default sizes and frames
#   SIZES="1920x1080:2000" scripts/gpu.sh
#   device tool: scripts/gpu_bundle.sh here, then run "bash scripts/gpu.sh"
#   with carry [".gpu"] (about 16 MB)
set -uo pipefail
cd "$(dirname "$0")/.."

OUT=${OUT:-target/gpu}
SIZES=${SIZES:-"320x240:2000 640x480:2000 1280x720:1000 1920x1080:1000"}
mkdir -p "$OUT"
B=.gpu

bundle=0
if [ -z "${RISKSEG_BIN:-}" ]; then
    if command -v cargo >/dev/null && [ "${GPU_BUNDLE:-0}" != 1 ]; then
        cargo build --release --quiet -p riskseg-cli || exit 1
        RISKSEG_BIN=target/release/riskseg
    elif [ -x "$B/bin/riskseg" ]; then
        bundle=1
        RISKSEG_BIN=$B/bin/riskseg
    else
        echo "gpu.sh: no cargo and no $B/bin/riskseg: run scripts/gpu_bundle.sh and carry $B" >&2
        exit 1
    fi
fi

if [ "$bundle" = 1 ]; then
    # The loader and the GL dispatch libraries into / (as the device tool's
    # notes advise), the layer into the bundle, found through VK_LAYER_PATH
    # and LD_LIBRARY_PATH.
    if ! ldconfig -p | grep -q 'libvulkan\.so\.1'; then
        for f in "$B"/deb/*.deb; do
            case $f in *vulkan-validationlayers*) ;; *) dpkg -x "$f" / ;; esac
        done
        ldconfig
    fi
    if [ ! -e /usr/share/vulkan/explicit_layer.d/VkLayer_khronos_validation.json ]; then
        mkdir -p "$B/root"
        dpkg -x "$B"/deb/vulkan-validationlayers_*.deb "$B/root"
        export VK_LAYER_PATH=$PWD/$B/root/usr/share/vulkan/explicit_layer.d
        export LD_LIBRARY_PATH=$PWD/$B/root/usr/lib/x86_64-linux-gnu${LD_LIBRARY_PATH:+:$LD_LIBRARY_PATH}
    fi
fi

picked_type() {
    "$RISKSEG_BIN" devices --json 2>/dev/null | python3 -c '
import json, sys
d = json.load(sys.stdin)
p = d.get("picked")
print(next((x["type"] for x in d["devices"] if x["index"] == p), "none"))' 2>/dev/null || echo none
}
type=$(picked_type)
nv=/usr/local/nvidia/share/vulkan/icd.d/nvidia_icd.json
if [ "$type" = none ] || [ "$type" = CPU ]; then
    # The NVIDIA driver's manifest outside the loader's search path.
    if [ -e "$nv" ]; then
        export VK_DRIVER_FILES=$nv VK_ICD_FILENAMES=$nv
        type=$(picked_type)
    fi
    # Its libraries outside the linker's search path.
    if { [ "$type" = none ] || [ "$type" = CPU ]; } && [ -d /usr/local/nvidia/lib64 ]; then
        export LD_LIBRARY_PATH=/usr/local/nvidia/lib64:/usr/local/nvidia/lib${LD_LIBRARY_PATH:+:$LD_LIBRARY_PATH}
        type=$(picked_type)
    fi
fi
{
    echo "date=$(date -u +%Y-%m-%dT%H:%M:%SZ)"
    if [ "$bundle" = 1 ]; then
        echo "commit=$(cat "$B/commit" 2>/dev/null) (bundle; tree $(git rev-parse --short HEAD 2>/dev/null))"
    else
        echo "commit=$(git rev-parse --short HEAD 2>/dev/null)$(git diff --quiet HEAD -- src glsl cli build.rs Cargo.toml 2>/dev/null || echo +dirty)"
    fi
    echo "device_type=$type"
    echo "VK_DRIVER_FILES=${VK_DRIVER_FILES:-} VK_LAYER_PATH=${VK_LAYER_PATH:-}"
    command -v nvidia-smi >/dev/null && nvidia-smi --query-gpu=name,memory.total,clocks.max.sm,clocks.max.mem --format=csv,noheader
} >"$OUT/machine.txt"
cat "$OUT/machine.txt"
"$RISKSEG_BIN" devices --json >"$OUT/devices.json" || exit 1
if [ "$type" != DISCRETE_GPU ] && [ "$type" != INTEGRATED_GPU ] && [ "${ALLOW_CPU:-0}" != 1 ]; then
    echo "gpu.sh: the device picked is '$type', not a GPU (ALLOW_CPU=1 runs anyway)" >&2
    exit 1
fi

status=0
# One test at a time, as cargo runs them here (.cargo/config.toml): the
# bundled validation layer is the same 1.3.239 (docs/algorithm.md §8).
export RUST_TEST_THREADS=${RUST_TEST_THREADS:-1}
if [ "${SKIP_TESTS:-0}" != 1 ]; then
    # The default device is the GPU when one is present (discrete first).
    if [ "$bundle" = 1 ]; then
        for t in stages coherence sequence; do
            timeout 140 "$B/bin/$t" || status=1
        done >"$OUT/tests.log" 2>&1
        timeout 20 "$B/bin/io" >>"$OUT/tests.log" 2>&1 || status=1
    else
        timeout 300 cargo test --release -p riskseg --test stages --test coherence --test io --test sequence >"$OUT/tests.log" 2>&1 || status=1
    fi
    grep -E "^test |test result" "$OUT/tests.log"
fi

args=()
for s in $SIZES; do
    args+=(--size "${s%%:*}" --frames "${s##*:}")
done
timeout 180 "$RISKSEG_BIN" bench "${args[@]}" --json --device-bandwidth >"$OUT/bench.json" || status=1
python3 - "$OUT/bench.json" <<'EOF' || status=1
import json, sys
sys.path.insert(0, "scripts")
from perf_table import stage_bytes  # the floors of docs/performance.md
rows = json.load(open(sys.argv[1]))
stages = ["upload", "edges", "classify", "anneal", "learn", "readback", "total"]
print("size       fps      " + " ".join(f"{s:>9}" for s in stages) + "   B/px")
for r in rows:
    g = r["gpu_ms"]
    print(f"{r['size']:<10} {r['fps']:8.1f} " + " ".join(f"{g.get(s, 0):9.4f}" for s in stages)
          + f" {r['bytes_per_pixel']:6.2f}")
# Measured over floor at the device's own copy bandwidth (GB/s moved).
bw = rows[0].get("device_copy_gbps") if rows else None
if bw:
    print(f"measured / floor at the device copy bandwidth, {bw:.0f} GB/s moved:")
    print("size       " + " ".join(f"{s:>9}" for s in stages[:-1]) + "      all")
    for r in rows:
        g, npix = r["gpu_ms"], r["width"] * r["height"]
        b = stage_bytes(r["k"], r["k_max"], r.get("anneal_steps_per_dispatch", 4))
        floor = {s: b[s] * npix / (bw * 1e9) * 1e3 for s in b}
        cells = [f"{g.get(s, 0) / floor[s]:8.1f}x" for s in stages[:-1]]
        print(f"{r['size']:<10} " + " ".join(cells) + f" {g['total'] / sum(floor.values()):8.1f}x")
EOF
echo "== the portable annealing kernel (no subgroup shuffles) on the same device, for comparison"
timeout 90 "$RISKSEG_BIN" bench --no-subgroups --size 1920x1080 --frames 200 --json >"$OUT/bench_portable.json" || status=1
exit $status
