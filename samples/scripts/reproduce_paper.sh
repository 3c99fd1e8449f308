#!/usr/bin/env bash
# Reproduces the seed paper's comparison (its Tables 1 and 2) with ctmesh:
#   MC reference (marching cubes of the binary mask, as in the paper), Fleishman bilateral mesh
#   denoising of it at 2 iterations (sigma_c = slice step), Laplacian smoothing of it at its best
#   iteration count, and ours (`ctmesh reconstruct`), each compared with the MC reference and,
#   on phantoms, with the analytic true surface.
# Cases: a vertebra phantom at the C1 spacing (0.352 x 0.352 x 0.5 mm) and at the scapula
# spacing (0.352 x 0.352 x 1.0 mm); then the real volumes of ../shared/data when present
# (thresholds from its SOURCES.md; compared with MC only, there is no truth: there the MC
# reference is grey-value MC of the same selection as ours, written by `ctmesh run`).
# "Best" Laplacian iteration count: the paper chose it visually (11 for C1, 17 for the
# scapula); here it is the count in LAPLACIAN_SWEEP with the lowest RMS distance to the true
# surface (phantoms), measured with the same sampling as the tables. Real volumes use the count
# chosen on the phantom with the nearest slice step. The paper's own counts (11 at 0.5 mm, 17 at
# 1.0 mm) are listed too, as a second Laplacian row.
# Also listed (not a method of the paper): grey-value MC, as a sub-voxel reference point.
#
# Usage: reproduce_paper.sh [OUTPUT_DIR]   (default out/paper at the repository root)
# Environment: CTMESH (the executable; default build/apps/ctmesh/ctmesh, built if missing),
#   LAPLACIAN_SWEEP (default "1 2 3 4 5 6 8 11 14 17 20"), SAMPLES_PER_MM2 (default 20),
#   SKIP_REAL=1 / SKIP_PHANTOMS=1 to skip the real volumes / the phantoms, LAPLACIAN_REAL=N to
#   set the Laplacian count of the real volumes (default: the phantom's best, else 17).
# Output: OUTPUT_DIR/<case>/table.md per case and OUTPUT_DIR/tables.md with all of them.
# A re-run reuses the intermediate files already in OUTPUT_DIR (delete it to start afresh).
set -euo pipefail
root=$(cd "$(dirname "${BASH_SOURCE[0]}")/../.." && pwd)
out=${1:-$root/out/paper}
ctmesh=${CTMESH:-${CTMESH_BUILD_DIR:-$root/build}/apps/ctmesh/ctmesh}
sweep=${LAPLACIAN_SWEEP:-"1 2 3 4 5 6 8 11 14 17 20"}
density=${SAMPLES_PER_MM2:-20}
data=${SHARED_DATA:-$root/../shared/data}
if [[ ! -x $ctmesh ]]; then bash "$root/samples/scripts/build.sh"; fi
mkdir -p "$out"
all="$out/tables.md"
: > "$all"

# The system Python when there is one (a pyenv shim costs seconds per call on a loaded machine).
py=$(command -v /usr/bin/python3 || command -v python3)
python3() { "$py" "$@"; }

have() { [[ -s $1 ]]; }  # reuse an output of an earlier run

json_get() {  # json_get FILE PYTHON_EXPRESSION_ON_j
  python3 -c "import json,sys; j=json.load(open(sys.argv[1])); print($2)" "$1"
}

# best_laplacian DIR MC TRUTH: runs the sweep, prints a Markdown table of it to DIR/sweep.md
# and the best count on stdout.
best_laplacian() {
  local dir=$1 mc=$2 truth=$3 best="" best_rms="" mc_volume
  have "$dir/mc_truth.json" ||
    "$ctmesh" compare "$mc" --truth "$truth" --samples-per-mm2 "$density" --quiet --report "$dir/mc_truth.json"
  mc_volume=$(json_get "$dir/mc_truth.json" "j['meshes'][0]['summary']['volume_mm3']")
  {
    echo "Laplacian (λ = 1, uniform) iteration sweep: distance to the true surface, $density samples/mm²."
    echo
    echo "| iterations | mean (mm) | RMS (mm) | volume change vs MC |"
    echo "|---:|---:|---:|---:|"
  } > "$dir/sweep.md"
  for n in $sweep; do
    have "$dir/lap_$n.stl" || "$ctmesh" smooth "$mc" --method laplacian --iterations "$n" -o "$dir/lap_$n.stl" --quiet
    have "$dir/lap_$n.json" || "$ctmesh" compare "$dir/lap_$n.stl" --truth "$truth" --samples-per-mm2 "$density" --quiet --report "$dir/lap_$n.json"
    local rms mean dv
    read -r rms mean dv < <(json_get "$dir/lap_$n.json" \
      "j['meshes'][0]['to_truth']['rms_mm'], j['meshes'][0]['to_truth']['mean_mm'], '%+.2f%%' % (100*(j['meshes'][0]['summary']['volume_mm3']/$mc_volume-1))")
    printf '| %s | %.4f | %.4f | %s |\n' "$n" "$mean" "$rms" "$dv" >> "$dir/sweep.md"
    if [[ -z $best ]] || python3 -c "import sys; sys.exit(0 if float(sys.argv[1]) < float(sys.argv[2]) else 1)" "$rms" "$best_rms"; then
      best=$n
      best_rms=$rms
    fi
  done
  echo "$best"
}

