#!/usr/bin/env bash
# Installs missing packages, then configures (Release, Ninja: it compiles a target's sources while the libraries
# it links are still being built, which Make's generator does not) and builds irvol into build/ (or
# $IRVOL_BUILD_DIR); a build folder configured before keeps its generator.
# Arguments are CMake targets to build (default: everything, tests included).
set -euo pipefail
root="$(cd "$(dirname "${BASH_SOURCE[0]}")/.." && pwd)"
"$root/scripts/setup.sh"
build="${IRVOL_BUILD_DIR:-$root/build}"
if [ ! -f "$build/CMakeCache.txt" ]; then
  cmake -S "$root" -B "$build" -G Ninja -DCMAKE_BUILD_TYPE=Release >&2
fi
targets=()
for t in "$@"; do targets+=(--target "$t"); done
cmake --build "$build" -j "$(nproc)" "${targets[@]}" >&2
