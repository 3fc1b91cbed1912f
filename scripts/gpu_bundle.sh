#!/usr/bin/env bash
# Builds here what scripts/gpu.sh needs on a GPU machine that has no Rust
# toolchain, no network and perhaps no Vulkan loader (the `device` tool's
# machines: a CUDA image, nothing outside reachable), into .gpu/ (ignored
# by git; the device call carries it):
#   .gpu/bin/riskseg                    the release binary
#   .gpu/bin/{stages,coherence,io,sequence}
#                                       the test binaries of tests/stages.rs,
#                                       tests/coherence.rs, tests/io.rs and
#                                       tests/sequence.rs (release)
#   .gpu/deb/*.deb                      Debian 12's Vulkan loader, the GL
#                                       dispatch libraries NVIDIA's Vulkan
#                                       driver links to (the device tool's
#                                       notes list them) and the Khronos
#                                       validation layer (the tests run
#                                       under it)
#   .gpu/commit                         the commit they were built from
# The binaries load libvulkan at run time and need glibc 2.36 or newer.
#
#   scripts/gpu_bundle.sh
#   then, through the device tool:  command "bash scripts/gpu.sh", carry [".gpu"]
set -euo pipefail
cd "$(dirname "$0")/.."
B=.gpu
rm -rf "$B"
mkdir -p "$B/bin" "$B/deb"

# The command-line tool is the workspace member cli/ (package riskseg-cli);
# the tests are the library's (package riskseg).
cargo build --release --quiet -p riskseg-cli
cp target/release/riskseg "$B/bin/"
# The test executables, named by cargo's JSON messages.
cargo test --release -p riskseg --no-run --test stages --test coherence --test io --test sequence --message-format=json 2>/dev/null |
    python3 -c '
import json, shutil, sys
for line in sys.stdin:
    m = json.loads(line)
    if m.get("reason") == "compiler-artifact" and m.get("executable") and m["target"]["kind"] == ["test"]:
        shutil.copy(m["executable"], sys.argv[1] + "/" + m["target"]["name"])
' "$B/bin"
for t in stages coherence io sequence; do
    [ -x "$B/bin/$t" ] || { echo "gpu_bundle: no test binary for $t" >&2; exit 1; }
done

# apt-get download writes into the current folder; as root it warns that
# the _apt user cannot write there, which is harmless.
(cd "$B/deb" && apt-get download libvulkan1 libegl1 libglvnd0 libopengl0 libgl1 libglx0 libgles2 \
    vulkan-validationlayers 2>&1 | grep -v "^W: Download is performed unsandboxed" || true)
ls "$B"/deb/libvulkan1_*.deb "$B"/deb/vulkan-validationlayers_*.deb >/dev/null

echo "$(git rev-parse --short HEAD)$(git diff --quiet HEAD -- src glsl cli build.rs Cargo.toml tests/stages.rs tests/coherence.rs tests/io.rs tests/sequence.rs || echo +dirty)" >"$B/commit"
du -sh "$B"
echo "gpu_bundle: $B ready ($(cat "$B/commit")); carry it to the device and run scripts/gpu.sh"
