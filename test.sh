#!/usr/bin/env bash
# Every test: set-up, the CPU tests in a release build (CUDA compiled where
# nvcc exists, GPU tests skip without a device), the CPU tests again under
# AddressSanitizer + UndefinedBehaviorSanitizer, and the Python tests.
set -euo pipefail
cd "$(dirname "$0")"
./setup.sh

if [[ -x /usr/local/cuda/bin/nvcc ]]; then export PATH="/usr/local/cuda/bin:$PATH"; fi
jobs=${HEXNAV_JOBS:-$(nproc)}

cmake --preset ci
cmake --build --preset ci -j "$jobs"
ctest --preset ci -j "$jobs"

cmake --preset asan
cmake --build --preset asan -j "$jobs"
ASAN_OPTIONS=detect_leaks=1:abort_on_error=1 UBSAN_OPTIONS=print_stacktrace=1:halt_on_error=1 \
  ctest --preset asan -j "$jobs"

if [[ -d bindings/tests ]]; then
  PYTHONPATH="$PWD/build/ci/bindings" python3 -m pytest -q bindings/tests
fi
echo "test.sh: all tests passed"
