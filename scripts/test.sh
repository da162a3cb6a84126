#!/usr/bin/env bash
# The whole test suite, what CI runs (.ci/run):
#   1. the normal (Release) build in build/ and its CTest suite, every case on every OpenCL device present;
#   2. the sanitizer build (AddressSanitizer + UndefinedBehaviorSanitizer, GCC, CMakePresets.json "asan") in
#      build-asan/ and its CTest suite: the same cases on PoCL only, less the few that docs/robustness.md lists
#      (their host code runs under the sanitizers in other cases);
#   3. a short bounded run of every libFuzzer target (scripts/fuzz.sh, clang-14, build-fuzz/).
# Both CTest runs use every core (ctest -j, IRVOL_TEST_JOBS to change it): the cases of one executable share its
# PoCL kernel cache and so run one after another (RESOURCE_LOCK), different executables side by side.
# Arguments go to both CTest runs (e.g. -R cli_test). IRVOL_TEST_SANITIZE=0 or IRVOL_TEST_FUZZ=0 leaves a step out;
# IRVOL_FUZZ_SECONDS sets the fuzz run per target (default 5). IRVOL_BUILD_DIR, IRVOL_ASAN_BUILD_DIR and
# IRVOL_FUZZ_BUILD_DIR put the three builds elsewhere.
# Every GoogleTest case is its own CTest test; the last line counts them over both CTest runs, as CTest reported
# them (a case that skips itself, e.g. for want of ../shared or of a device, counts as skipped, not passed), plus
# one passed per fuzz target. Before it come the wall time of each step and the ten slowest tests of each suite
# (docs/robustness.md: the budget). A failing step ends the script there, with those lines and a non-zero exit.
set -euo pipefail
root="$(cd "$(dirname "${BASH_SOURCE[0]}")/.." && pwd)"
jobs="${IRVOL_TEST_JOBS:-$(nproc)}"
passed=0
failed=0
skipped=0
started=$(date +%s)
step_lines=()
slowest_lines=()

# Runs a step: NAME COMMAND...; its wall time goes into the report, whatever its exit status.
step() {
  local name="$1" t0 status=0
  shift
  t0=$(date +%s)
  "$@" || status=$?
  step_lines+=("$(printf '  %-18s %5d s' "$name" $(($(date +%s) - t0)))")
  return "$status"
}

report() {
  echo "test.sh: wall time of each step:"
  local line
  for line in "${step_lines[@]}"; do echo "$line"; done
  printf '  %-18s %5d s\n' "total" $(($(date +%s) - started))
  for line in "${slowest_lines[@]}"; do echo "$line"; done
}
summary() {
  report
  echo "test.sh: $passed passed, $failed failed, $skipped skipped"
}

# The ten slowest tests of a CTest log ("N/M Test #K: NAME ....   Passed   12.34 sec"), for the report.
slowest() {
  local title="$1" log="$2"
  slowest_lines+=("test.sh: the ten slowest tests of the $title:")
  local line
  while IFS= read -r line; do slowest_lines+=("$line"); done < <(
    sed -n 's/^ *[0-9]*\/[0-9]* *Test *#[0-9]*: \([^ ]*\) .* \([0-9.]*\) sec$/\2 \1/p' "$log" | sort -rn | head -n 10 |
      awk '{printf "  %8.1f s  %s\n", $1, $2}')
}

# Runs CTest in DIR with the remaining arguments and adds its results to the counts, read from CTest's summary:
# "P% tests passed, F tests failed out of T" (T counts skipped tests, not disabled ones; F counts tests that did
# not run for want of their executable) and the "(Skipped)" and "(Disabled)" entries under "did not run".
run_ctest() {
  local dir="$1" title="$2" log="$1/test.sh-ctest.log" status=0
  shift 2
  # OMP_WAIT_POLICY: OpenMP's threads (radiosity, the benchmark's peer) wait for work without spinning, leaving the
  # cores to the test beside them.
  (cd "$dir" && OMP_WAIT_POLICY="${OMP_WAIT_POLICY:-PASSIVE}" ctest --output-on-failure -j "$jobs" "$@") 2>&1 |
    tee "$log" || status=$?
  slowest "$title" "$log"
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
  return "$status"
}

fail() {
  failed=$((failed + ${1:-0}))
  summary
  exit 1
}

step "build" "$root/scripts/build.sh" || fail 1
build="${IRVOL_BUILD_DIR:-$root/build}"
step "Release suite" run_ctest "$build" "Release suite" "$@" || fail

if [ "${IRVOL_TEST_SANITIZE:-1}" != 0 ]; then
  asan="${IRVOL_ASAN_BUILD_DIR:-$root/build-asan}"
  build_asan() {
    if [ ! -f "$asan/CMakeCache.txt" ]; then
      (cd "$root" && cmake --preset asan -B "$asan" >&2) || return 1
    fi
    cmake --build "$asan" -j "$(nproc)" >&2
  }
  step "sanitizer build" build_asan || fail 1
  # detect_leaks=0: PoCL (and the LLVM inside it) and Mesa keep allocations until exit that LeakSanitizer
  # reports as leaks of the process; they are not irvol's. Every other ASan check stays on, and UBSan halts on
  # its first finding (-fno-sanitize-recover=undefined), so any report fails the test that caused it.
  # (The fuzz targets, which run no OpenCL, keep leak detection on: these settings hold for this step alone.)
  ASAN_OPTIONS="${ASAN_OPTIONS:-detect_leaks=0:abort_on_error=1}" \
    UBSAN_OPTIONS="${UBSAN_OPTIONS:-print_stacktrace=1:halt_on_error=1}" \
    step "sanitizer suite" run_ctest "$asan" "sanitizer suite" "$@" || fail
fi

if [ "${IRVOL_TEST_FUZZ:-1}" != 0 ]; then
  # The two fuzz targets, each a bounded run without findings, count as passed; on a finding fuzz.sh says which.
  step "fuzz" "$root/scripts/fuzz.sh" "${IRVOL_FUZZ_SECONDS:-5}" || fail 1
  passed=$((passed + 2))
fi
summary
