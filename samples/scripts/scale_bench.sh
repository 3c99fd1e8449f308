#!/usr/bin/env bash
# Issue 26's scaling benchmark: `ctmesh reconstruct` against the Slicer-style VTK pipeline
# (samples/scripts/slicer_pipeline.py) on the same volumes, RUNS times each (default 3), one
# run at a time; prints per run the wall time and peak RSS of each whole process, then the
# medians, the ratio ctmesh / VTK, the output triangles and the seconds per 1000 triangles.
#
#   bash samples/scripts/scale_bench.sh [CASE...]
#
# CASE: parts1 | parts2 | parts4 (45 / 90 / 180 vertebra-like parts in 512 x 512 x 300 at
# 0.352 x 0.352 x 0.5 mm, threshold 620; made with `ctmesh phantom --parts`, seed 3), head
# (philips_head_phantom/dicom_1mm at 400 HU, --psf-sigma-mm 0), or a path VOLUME:THRESHOLD.
# Default: parts1 parts4.
# Environment: CTMESH (default build/apps/ctmesh/ctmesh), PYTHON (default /usr/bin/python3, the
# interpreter python3-vtk9 installs into), RUNS, WORK (scratch folder, default a new temp dir),
# CTMESH_ARGS (extra reconstruct options).
set -euo pipefail
root=$(cd "$(dirname "${BASH_SOURCE[0]}")/../.." && pwd)
ctmesh=${CTMESH:-$root/build/apps/ctmesh/ctmesh}
python=${PYTHON:-/usr/bin/python3}
runs=${RUNS:-3}
data=${CTMESH_DATA:-$root/../shared/data}
work=${WORK:-$(mktemp -d)}
mkdir -p "$work"
[[ -x $ctmesh ]] || { echo "no ctmesh at $ctmesh (build first or set CTMESH)" >&2; exit 2; }
"$python" -c 'from vtkmodules.vtkIOImage import vtkNrrdReader' 2>/dev/null ||
  { echo "$python has no VTK (apt-get install python3-vtk9, or set PYTHON)" >&2; exit 2; }
cases=("$@")
[[ ${#cases[@]} -gt 0 ]] || cases=(parts1 parts4)

median() { sort -g | awk '{v[NR] = $1} END {print (NR % 2) ? v[(NR + 1) / 2] : (v[NR / 2] + v[NR / 2 + 1]) / 2}'; }

# run_timed LOG CMD...: runs CMD, appends "wall_s rss_mib" to LOG.
run_timed() {
  local log=$1
  shift
  /usr/bin/time -f '%e %M' -o "$work/time.txt" "$@" >"$work/cmd.out" 2>&1 || { cat "$work/cmd.out" >&2; return 1; }
  awk '{printf "%.2f %.0f\n", $1, $2 / 1024}' "$work/time.txt" >>"$log"
}

stl_triangles() { od -An -t u4 -j 80 -N 4 "$1" | tr -d ' '; }

for spec in "${cases[@]}"; do
  extra=()
  c=$spec
  case $spec in
    parts1|parts2|parts4)
      n=$((45 * ${c#parts}))
      vol=$work/$c.nrrd
      threshold=620
      if [[ ! -f $vol ]]; then
        "$ctmesh" phantom --shape vertebra --parts "$n" --dims 512,512,300 --spacing 0.352,0.352,0.5 \
          --supersample 2 --seed 3 --raw --quiet -o "$vol"
      fi
      ;;
    head)
      vol=$data/philips_head_phantom/dicom_1mm
      threshold=400
      extra=(--psf-sigma-mm 0)
      ;;
    *:*)
      vol=${spec%:*}
      threshold=${spec##*:}
      c=$(basename "$vol")
      c=${c%%.*}
      ;;
    *) echo "unknown case $c" >&2; exit 2 ;;
  esac
  [[ -e $vol ]] || { echo "$c: skipped, $vol not present"; continue; }
  : >"$work/$c.ctmesh"
  : >"$work/$c.vtk"
  for ((r = 1; r <= runs; ++r)); do
    # shellcheck disable=SC2086
    run_timed "$work/$c.ctmesh" "$ctmesh" reconstruct "$vol" --threshold "$threshold" "${extra[@]}" ${CTMESH_ARGS:-} \
      -o "$work/$c.ctmesh.stl" --quiet
    run_timed "$work/$c.vtk" "$python" "$root/samples/scripts/slicer_pipeline.py" "$vol" --threshold "$threshold" \
      -o "$work/$c.vtk.stl"
    echo "$c run $r: ctmesh $(tail -1 "$work/$c.ctmesh" | awk '{print $1 " s, " $2 " MiB"}'), vtk $(tail -1 "$work/$c.vtk" | awk '{print $1 " s, " $2 " MiB"}')"
  done
  tc=$(cut -d' ' -f1 "$work/$c.ctmesh" | median)
  tv=$(cut -d' ' -f1 "$work/$c.vtk" | median)
  mc=$(cut -d' ' -f2 "$work/$c.ctmesh" | median)
  mv=$(cut -d' ' -f2 "$work/$c.vtk" | median)
  nc=$(stl_triangles "$work/$c.ctmesh.stl")
  nv=$(stl_triangles "$work/$c.vtk.stl")
  awk -v c="$c" -v tc="$tc" -v tv="$tv" -v mc="$mc" -v mv="$mv" -v nc="$nc" -v nv="$nv" -v runs="$runs" 'BEGIN {
    printf "%s (median of %d): ctmesh %.2f s, %d MiB, %d triangles, %.4f s/1000 tri | vtk %.2f s, %d MiB, %d triangles, %.4f s/1000 tri | ratio %.2fx time, %.2fx RSS\n",
      c, runs, tc, mc, nc, 1000 * tc / nc, tv, mv, nv, 1000 * tv / nv, tc / tv, mc / mv }'
done
