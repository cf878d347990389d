#!/usr/bin/env bash
# Builds the GPU test and benchmark binaries here (the ci preset: sm_90,
# CUDA 13, Release) into .prebuilt/, to be carried to the GPU machine with
# .devdeps: there `BUILD_DIR=.prebuilt perf/device-run.sh tests bench sanitize`
# runs them with no compile step. They need glibc >= this machine's and the
# libraries that .devdeps/env.sh puts on the loader path.
set -euo pipefail
cd "$(dirname "$0")/.."
build=build/ci  # the ci preset (Release, sm_90) shares its objects with the test build
cmake --preset ci -DHEXNAV_BENCHMARKS=ON >/dev/null
cmake --build "$build" --target hexnav_gpu_tests hexnav_bench
rm -rf .prebuilt && mkdir -p .prebuilt/tests .prebuilt/perf
cp "$build/tests/hexnav_gpu_tests" .prebuilt/tests/
cp "$build/perf/hexnav_bench" .prebuilt/perf/
echo "$(git rev-parse --short HEAD)$(git diff --quiet HEAD -- . ':!perf/RESULTS.md' || echo -dirty)" >.prebuilt/COMMIT
ls -la .prebuilt/tests .prebuilt/perf; cat .prebuilt/COMMIT
