#!/usr/bin/env bash
# The whole test suite, what CI runs (.ci/run):
#   1. the normal (Release) build in build/ and its CTest suite;
#   2. the sanitizer build (AddressSanitizer + UndefinedBehaviorSanitizer, GCC, CMakePresets.json "asan") in
#      build-asan/ and the same CTest suite in it;
#   3. a short bounded run of every libFuzzer target (scripts/fuzz.sh, clang-14, build-fuzz/).
# Arguments go to both CTest runs (e.g. -R cli_test). IRVOL_TEST_SANITIZE=0 or IRVOL_TEST_FUZZ=0 leaves a step out;
# IRVOL_FUZZ_SECONDS sets the fuzz run per target (default 5).
set -euo pipefail
root="$(cd "$(dirname "${BASH_SOURCE[0]}")/.." && pwd)"
"$root/scripts/build.sh"
build="${IRVOL_BUILD_DIR:-$root/build}"
(cd "$build" && ctest --output-on-failure "$@")
# Each step stops the script on a failure (set -e), so reaching the end means every count below passed.
count_tests() { (cd "$1" && ctest -N "${@:2}" | sed -n 's/^Total Tests: //p'); }
passed=$(count_tests "$build" "$@")

if [ "${IRVOL_TEST_SANITIZE:-1}" != 0 ]; then
  asan="$root/build-asan"
  if [ ! -f "$asan/CMakeCache.txt" ]; then
    (cd "$root" && cmake --preset asan >&2)
  fi
  cmake --build "$asan" -j "$(nproc)" >&2
  # detect_leaks=0: PoCL (and the LLVM inside it) and Mesa keep allocations until exit that LeakSanitizer
  # reports as leaks of the process; they are not irvol's. Every other ASan check stays on, and UBSan halts on
  # its first finding (-fno-sanitize-recover=undefined), so any report fails the test that caused it.
  # (The fuzz targets, which run no OpenCL, keep leak detection on.)
  (cd "$asan" && ASAN_OPTIONS="${ASAN_OPTIONS:-detect_leaks=0:abort_on_error=1}" \
     UBSAN_OPTIONS="${UBSAN_OPTIONS:-print_stacktrace=1:halt_on_error=1}" ctest --output-on-failure "$@")
  passed=$((passed + $(count_tests "$asan" "$@")))
fi

if [ "${IRVOL_TEST_FUZZ:-1}" != 0 ]; then
  "$root/scripts/fuzz.sh" "${IRVOL_FUZZ_SECONDS:-5}"
  passed=$((passed + 2))  # the two fuzz targets, each a bounded run without findings
fi
echo "test.sh: $passed passed, 0 failed"
