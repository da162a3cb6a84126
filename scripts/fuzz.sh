#!/usr/bin/env bash
# Builds the libFuzzer targets (fuzz/) with clang-14, ASan and UBSan into build-fuzz/ and runs each for SECONDS
# (default 5) from its seed corpus:
#   fuzz_gltf     fuzz/corpus/gltf/ (small scenes of the repository's own, written by fuzz/corpus/make_gltf_seeds.py)
#                 plus every .gltf/.glb of ../shared/data/gltf-validator/ and ../shared/data/scenes/ where ../shared
#                 is present (said, and left out, when it is absent)
#   fuzz_options  fuzz/corpus/options/ (one argument per line after `irvol simulate`)
# New inputs libFuzzer finds are kept in build-fuzz/corpus/TARGET/ for the next run; a crash, leak, timeout or
# sanitizer report is written to build-fuzz/findings/TARGET/ and fails the script. Each run ends with libFuzzer's
# final statistics (executions, coverage).
# Usage: scripts/fuzz.sh [SECONDS] [TARGET...]   (IRVOL_FUZZ_BUILD_DIR builds elsewhere than build-fuzz/)
set -euo pipefail
root="$(cd "$(dirname "${BASH_SOURCE[0]}")/.." && pwd)"
"$root/scripts/setup.sh"
seconds="${1:-5}"
shift || true
targets=("$@")
[ ${#targets[@]} -eq 0 ] && targets=(fuzz_gltf fuzz_options)
build="${IRVOL_FUZZ_BUILD_DIR:-$root/build-fuzz}"
if [ ! -f "$build/CMakeCache.txt" ]; then
  (cd "$root" && cmake --preset fuzz -B "$build" >&2)
fi
cmake --build "$build" -j "$(nproc)" --target "${targets[@]}" >&2

seeds="$build/seeds"
rm -rf "$seeds"
mkdir -p "$seeds/fuzz_gltf" "$seeds/fuzz_options"
shared="$root/../shared/data"
if [ -d "$shared" ]; then
  n=0
  while IFS= read -r -d '' f; do
    n=$((n + 1))
    cp "$f" "$seeds/fuzz_gltf/$n-$(basename "$f")"
  done < <(find "$shared/gltf-validator" "$shared/scenes" -type f \( -name '*.gltf' -o -name '*.glb' \) -print0)
  echo "irvol fuzz: $n glTF seeds from $shared" >&2
else
  echo "irvol fuzz: $shared is absent; fuzz_gltf starts from fuzz/corpus/gltf only" >&2
fi
cp "$root"/fuzz/corpus/gltf/*.gltf "$root"/fuzz/corpus/gltf/*.glb "$seeds/fuzz_gltf/"
cp "$root"/fuzz/corpus/options/* "$seeds/fuzz_options/"
echo "irvol fuzz: $(ls "$root"/fuzz/corpus/gltf | wc -l) glTF and $(ls "$root"/fuzz/corpus/options | wc -l) options seeds" \
  "from fuzz/corpus/" >&2

# LeakSanitizer stays on here: the fuzz targets run no OpenCL.
export ASAN_OPTIONS="${ASAN_OPTIONS:-abort_on_error=1:detect_leaks=1}"
export UBSAN_OPTIONS="${UBSAN_OPTIONS:-print_stacktrace=1:halt_on_error=1}"
status=0
for t in "${targets[@]}"; do
  mkdir -p "$build/corpus/$t" "$build/findings/$t"
  echo "irvol fuzz: $t for ${seconds} s" >&2
  if ! "$build/fuzz/$t" "$build/corpus/$t" "$seeds/$t" -max_total_time="$seconds" -timeout=10 -rss_limit_mb=2048 \
       -max_len=262144 -print_final_stats=1 -artifact_prefix="$build/findings/$t/" 2> "$build/$t.log"; then
    status=1
    echo "irvol fuzz: $t FOUND A PROBLEM (input in $build/findings/$t/):" >&2
    tail -n 60 "$build/$t.log" >&2
  fi
  grep -E '^(#[0-9]+.*(DONE|INITED)|stat::)' "$build/$t.log" | sed "s/^/  $t: /" >&2 || true
done
exit $status
