#!/usr/bin/env bash
# Makes the pictures the README shows (docs/images/): the sample run's renders and histograms,
# written by `ctmesh report --images` from the outputs of run_sample.sh.
#   readme_pictures.sh [SAMPLE_OUT]   (default out/sample; runs run_sample.sh first when missing)
set -euo pipefail
root=$(cd "$(dirname "${BASH_SOURCE[0]}")/../.." && pwd)
out=${1:-$root/out/sample}
ctmesh=${CTMESH_BUILD_DIR:-$root/build}/apps/ctmesh/ctmesh
[[ -s $out/vertebra/vertebra.stl ]] || bash "$root/samples/scripts/run_sample.sh" "$out"
rm -rf "$root/docs/images"
"$ctmesh" report "$out/vertebra/vertebra.stl" --reference "$out/vertebra/vertebra_mc.stl" \
  --views anterior,left --size 320 --images "$root/docs/images" -o "$out/readme_report.html" --quiet
ls "$root/docs/images"
