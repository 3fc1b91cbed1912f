#!/usr/bin/env bash
# Installs the system packages riskseg builds and tests with (Debian 12):
# lavapipe (Mesa's CPU Vulkan driver) and the Vulkan loader and headers, the
# Khronos validation layer, shaderc/glslang/SPIRV-Tools for build.rs, a C
# compiler for the C API tests, valgrind, and pkg-config and binutils for
# scripts/install.sh and its test.
set -euo pipefail
export DEBIAN_FRONTEND=noninteractive
if [ "$(id -u)" = 0 ]; then SUDO=; else SUDO=sudo; fi
$SUDO apt-get update
$SUDO apt-get install -y --no-install-recommends \
    mesa-vulkan-drivers libvulkan1 libvulkan-dev vulkan-validationlayers \
    libshaderc-dev glslang-dev spirv-tools \
    gcc libc6-dev valgrind pkg-config binutils
