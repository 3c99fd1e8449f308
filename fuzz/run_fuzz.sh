#!/usr/bin/env bash
# Runs every libFuzzer target of a CTMESH_FUZZ build for a fixed time, two at a time at
# nice 19, and prints one line per target (seconds, executions, corpus, findings).
#
#   fuzz/run_fuzz.sh BUILD_DIR SECONDS_PER_TARGET [TARGET ...]
#
# Seeds come from ctmesh_fuzz_seeds (the project's writers; small DICOM slices cut from
# ../shared/data/totalseg_abdomen_dicom when present) plus the checked-in inputs of
# tests/fuzz_regressions/<target>/. The growing corpus, logs and crash/timeout artifacts
# stay in BUILD_DIR/fuzz_work/ (CTMESH_FUZZ_WORK). Exit status 1 when any target left an artifact.
# Environment: CTMESH_FUZZ_JOBS (parallel targets, default 2), CTMESH_FUZZ_RSS_MB (2048),
# CTMESH_FUZZ_TIMEOUT_S (per input, 10), CTMESH_FUZZ_WORK (work folder), CTMESH_FUZZ_BIN_DIR
# (where the fuzz_* executables are, default BUILD_DIR/fuzz), CTMESH_FUZZ_NICE (niceness, default 19), CTMESH_FUZZ_FORK=1 (keep going after a finding:
# libFuzzer's -fork=1 -ignore_crashes=1, so a long run collects every distinct finding).
set -euo pipefail
root=$(cd "$(dirname "${BASH_SOURCE[0]}")/.." && pwd)
build=$(cd "$1" && pwd)
seconds=$2
shift 2
targets=("$@")
if [ ${#targets[@]} -eq 0 ]; then
  targets=(nrrd nhdr metaimage nifti dicom image_stack stl ply obj off)
fi
jobs=${CTMESH_FUZZ_JOBS:-2}
work=${CTMESH_FUZZ_WORK:-$build/fuzz_work}
mkdir -p "$work"
series=$root/../shared/data/totalseg_abdomen_dicom/dicom_uncompressed
seeder=${CTMESH_FUZZ_SEEDER:-$build/fuzz/ctmesh_fuzz_seeds}
rm -rf "$work/seeds"
if [ -d "$series" ]; then
  "$seeder" "$work/seeds" "$series"
else
  "$seeder" "$work/seeds"
fi

run_one() {
  local t=$1
  local exe=${CTMESH_FUZZ_BIN_DIR:-$build/fuzz}/fuzz_$t
  mkdir -p "$work/corpus/$t" "$work/artifacts/$t" "$work/seeds/$t"
  local dirs=("$work/corpus/$t" "$work/seeds/$t")
  [ -d "$root/tests/fuzz_regressions/$t" ] && dirs+=("$root/tests/fuzz_regressions/$t")
  local fork=()
  [[ "${CTMESH_FUZZ_FORK:-0}" == 1 ]] && fork=(-fork=1 -ignore_crashes=1 -ignore_timeouts=1 -ignore_ooms=1)
  local start=$SECONDS
  # Exit status of a finding is non-zero; the summary below counts the artifacts instead.
  UBSAN_OPTIONS=print_stacktrace=1:halt_on_error=1 ASAN_OPTIONS=detect_leaks=1:abort_on_error=0:allocator_may_return_null=1:max_allocation_size_mb=1024 \
    nice -n "${CTMESH_FUZZ_NICE:-19}" "$exe" -max_total_time="$seconds" -rss_limit_mb="${CTMESH_FUZZ_RSS_MB:-2048}" \
      -timeout="${CTMESH_FUZZ_TIMEOUT_S:-10}" -print_final_stats=1 -max_len=65536 \
      -artifact_prefix="$work/artifacts/$t/" "${fork[@]}" "${dirs[@]}" >"$work/$t.log" 2>&1 || true
  local took=$((SECONDS - start))
  local execs corpus findings
  execs=$(grep -o 'stat::number_of_executed_units: *[0-9]*' "$work/$t.log" | grep -o '[0-9]*$' | tail -1)
  # fork mode prints "#<executions>: cov: ..." lines instead of the final stats
  [ -z "$execs" ] && execs=$(grep -o '^#[0-9]*: cov' "$work/$t.log" | tr -dc '0-9\n' | tail -1)
  corpus=$(find "$work/corpus/$t" -type f | wc -l)
  findings=$(find "$work/artifacts/$t" -type f | wc -l)
  printf '%-12s %5ss %10s execs %6s corpus files %3s findings\n' "$t" "$took" "${execs:-?}" "$corpus" "$findings"
}
export -f run_one
export build work seconds root
export CTMESH_FUZZ_NICE CTMESH_FUZZ_FORK CTMESH_FUZZ_RSS_MB CTMESH_FUZZ_TIMEOUT_S CTMESH_FUZZ_BIN_DIR

printf '%s\n' "${targets[@]}" | xargs -P "$jobs" -I{} bash -c 'run_one {}' | tee "$work/summary.txt"
if grep -qv ' 0 findings$' "$work/summary.txt"; then
  echo "fuzz: findings in $work/artifacts (logs: $work/<target>.log)" >&2
  exit 1
fi
