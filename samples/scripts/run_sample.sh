#!/usr/bin/env bash
# The README's main-job command: installs what is missing, builds ctmesh, makes a
# vertebra phantom (0.352 x 0.352 x 1.0 mm, 20 HU noise, rotated), and runs the main
# job on it with `ctmesh run`: reconstruction, quality gates, print/view exports,
# tetrahedral FE mesh, comparison with the marching-cubes reference and the HTML report.
# Usage: run_sample.sh [OUTPUT_DIR]   (default: out/sample at the repository root)
set -euo pipefail
root=$(cd "$(dirname "${BASH_SOURCE[0]}")/../.." && pwd)
out=${1:-$root/out/sample}
bash "$root/samples/scripts/install_deps.sh" build
bash "$root/samples/scripts/build.sh"
ctmesh=${CTMESH_BUILD_DIR:-$root/build}/apps/ctmesh/ctmesh
mkdir -p "$out"

echo "== phantom" >&2
"$ctmesh" phantom --shape vertebra --spacing 0.352,0.352,1.0 --noise-hu 20 --rotate-deg 10 --seed 1 \
  -o "$out/vertebra.nrrd"
"$ctmesh" info "$out/vertebra.nrrd"
echo "== ctmesh run" >&2
# The whole job in one command: reconstruction, print and fem gates, STL + 3MF + GLB,
# TetGen, INP + VTU (C3D10), comparison with marching cubes and report.html.
"$ctmesh" run "$out/vertebra.nrrd" --threshold 620 --out "$out/vertebra" --report "$out/run_report.json"
echo "outputs in $out/vertebra" >&2
