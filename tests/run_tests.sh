#!/usr/bin/env bash
# The README's test command: installs what is missing (Debian packages, the clients the
# tests drive), builds everything and runs every test with ctest.
set -euo pipefail
root=$(cd "$(dirname "${BASH_SOURCE[0]}")/.." && pwd)
bash "$root/samples/scripts/install_deps.sh" test
bash "$root/samples/scripts/build.sh"
build=${CTMESH_BUILD_DIR:-$root/build}
cd "$build"
ctest --output-on-failure -j"$(nproc)" --timeout 1200
