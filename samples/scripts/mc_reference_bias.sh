#!/usr/bin/env bash
# How far a surface can be from marching cubes while being right: phantoms imaged at the
# spacing, slice thickness, blur and noise of the real volumes in ../shared/data, where the
# true surface is known. For each case it runs `ctmesh reconstruct` (default options, as
# `ctmesh run` on the real volumes; and with `--psf-sigma-mm auto`), grey-value marching cubes
# of the same threshold (`ctmesh mc`, the reference `ctmesh run` compares with), and
# `ctmesh compare` of both against the truth and of ours against MC.
#
# The profiles (measured on the real volumes: spacing from the files, blur by
# pointcloud::estimate_psf, noise as the contours' relative noise and the bilateral filter's
# positional spread sigma-hat, both in `ctmesh reconstruct --report`):
#   totalseg-like: 0.977 x 0.977 x 2.0 mm, 3.0 mm thick slices, PSF 0.5 mm, 90 HU noise
#                  (relative noise 0.073-0.081 and sigma-hat 0.10-0.12 mm; TotalSegmentator's
#                  slab: 0.078 and 0.112 mm)
#   lidc2-like:    1.41 x 1.41 x 2.5 mm, 2.5 mm slices, PSF 0.7 mm, 20 HU noise (relative noise
#                  0.018; LIDC2: 0.016)
# Shapes: a vertebra (scaled 2 and 1.5: processes 3.8 and 2.9 mm thick, resolved at these
# pixels), a sphere (r 10 and 8 mm) and a torus (20 / 5 and 20 / 3 mm); seeds 1-3 (pose and
# noise).
#
# Usage: mc_reference_bias.sh [OUTPUT_DIR]   (default out/mc_reference_bias at the repository root)
# Environment: CTMESH (the executable; default build/apps/ctmesh/ctmesh, built if missing),
#   SEEDS (default "1 2 3"), SAMPLES_PER_MM2 (default 20).
# Output: OUTPUT_DIR/table.md (also printed). A re-run reuses the files already in OUTPUT_DIR.
set -euo pipefail
root=$(cd "$(dirname "${BASH_SOURCE[0]}")/../.." && pwd)
out=${1:-$root/out/mc_reference_bias}
ctmesh=${CTMESH:-${CTMESH_BUILD_DIR:-$root/build}/apps/ctmesh/ctmesh}
seeds=${SEEDS:-"1 2 3"}
density=${SAMPLES_PER_MM2:-20}
if [[ ! -x $ctmesh ]]; then bash "$root/samples/scripts/build.sh"; fi
mkdir -p "$out"
py=$(command -v /usr/bin/python3 || command -v python3)

# profile name | spacing | slice thickness | PSF sigma | noise | shape | shape options
cases=(
  "totalseg-like|0.977,0.977,2.0|3.0|0.5|90|vertebra|--scale 2"
  "totalseg-like|0.977,0.977,2.0|3.0|0.5|90|sphere|--radius-mm 10"
  "totalseg-like|0.977,0.977,2.0|3.0|0.5|90|torus|--major-radius-mm 20 --minor-radius-mm 5"
  "lidc2-like|1.41,1.41,2.5|2.5|0.7|20|vertebra|--scale 1.5"
  "lidc2-like|1.41,1.41,2.5|2.5|0.7|20|sphere|--radius-mm 8"
  "lidc2-like|1.41,1.41,2.5|2.5|0.7|20|torus|--major-radius-mm 20 --minor-radius-mm 3"
)
threshold=620  # midway between the phantoms' tissue (40 HU) and bone (1200 HU)