declare -A best_for_dz=()

phantom_case() {  # phantom_case NAME DZ PAPER_LAPLACIAN_ITERATIONS
  local name=$1 dz=$2 paper_n=$3 dir="$out/$1"
  mkdir -p "$dir"
  echo "== $name: vertebra phantom 0.352 x 0.352 x $dz mm" >&2
  have "$dir/vertebra.nrrd" || "$ctmesh" phantom --shape vertebra --spacing "0.352,0.352,$dz" --noise-hu 20 --rotate-deg 10 --seed 1 \
    -o "$dir/vertebra.nrrd" --quiet
  local truth="$dir/vertebra.json" thr=620  # midway between tissue 40 HU and bone 1200 HU
  have "$dir/mc.stl" || "$ctmesh" mc "$dir/vertebra.nrrd" --threshold $thr --binary -o "$dir/mc.stl" --quiet
  have "$dir/mc_grey.stl" || "$ctmesh" mc "$dir/vertebra.nrrd" --threshold $thr -o "$dir/mc_grey.stl" --quiet
  echo "   bilateral" >&2
  have "$dir/fleishman.stl" ||
    "$ctmesh" smooth "$dir/mc.stl" --method bilateral --iterations 2 --sigma-c-mm "$dz" -o "$dir/fleishman.stl" --report "$dir/fleishman_smooth.json" --quiet
  echo "   Laplacian sweep" >&2
  local best
  best=$(best_laplacian "$dir" "$dir/mc.stl" "$truth")
  best_for_dz[$dz]=$best
  cp "$dir/lap_$best.stl" "$dir/laplacian_best.stl"
  [[ -f $dir/lap_$paper_n.stl ]] ||
    "$ctmesh" smooth "$dir/mc.stl" --method laplacian --iterations "$paper_n" -o "$dir/lap_$paper_n.stl" --quiet
  cp "$dir/lap_$paper_n.stl" "$dir/laplacian_paper.stl"
  echo "   ours (reconstruct)" >&2
  have "$dir/ours.stl" ||
    "$ctmesh" reconstruct "$dir/vertebra.nrrd" --threshold $thr -o "$dir/ours.stl" --report "$dir/ours_reconstruct.json" \
    --quiet || echo "   (reconstruct exited $?: see $dir/ours_reconstruct.json)" >&2
  echo "   compare" >&2
  have "$dir/compare.json" || "$ctmesh" compare "$dir/fleishman.stl" "$dir/laplacian_best.stl" "$dir/laplacian_paper.stl" "$dir/ours.stl" \
    "$dir/mc_grey.stl" \
    --names "Fleishman (2 it.),Laplacian (best: $best it.),Laplacian (paper: $paper_n it.),ours,MC grey values" \
    --reference "$dir/mc.stl" --truth "$truth" --samples-per-mm2 "$density" --markdown -o "$dir/table.md" \
    --report "$dir/compare.json" --quiet
  {
    echo "### $name: vertebra phantom, 0.352 × 0.352 × $dz mm, 20 HU noise, threshold $thr HU"
    echo
    echo "MC reference = marching cubes of the binary mask (\`ctmesh mc --binary\`). Laplacian: best of"
    echo "the sweep below by RMS distance to the true surface ($best iterations), and the paper's count ($paper_n)."
    echo
    cat "$dir/table.md"
    echo
    cat "$dir/sweep.md"
    echo
  } >> "$all"
  python3 - "$dir/compare.json" "$name" <<'EOF'
import json, sys
j = json.load(open(sys.argv[1])); name = sys.argv[2]
rows = {m['name']: m for m in j['meshes']}
ours = rows['ours']; fl = [m for n, m in rows.items() if n.startswith('Fleishman')][0]
lap = [m for n, m in rows.items() if n.startswith('Laplacian (best')][0]
lap_paper = [m for n, m in rows.items() if n.startswith('Laplacian (paper')][0]
def t(m, k): return m['to_truth'][k]
checks = [
  ("ours mean distance to truth < Fleishman and Laplacian", t(ours,'mean_mm') < min(t(fl,'mean_mm'), t(lap,'mean_mm')),
   "%.4f vs %.4f / %.4f mm" % (t(ours,'mean_mm'), t(fl,'mean_mm'), t(lap,'mean_mm'))),
  ("ours RMS distance to truth < Fleishman and Laplacian", t(ours,'rms_mm') < min(t(fl,'rms_mm'), t(lap,'rms_mm')),
   "%.4f vs %.4f / %.4f mm" % (t(ours,'rms_mm'), t(fl,'rms_mm'), t(lap,'rms_mm'))),
  ("Laplacian shrinks the volume by > 1 % (vs MC)", lap['volume_change_vs_reference'] < -0.01,
   "%+.2f %%" % (100*lap['volume_change_vs_reference'])),
  ("(paper's iteration count) Laplacian shrinks the volume by > 1 % (vs MC)", lap_paper['volume_change_vs_reference'] < -0.01,
   "%+.2f %%" % (100*lap_paper['volume_change_vs_reference'])),
  ("(paper's iteration count) ours mean / RMS to truth < that Laplacian",
   t(ours,'mean_mm') < t(lap_paper,'mean_mm') and t(ours,'rms_mm') < t(lap_paper,'rms_mm'),
   "%.4f / %.4f vs %.4f / %.4f mm" % (t(ours,'mean_mm'), t(ours,'rms_mm'), t(lap_paper,'mean_mm'), t(lap_paper,'rms_mm'))),
  ("ours volume within 0.3 % of MC", abs(ours['volume_change_vs_reference']) <= 0.003,
   "%+.2f %%" % (100*ours['volume_change_vs_reference'])),
  ("ours highest mean radius ratio", all(ours['summary']['quality']['radius_ratio']['mean'] >= m['summary']['quality']['radius_ratio']['mean'] for m in j['meshes']),
   ", ".join("%s %.3f" % (m['name'], m['summary']['quality']['radius_ratio']['mean']) for m in j['meshes'])),
]
with open(sys.argv[1].replace('compare.json', 'targets.md'), 'w') as f:
  f.write("Targets (%s):\n\n" % name)
  for text, ok, fig in checks:
    line = "- %s: **%s** (%s)\n" % (text, "met" if ok else "MISSED", fig)
    f.write(line); sys.stderr.write("   " + line)
EOF
  cat "$dir/targets.md" >> "$all"
  echo >> "$all"
}

