#!/usr/bin/env bash
# Installs what hexnav needs on a fresh Debian/Ubuntu machine (apt and pip),
# idempotently: run by ./run.sh and ./test.sh, safe to run again.
set -euo pipefail

debian_packages=(
  build-essential cmake ninja-build ccache pkg-config
  libeigen3-dev libembree-dev libtorch-dev catch2 libgeos-dev libcgal-dev
  librandom123-dev nlohmann-json3-dev libcli11-dev libbenchmark-dev libstb-dev
  clang libclang-rt-14-dev
  libopenblas0-pthread libgloo-dev
  # PyTorch 1.13 (CPU, for Debian's Python 3.11; bindings/tests/test_python_example.py links it for another 3.11):
  # beside libtorch-dev's libtorch1.13, about 30 packages, 28 MiB to download, 170 MiB installed (PyPI: 522 MiB+)
  python3-torch
)
python_packages=(nanobind scikit-build-core numpy pytest gymnasium matplotlib)

missing=()
for p in "${debian_packages[@]}"; do
  dpkg -s "$p" >/dev/null 2>&1 || missing+=("$p")
done
if ((${#missing[@]})); then
  echo "setup: installing Debian packages: ${missing[*]}"
  sudo_cmd=()
  [[ $(id -u) -eq 0 ]] || sudo_cmd=(sudo)
  "${sudo_cmd[@]}" apt-get update -q
  DEBIAN_FRONTEND=noninteractive "${sudo_cmd[@]}" apt-get install -y -q "${missing[@]}"
fi

if ! python3 -c 'import nanobind, numpy, pytest, gymnasium, scikit_build_core, matplotlib' 2>/dev/null; then
  echo "setup: installing Python packages: ${python_packages[*]}"
  python3 -m pip install -q "${python_packages[@]}"
fi
