#!/usr/bin/env bash
# Configures and builds ctmesh (Release) into ${CTMESH_BUILD_DIR:-build} at the repository root.
set -euo pipefail
root=$(cd "$(dirname "${BASH_SOURCE[0]}")/../.." && pwd)
build=${CTMESH_BUILD_DIR:-$root/build}
launcher=()
if command -v ccache >/dev/null 2>&1; then  # rebuilds of a fresh clone take ~1 min instead of ~10
  launcher=(-DCMAKE_CXX_COMPILER_LAUNCHER=ccache -DCMAKE_C_COMPILER_LAUNCHER=ccache)
fi
cmake -S "$root" -B "$build" -G Ninja -DCMAKE_BUILD_TYPE=Release "${launcher[@]}" "$@" >/dev/null
ninja -C "$build" -j"$(nproc)"