rows="$out/rows.jsonl"
: > "$rows"
for c in "${cases[@]}"; do
  IFS='|' read -r profile spacing thick psf noise shape shape_opts <<< "$c"
  for seed in $seeds; do
    base="$out/$profile-$shape-$seed"
    if [[ ! -f $base.nrrd ]]; then
      # shellcheck disable=SC2086  # shape_opts is a list of options
      "$ctmesh" phantom --shape "$shape" $shape_opts --seed "$seed" --spacing "$spacing" \
        --slice-thickness-mm "$thick" --psf-mm "$psf" --noise-hu "$noise" -o "$base.nrrd" --quiet
    fi
    [[ -f $base.mc.stl ]] || "$ctmesh" mc "$base.nrrd" -t "$threshold" -o "$base.mc.stl" --min-component-mm3 5 --quiet
    [[ -f $base.ours.stl ]] || "$ctmesh" reconstruct "$base.nrrd" -o "$base.ours.stl" --threshold "$threshold" \
      --report "$base.ours.json" --quiet
    [[ -f $base.auto.stl ]] || "$ctmesh" reconstruct "$base.nrrd" -o "$base.auto.stl" --threshold "$threshold" \
      --psf-sigma-mm auto --report "$base.auto.json" --quiet
    [[ -f $base.cmp.json ]] || "$ctmesh" compare "$base.ours.stl" "$base.auto.stl" "$base.mc.stl" \
      --reference "$base.mc.stl" --truth "$base.json" --no-symmetric --samples-per-mm2 "$density" \
      --quiet --report "$base.cmp.json"
    "$py" - "$base" "$profile" "$shape" "$seed" "$spacing" >> "$rows" <<'PY'
import json, sys
base, profile, shape, seed, spacing = sys.argv[1:]
cmp = json.load(open(base + '.cmp.json'))
rep = json.load(open(base + '.ours.json'))['reconstruct']
by = {}
for m in cmp['meshes']:
    if not m['is_reference']:
        by[m['name'].rsplit('.', 1)[-1]] = m
def row(m):
    t, r = m['to_truth'], m.get('to_reference', {})
    return {'truth_mean': t['mean_mm'], 'truth_signed': t['mean_signed_mm'], 'normal_deg': t['normal_rms_deg'],
            'vol_truth': m['volume_change_vs_truth'], 'to_mc_mean': r.get('mean_mm', 0.0),
            'vol_mc': m.get('volume_change_vs_reference', 0.0)}
print(json.dumps({'profile': profile, 'shape': shape, 'seed': int(seed), 'pixel_mm': float(spacing.split(',')[0]),
                  'sigma_hat_mm': rep['bilateral']['noise_mm'][0] if rep['bilateral']['noise_mm'] else None,
                  'relative_noise': rep['contours']['relative_noise'],
                  'ours': row(by['ours']), 'auto': row(by['auto']), 'mc': row(by['mc'])}))
PY
  done
done

"$py" - "$rows" > "$out/table.md" <<'PY'
import json, sys
rows = [json.loads(l) for l in open(sys.argv[1])]
print('| case | seed | noise: relative / sigma-hat (mm) | mesh | to truth: mean (signed) mm | normal RMS | volume vs truth | to MC: mean mm (px) | volume vs MC |')
print('|---|---|---|---|---|---|---|---|---|')
for r in rows:
    first = True
    for key, label in (('mc', 'MC (grey)'), ('ours', 'ours, default'), ('auto', 'ours, --psf-sigma-mm auto')):
        m = r[key]
        case = '%s %s' % (r['profile'], r['shape']) if first else ''
        num = lambda x: '—' if x is None else '%.3f' % x  # the report leaves out what it did not measure
        noise = '%s / %s' % (num(r['relative_noise']), num(r['sigma_hat_mm'])) if first else ''
        to_mc = '—' if key == 'mc' else '%.3f (%.3f)' % (m['to_mc_mean'], m['to_mc_mean'] / r['pixel_mm'])
        vol_mc = '—' if key == 'mc' else '%+.2f %%' % (100 * m['vol_mc'])
        print('| %s | %s | %s | %s | %.3f (%+.3f) | %.2f° | %+.2f %% | %s | %s |' % (
            case, r['seed'] if first else '', noise, label, m['truth_mean'], m['truth_signed'], m['normal_deg'],
            100 * m['vol_truth'], to_mc, vol_mc))
        first = False
PY
cat "$out/table.md"
