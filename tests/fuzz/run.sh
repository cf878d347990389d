#!/usr/bin/env bash
# Builds the map-loader fuzzer with clang (libFuzzer + ASan + UBSan) in
# build/fuzz and runs it on one core for SECONDS (default 600). New inputs go
# to build/fuzz/corpus, crashes to build/fuzz/crashes.
#   Usage: tests/fuzz/run.sh [SECONDS] [extra libFuzzer flags...]
#   Keep going past findings (collects every crash): tests/fuzz/run.sh 600 -fork=1 -ignore_crashes=1
#   Reproduce a crash: build/fuzz/tests/fuzz/fuzz_map_loader build/fuzz/crashes/crash-...
# The machine is shared: run it under nice (nice -n 10 tests/fuzz/run.sh).
set -euo pipefail
root=$(cd "$(dirname "${BASH_SOURCE[0]}")/../.." && pwd)
seconds=${1:-600}
shift || true
build=$root/build/fuzz

CC=clang CXX=clang++ cmake -S "$root" -B "$build" -G Ninja -DCMAKE_BUILD_TYPE=RelWithDebInfo \
  -DHEXNAV_FUZZ=ON -DHEXNAV_CUDA=OFF -DHEXNAV_PYTHON=OFF -DHEXNAV_BENCHMARKS=OFF -DHEXNAV_TORCH=OFF >/dev/null
ninja -C "$build" -j"${HEXNAV_FUZZ_JOBS:-2}" fuzz_map_loader

mkdir -p "$build/corpus" "$build/crashes"
exec "$build/tests/fuzz/fuzz_map_loader" \
  -max_total_time="$seconds" -timeout=10 -rss_limit_mb=2048 -max_len=65536 \
  -dict="$root/tests/fuzz/map.dict" -artifact_prefix="$build/crashes/" -print_final_stats=1 \
  "$@" "$build/corpus" "$root/tests/fuzz/corpus"
