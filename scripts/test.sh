#!/usr/bin/env bash
# Builds irvol and runs the whole test suite under CTest (PoCL is the OpenCL device on a machine without a GPU).
set -euo pipefail
root="$(cd "$(dirname "${BASH_SOURCE[0]}")/.." && pwd)"
"$root/scripts/build.sh"
cd "${IRVOL_BUILD_DIR:-$root/build}"
ctest --output-on-failure "$@"
