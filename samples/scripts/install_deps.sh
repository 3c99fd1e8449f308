#!/usr/bin/env bash
# Installs the Debian 12 packages ctmesh needs, skipping what is already there.
# Usage: install_deps.sh [build|test]   (test adds the external clients the tests drive)
# Idempotent: when every package is present it does not call apt-get at all.
set -euo pipefail

build_packages=(
  build-essential cmake ninja-build pkg-config
  libeigen3-dev libopenmesh-dev libnanoflann-dev libopencv-dev libtinygltf-dev
  libtet1.5-dev libgdcm-dev zlib1g-dev libzip-dev libtbb-dev
  libcli11-dev nlohmann-json3-dev libgtest-dev
)
# Real consumers of our outputs, used by the tests (../shared/data/CLIENTS.md).
client_packages=(admesh tetgen calculix-ccx prusa-slicer gmsh python3-meshio lib3mf-dev chromium)
# The sanitizer build and the fuzz targets of the test command (tests/run_tests.sh).
client_packages+=(clang libclang-rt-14-dev llvm)

want=("${build_packages[@]}")
if [[ "${1:-build}" == "test" ]]; then
  want+=("${client_packages[@]}")
  # Node.js + npm for the Khronos glTF validator (npm package); keep a Node.js that is already there.
  if ! command -v npm >/dev/null 2>&1; then want+=(nodejs npm); fi
fi

missing=()
for p in "${want[@]}"; do
  if ! dpkg-query -W -f='${Status}' "$p" 2>/dev/null | grep -q "install ok installed"; then
    missing+=("$p")
  fi
done

if (( ${#missing[@]} )); then
  echo "install_deps: installing ${missing[*]}" >&2
  sudo_cmd=()
  if [[ $(id -u) -ne 0 ]]; then sudo_cmd=(sudo); fi
  export DEBIAN_FRONTEND=noninteractive
  "${sudo_cmd[@]}" apt-get update -q
  "${sudo_cmd[@]}" apt-get install -y -q --no-install-recommends "${missing[@]}"
else
  echo "install_deps: all ${#want[@]} packages present" >&2
fi
