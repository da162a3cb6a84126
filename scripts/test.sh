#!/usr/bin/env bash
# The whole test suite, what CI runs (.ci/run):
#   1. the normal (Release) build in build/ and its CTest suite;
#   2. the sanitizer build (AddressSanitizer + UndefinedBehaviorSanitizer, GCC, CMakePresets.json "asan") in
#      build-asan/ and the same CTest suite in it;
#   3. a short bounded run of every libFuzzer target (scripts/fuzz.sh, clang-14, build-fuzz/).
# Arguments go to both CTest runs (e.g. -R cli_test). IRVOL_TEST_SANITIZE=0 or IRVOL_TEST_FUZZ=0 leaves a step out;
# IRVOL_FUZZ_SECONDS sets the fuzz run per target (default 5). IRVOL_BUILD_DIR, IRVOL_ASAN_BUILD_DIR and
# IRVOL_FUZZ_BUILD_DIR put the three builds elsewhere.
# Every GoogleTest case is its own CTest test; the last line counts them over both CTest runs, as CTest reported
# them (a case that skips itself, e.g. for want of ../shared or of a device, counts as skipped, not passed), plus
# one passed per fuzz target. A failing step ends the script there, with that line and a non-zero exit status.
set -euo pipefail
root="$(cd "$(dirname "${BASH_SOURCE[0]}")/.." && pwd)"
passed=0
failed=0
skipped=0
summary() { echo "test.sh: $passed passed, $failed failed, $skipped skipped"; }

# Runs CTest in DIR with the remaining arguments and adds its results to the counts, read from CTest's summary:
# "P% tests passed, F tests failed out of T" (T counts skipped tests, not disabled ones; F counts tests that did
# not run for want of their executable) and the "(Skipped)" and "(Disabled)" entries under "did not run".
run_ctest() {
  local dir="$1" log="$1/test.sh-ctest.log" status=0
  shift
  (cd "$dir" && ctest --output-on-failure "$@") 2>&1 | tee "$log" || status=$?
  local totals total=0 failures=0 skips disabled
  totals=$(sed -n 's/^[0-9]*% tests passed, \([0-9]*\) tests failed out of \([0-9]*\)$/\1 \2/p' "$log" | tail -n 1)
  [ -n "$totals" ] && read -r failures total <<< "$totals"
  skips=$(awk '/^The following tests did not run:/ {s = 1; next} s && /^$/ {s = 0} s && /\(Skipped\)$/ {n++}
               END {print n + 0}' "$log")
  disabled=$(awk '/^The following tests did not run:/ {s = 1; next} s && /^$/ {s = 0} s && /\(Disabled\)$/ {n++}
                  END {print n + 0}' "$log")
  passed=$((passed + total - failures - skips))
  failed=$((failed + failures))
  skipped=$((skipped + skips + disabled))
  if [ "$status" != 0 ] && [ "$failures" = 0 ]; then failed=$((failed + 1)); fi  # CTest itself failed
  if [ "$status" != 0 ]; then
    summary
    exit 1
  fi
}

"$root/scripts/build.sh"
build="${IRVOL_BUILD_DIR:-$root/build}"
run_ctest "$build" "$@"

if [ "${IRVOL_TEST_SANITIZE:-1}" != 0 ]; then
  asan="${IRVOL_ASAN_BUILD_DIR:-$root/build-asan}"
  if [ ! -f "$asan/CMakeCache.txt" ]; then
    (cd "$root" && cmake --preset asan -B "$asan" >&2)
  fi
  cmake --build "$asan" -j "$(nproc)" >&2
  # detect_leaks=0: PoCL (and the LLVM inside it) and Mesa keep allocations until exit that LeakSanitizer
  # reports as leaks of the process; they are not irvol's. Every other ASan check stays on, and UBSan halts on
  # its first finding (-fno-sanitize-recover=undefined), so any report fails the test that caused it.
  # (The fuzz targets, which run no OpenCL, keep leak detection on.)
  ASAN_OPTIONS="${ASAN_OPTIONS:-detect_leaks=0:abort_on_error=1}" \
    UBSAN_OPTIONS="${UBSAN_OPTIONS:-print_stacktrace=1:halt_on_error=1}" run_ctest "$asan" "$@"
fi

if [ "${IRVOL_TEST_FUZZ:-1}" != 0 ]; then
  if "$root/scripts/fuzz.sh" "${IRVOL_FUZZ_SECONDS:-5}"; then
    passed=$((passed + 2))  # the two fuzz targets, each a bounded run without findings
  else
    failed=$((failed + 1))  # one or both fuzz targets: fuzz.sh says which
    summary
    exit 1
  fi
fi
summary