# real_case NAME INPUT THRESHOLD DZ
# Like for like: `ctmesh run --no-tetra` gives ours and its MC reference, marching cubes of the grey
# values restricted to the same selection (the bone inside the body, without the couch and the
# fragments the selection drops); the baselines smooth that MC mesh.
real_case() {
  local name=$1 input=$2 thr=$3 dz=$4 dir="$out/$1"
  mkdir -p "$dir"
  echo "== $name: $input at $thr" >&2
  local stem
  stem=$(basename "$input")
  stem=${stem%.gz}
  stem=${stem%.*}
  local status=0
  have "$dir/run/$stem.stl" || "$ctmesh" run "$input" --threshold "$thr" --out "$dir/run" --no-tetra --quiet \
    --report "$dir/run.json" || status=$?
  local mc="$dir/run/${stem}_mc.stl"
  if [[ ! -s $mc ]]; then
    echo "   ctmesh run failed on $name (exit $status); no table" >&2
    return 0
  fi
  have "$dir/fleishman.stl" ||
    "$ctmesh" smooth "$mc" --method bilateral --iterations 2 --sigma-c-mm "$dz" -o "$dir/fleishman.stl" --quiet
  # The Laplacian count chosen on the phantom with the nearest slice step (0.5 or 1.0 mm).
  local n=${best_for_dz[1.0]:-17}
  if python3 -c "import sys; sys.exit(0 if float(sys.argv[1]) < 0.75 else 1)" "$dz"; then n=${best_for_dz[0.5]:-11}; fi
  n=${LAPLACIAN_REAL:-$n}
  have "$dir/laplacian.stl" ||
    "$ctmesh" smooth "$mc" --method laplacian --iterations "$n" -o "$dir/laplacian.stl" --quiet
  local meshes=("$dir/fleishman.stl" "$dir/laplacian.stl") names="Fleishman (2 it.),Laplacian ($n it.)"
  if [[ -s $dir/run/$stem.stl ]]; then
    meshes+=("$dir/run/$stem.stl")
    names+=",ours"
  else
    echo "   ours failed the print gate on $name (exit $status); left out of its table" >&2
  fi
  "$ctmesh" compare "${meshes[@]}" --names "$names" --reference "$mc" --samples-per-mm2 "$density" \
    --markdown -o "$dir/table.md" --report "$dir/compare.json" --quiet
  {
    echo "### $name (real CT, threshold $thr, slice step $dz mm; reference: grey-value MC of the same selection)"
    echo
    cat "$dir/table.md"
    echo
  } >> "$all"
}

if [[ ${SKIP_PHANTOMS:-0} != 1 ]]; then
  phantom_case c1_spacing 0.5 11
  phantom_case scapula_spacing 1.0 17
fi

if [[ ${SKIP_REAL:-0} != 1 ]]; then
  [[ -f $data/vtk_headsq/headsq.nrrd ]] && real_case vtk_headsq "$data/vtk_headsq/headsq.nrrd" 1150 1.5
  [[ -d $data/totalseg_abdomen_dicom/dicom_uncompressed ]] &&
    real_case totalseg_abdomen "$data/totalseg_abdomen_dicom/dicom_uncompressed" 200 2.0
  if compgen -G "$data/lidc2_chest/*.nrrd" > /dev/null; then
    real_case lidc2_chest "$(ls "$data"/lidc2_chest/*.nrrd | head -1)" 120 2.5
  fi
fi
echo "tables in $all" >&2
