#!/usr/bin/env bash
# Installs every Debian package eto needs to build, test and run. Idempotent; run as root
# (or with sudo) on Debian 12. Does nothing when everything is already installed.
#   scripts/setup.sh           what building and running eto needs
#   scripts/setup.sh --tests   that, plus what the tests use (colmap, for the COLMAP export test)
set -euo pipefail

PACKAGES=(
  build-essential cmake ninja-build pkg-config git
  libtorch-dev libopenblas0-openmp libgloo-dev libdnnl-dev
  ocl-icd-opencl-dev  # oneDNN's CMake config looks for OpenCL (libdnnl-dev only recommends it)
  libopencv-dev opencv-doc
  libeigen3-dev
  libgtest-dev libgmock-dev
  libcli11-dev nlohmann-json3-dev libfmt-dev libspdlog-dev
  libsqlite3-dev libsqlitecpp-dev
  pybind11-dev python3-dev python3-numpy
)
if [ "${1:-}" = "--tests" ]; then
  PACKAGES+=(colmap clang-format python3-pytest python3-h5py python3-matplotlib)
fi

missing=()
for p in "${PACKAGES[@]}"; do
  if ! dpkg-query -W -f='${Status}' "$p" 2>/dev/null | grep -q "install ok installed"; then
    missing+=("$p")
  fi
done

if [ ${#missing[@]} -eq 0 ]; then
  exit 0
fi

SUDO=""
if [ "$(id -u)" -ne 0 ]; then
  if command -v sudo >/dev/null 2>&1; then SUDO="sudo"; else
    echo "setup: these packages are missing and installing them needs root: ${missing[*]}" >&2
    exit 1
  fi
fi

echo "setup: installing ${missing[*]}" >&2
export DEBIAN_FRONTEND=noninteractive
$SUDO apt-get update -qq
$SUDO apt-get install -y -qq --no-install-recommends "${missing[@]}" >/dev/null
# OpenMP OpenBLAS: the reference BLAS is ~30x slower and pthread OpenBLAS fights torch's
# OpenMP threads (docs/ARCHITECTURE.md, threads and memory).
if command -v update-alternatives >/dev/null 2>&1; then
  lib=$(update-alternatives --list libblas.so.3-x86_64-linux-gnu 2>/dev/null | grep openblas-openmp | head -n1 || true)
  if [ -n "$lib" ]; then $SUDO update-alternatives --set libblas.so.3-x86_64-linux-gnu "$lib" >/dev/null; fi
  lib=$(update-alternatives --list liblapack.so.3-x86_64-linux-gnu 2>/dev/null | grep openblas-openmp | head -n1 || true)
  if [ -n "$lib" ]; then $SUDO update-alternatives --set liblapack.so.3-x86_64-linux-gnu "$lib" >/dev/null; fi
fi
