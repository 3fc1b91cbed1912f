#!/usr/bin/env bash
# Runs a command on the lavapipe of Debian 12's bookworm-backports (Mesa
# 25.0.7 on 2026-12-20) instead of the system's (22.3), without installing
# it (docs/performance.md, "Session 13: an AMD VM again, and a newer
# Mesa"). It downloads mesa-vulkan-drivers and the libdrm it needs from
# deb.debian.org, unpacks them into $DIR (default target/mesa-backports),
# writes an ICD manifest naming the unpacked driver, and runs the command
# with VK_ICD_FILENAMES and LD_LIBRARY_PATH pointing there. The packages
# are fetched once.
#
#   scripts/mesa_backports.sh target/release/riskseg devices
#   scripts/mesa_backports.sh scripts/perf.sh
#   INPUT=../shared/data/cdnet-highway WARMUP=200 scripts/ab.sh \
#       target/release/riskseg target/mesa-backports/riskseg 8 320x240 300
#
# (The last needs the wrapper target/mesa-backports/riskseg, written here:
# target/release/riskseg on the backports driver.)
set -euo pipefail
cd "$(dirname "$0")/.."
DIR=${DIR:-target/mesa-backports}
MIRROR=${MIRROR:-http://deb.debian.org/debian}
mkdir -p "$DIR"
DIR=$(cd "$DIR" && pwd)
if [ ! -f "$DIR/lvp_icd.json" ]; then
    curl -fsS "$MIRROR/dists/bookworm-backports/main/binary-amd64/Packages.xz" |
        xz -dc >"$DIR/Packages"
    # mesa-vulkan-drivers 25 needs libdrm2 and libdrm-amdgpu1 >= 2.4.121
    # (bookworm: 2.4.114); its libllvm15 is bookworm's.
    for p in mesa-vulkan-drivers libdrm2 libdrm-amdgpu1 libdrm-common; do
        f=$(awk -v P="$p" '$0 == "Package: " P { f = 1 } f && /^Filename:/ { print $2; exit }' "$DIR/Packages")
        [ -n "$f" ] || { echo "no $p in bookworm-backports" >&2; exit 1; }
        curl -fsS -o "$DIR/$(basename "$f")" "$MIRROR/$f"
        dpkg-deb -x "$DIR/$(basename "$f")" "$DIR/root"
    done
    lib="$DIR/root/usr/lib/x86_64-linux-gnu"
    cat >"$DIR/lvp_icd.json" <<EOF
{ "file_format_version": "1.0.0",
  "ICD": { "library_path": "$lib/libvulkan_lvp.so", "api_version": "1.4.305" } }
EOF
    cat >"$DIR/riskseg" <<EOF
#!/bin/sh
DIR="$DIR" exec "$(pwd)/scripts/mesa_backports.sh" "$(pwd)/target/release/riskseg" "\$@"
EOF
    chmod +x "$DIR/riskseg"
    awk '/^Package: mesa-vulkan-drivers$/ { f = 1 } f && /^Version:/ { print "mesa-vulkan-drivers " $2; exit }' "$DIR/Packages" >&2
fi
export VK_ICD_FILENAMES="$DIR/lvp_icd.json"
export LD_LIBRARY_PATH="$DIR/root/usr/lib/x86_64-linux-gnu${LD_LIBRARY_PATH:+:$LD_LIBRARY_PATH}"
exec "$@"
