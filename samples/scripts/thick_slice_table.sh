#!/usr/bin/env bash
# Issue #25's phantom table at thick slices: for sphere, torus, vertebra and the vault shell
# (several tilts) at 3 and 5 mm slices (20 HU noise, threshold 620 HU = midpoint of 40 / 1200),
# runs `ctmesh reconstruct`, `ctmesh mc` and the Slicer-style VTK pipeline, compares each mesh
# with the analytic truth and writes a Markdown table.
#
# usage: samples/scripts/thick_slice_table.sh [OUT_DIR] [CTMESH]
#   OUT_DIR  work directory (default /tmp/thick_slice_table); the table is OUT_DIR/table.md
#   CTMESH   the ctmesh binary (default build/apps/ctmesh/ctmesh)
# Environment: VAULT_TILTS (default "0 30 60 90"), STEPS (default "3 5"), PYTHON (/usr/bin/python3).
set -euo pipefail
here="$(cd "$(dirname "$0")" && pwd)"
out="${1:-/tmp/thick_slice_table}"
ct="${2:-build/apps/ctmesh/ctmesh}"
ct="$(cd "$(dirname "$ct")" && pwd)/$(basename "$ct")"
py="${PYTHON:-/usr/bin/python3}"
tilts="${VAULT_TILTS:-0 30 60 90}"
steps="${STEPS:-3 5}"
thr=620
mkdir -p "$out"
cd "$out"

rows="$out/rows.csv"
echo "case,step_mm,method,seconds,truth_genus,csv" > "$rows"

now() { date +%s.%N; }

# case_name phantom-args... ; in-plane spacing comes from $inplane
run_case() {
  local name="$1" step="$2" inplane="$3"
  shift 3
  local ph="${name}_${step}"
  "$ct" phantom "$@" --spacing "$inplane,$inplane,$step" --noise-hu 20 --margin-mm 3 -o "$ph.nrrd" -q
  local g
  g=$("$py" -c "import json,sys; print(json.load(open(sys.argv[1]))['truth']['genus'])" "$ph.json")
  local t0 t1
  t0=$(now); "$ct" reconstruct "$ph.nrrd" --threshold "$thr" -q -o "${ph}_reconstruct.ply"; t1=$(now)
  echo "$name,$step,reconstruct,$(echo "$t1 - $t0" | bc),$g,${ph}_reconstruct.csv" >> "$rows"
  t0=$(now); "$ct" mc "$ph.nrrd" --threshold "$thr" -q -o "${ph}_mc.ply"; t1=$(now)
  echo "$name,$step,mc,$(echo "$t1 - $t0" | bc),$g,${ph}_mc.csv" >> "$rows"
  t0=$(now); "$py" "$here/slicer_pipeline.py" "$ph.nrrd" --threshold "$thr" -o "${ph}_slicer.stl" > /dev/null; t1=$(now)
  echo "$name,$step,slicer,$(echo "$t1 - $t0" | bc),$g,${ph}_slicer.csv" >> "$rows"
  for m in reconstruct mc slicer; do
    local mesh="${ph}_$m.ply"
    [ "$m" = slicer ] && mesh="${ph}_$m.stl"
    "$ct" compare "$mesh" --truth "$ph.json" --names "$m" --samples-per-mm2 2 --csv -q -o "${ph}_$m.csv" > /dev/null
  done
}

for step in $steps; do
  run_case sphere "$step" 0.35 --shape sphere
  run_case torus "$step" 0.35 --shape torus
  run_case vertebra "$step" 0.35 --shape vertebra
  for tilt in $tilts; do
    run_case "vault_tilt$tilt" "$step" 0.5 --shape vault --tilt-deg "$tilt"
  done
done

# One Markdown row per (case, step, method), from the compare CSVs.
"$py" - "$rows" > "$out/table.md" <<'EOF'
import csv, sys
rows = list(csv.DictReader(open(sys.argv[1])))
print("| case | slice mm | method | mean mm | mean / step | RMS mm | max mm | volume vs truth | genus (truth) | components | time s |")
print("|---|---|---|---|---|---|---|---|---|---|---|")
for r in rows:
    c = next(csv.DictReader(open(r["csv"])))
    step = float(r["step_mm"])
    mean = float(c["truth_mean_mm"])
    ok_mean = "" if mean <= 0.15 * step else " ✗"
    dv = 100.0 * float(c["volume_change_vs_truth"])
    ok_v = "" if abs(dv) <= 1.0 else " ✗"
    ok_g = "" if c["genus"] == r["truth_genus"] and c["components"] == "1" else " ✗"
    print(f"| {r['case']} | {r['step_mm']} | {r['method']} | {mean:.3f} | {mean / step:.3f}{ok_mean} | "
          f"{float(c['truth_rms_mm']):.3f} | {float(c['truth_max_mm']):.2f} | {dv:+.2f} %{ok_v} | "
          f"{c['genus']} ({r['truth_genus']}){ok_g} | {c['components']} | {float(r['seconds']):.1f} |")
EOF
cat "$out/table.md"
