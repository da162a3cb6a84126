#!/usr/bin/env bash
# Writes the visibility pictures of docs/accuracy.md: slices of the light (and of V) with and without the cell
# visibility extension, on the built-in corridor and Cornell box. Output: docs/visibility-*.png
set -euo pipefail
root="$(cd "$(dirname "${BASH_SOURCE[0]}")/.." && pwd)"
out="${1:-$root/docs}"
mkdir -p "$out"
for scene in corridor cornell; do
  "$root/scripts/irvol" simulate "builtin:$scene" --converge 1e-4 --updates 4000 --sources lights --png "$out/visibility-$scene-off.png"
  "$root/scripts/irvol" simulate "builtin:$scene" --converge 1e-4 --updates 4000 --sources lights --visibility \
    --png "$out/visibility-$scene-on.png"
done
