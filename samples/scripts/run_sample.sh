#!/usr/bin/env bash
# The README's main-job command: installs what is missing, builds ctmesh, makes a
# vertebra phantom (0.352 x 0.352 x 1.0 mm, 20 HU noise, rotated), and runs the main
# job on it: marching-cubes reference, reconstruction, quality gate, tetrahedral FE mesh.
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
echo "== marching-cubes reference" >&2
"$ctmesh" mc "$out/vertebra.nrrd" --threshold 620 -o "$out/vertebra_mc.stl" --report "$out/mc_report.json"
echo "== reconstruction" >&2
"$ctmesh" reconstruct "$out/vertebra.nrrd" --threshold 620 -o "$out/vertebra.stl" --report "$out/reconstruct_report.json"
echo "== quality gate" >&2
"$ctmesh" check "$out/vertebra.stl" --profile print --report "$out/check_report.json"
echo "== tetrahedral mesh" >&2
"$ctmesh" tetra "$out/vertebra.stl" -o "$out/vertebra.inp" -o "$out/vertebra.vtu" --gate print \
  --report "$out/tetra_report.json"
echo "outputs in $out" >&2
