#!/usr/bin/env bash
# Installs the Debian bookworm packages irvol needs to build, test and run: two OpenCL implementations (PoCL, and
# Mesa's rusticl, whose CPU device llvmpipe shows with RUSTICL_ENABLE=swrast), clang-14 and its compiler-rt
# for the libFuzzer targets (GCC's ASan and UBSan runtimes come with g++).
# Safe to run repeatedly: it only calls apt-get when something is missing.
set -euo pipefail

packages=(
  cmake ninja-build g++ make pkg-config
  ocl-icd-opencl-dev opencl-c-headers opencl-clhpp-headers pocl-opencl-icd mesa-opencl-icd clinfo
  libglm-dev libtinygltf-dev nlohmann-json3-dev libcli11-dev libstb-dev
  libgtest-dev python3 python3-numpy python3-matplotlib
  libopengl-dev libegl-dev libgl-dev libegl-mesa0 libgl1-mesa-dri libglx-mesa0
  libglfw3-dev libimgui-dev libtinyexr-dev xvfb xauth
  libembree-dev
  clang-14 libclang-rt-14-dev
)

missing=()
for p in "${packages[@]}"; do
  if ! dpkg-query -W -f='${Status}' "$p" 2>/dev/null | grep -q "install ok installed"; then
    missing+=("$p")
  fi
done

if [ ${#missing[@]} -eq 0 ]; then
  exit 0
fi

echo "irvol setup: installing missing packages: ${missing[*]}" >&2
if [ "$(id -u)" -ne 0 ]; then
  if command -v sudo >/dev/null 2>&1; then
    SUDO=sudo
  else
    echo "irvol setup: not root and no sudo; please install: ${missing[*]}" >&2
    exit 1
  fi
else
  SUDO=
fi
export DEBIAN_FRONTEND=noninteractive
$SUDO apt-get update -q >&2
$SUDO apt-get install -y -q --no-install-recommends "${missing[@]}" >&2
