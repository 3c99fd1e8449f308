#!/usr/bin/env bash
# The README's test command: installs what is missing (Debian packages, the clients the
# tests drive), builds everything and runs every test with ctest. Then it builds the tests and
# the fuzz targets a second time with clang, AddressSanitizer and UndefinedBehaviorSanitizer
# (every report is fatal), runs the whole suite again under them and gives every fuzz target a
# short run from its seeds and the checked-in regression inputs.
# Time on the 2 cores here (2026-12-21, ccache warm, beside ../shared, fresh clone at a199159):
# 15.3 min in all; Release suite 180 s, sanitizer suite 496 s (TetGen on the LIDC2
# reconstruction runs in the Release pass only; the repair's rounds on headsq and
# TotalSegmentator are most of the rest), fuzz 10 targets x 16-17 s. Without ccache (a clone
# outside /work, ccache's base_dir) add ~8 min per build.
# Environment: CTMESH_BUILD_DIR (default build/), CTMESH_SAN_BUILD_DIR (default build-san/),
# CTMESH_SANITIZE_TESTS=0 skips the sanitizer half (a quick local run; CI runs both),
# CTMESH_FUZZ_SECONDS (per target, default 15).
set -euo pipefail
root=$(cd "$(dirname "${BASH_SOURCE[0]}")/.." && pwd)
bash "$root/samples/scripts/install_deps.sh" test
bash "$root/samples/scripts/build.sh"
build=${CTMESH_BUILD_DIR:-$root/build}
(cd "$build" && ctest --output-on-failure -j"$(nproc)" --timeout 1200)

[[ "${CTMESH_SANITIZE_TESTS:-1}" == 0 ]] && exit 0
san=${CTMESH_SAN_BUILD_DIR:-$root/build-san}
launcher=()
if command -v ccache >/dev/null 2>&1; then
  launcher=(-DCMAKE_CXX_COMPILER_LAUNCHER=ccache -DCMAKE_C_COMPILER_LAUNCHER=ccache)
fi
# -O2 without -g: reports still name every function (frame pointers kept), and the suite runs
# in ~20 min instead of ~40 at -O1 (*measured*: the headsq reconstruction 216 s -> 80 s).
cmake -S "$root" -B "$san" -G Ninja -DCMAKE_BUILD_TYPE=Release \
  -DCMAKE_C_COMPILER=clang -DCMAKE_CXX_COMPILER=clang++ \
  -DCMAKE_CXX_FLAGS_RELEASE="-O2 -DNDEBUG" -DCMAKE_C_FLAGS_RELEASE="-O2 -DNDEBUG" \
  -DCTMESH_SANITIZE=ON -DCTMESH_FUZZ=ON "${launcher[@]}" >/dev/null
ninja -C "$san" -j"$(nproc)"
supp=$root/tests/sanitizer.supp
# Single allocations above 2 GiB fail (bad_alloc) instead of being made: what a lying file header asks of
# GDCM inside the DICOM reader's isolated child (the release build bounds that child with RLIMIT_AS).
export ASAN_OPTIONS="detect_leaks=1:abort_on_error=0:detect_stack_use_after_return=0:allocator_may_return_null=1:max_allocation_size_mb=2048:suppressions=$supp"
export LSAN_OPTIONS="suppressions=$root/tests/lsan.supp:print_suppressions=0"
export UBSAN_OPTIONS="print_stacktrace=1:halt_on_error=1:suppressions=$root/tests/ubsan.supp"
(cd "$san" && ctest --output-on-failure -j"$(nproc)" --timeout 1200)
bash "$root/fuzz/run_fuzz.sh" "$san" "${CTMESH_FUZZ_SECONDS:-15}"
