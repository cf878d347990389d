#!/usr/bin/env bash
# Builds a fuzzer with clang (libFuzzer + ASan + UBSan) in build/fuzz and runs
# it on one core for SECONDS (default 600). HEXNAV_FUZZ_TARGET picks it:
# fuzz_map_loader (default; seed corpus tests/fuzz/corpus, map.dict) or
# fuzz_env_config (seed corpus tests/fuzz/env_config_corpus). New inputs go
# to build/fuzz/corpus[-TARGET], crashes to build/fuzz/crashes.
#   Usage: tests/fuzz/run.sh [SECONDS] [extra libFuzzer flags...]
#   Keep going past findings (collects every crash): tests/fuzz/run.sh 600 -fork=1 -ignore_crashes=1
#   Reproduce a crash: build/fuzz/tests/fuzz/fuzz_map_loader build/fuzz/crashes/crash-...
# The machine is shared: run it under nice (nice -n 10 tests/fuzz/run.sh).
set -euo pipefail
root=$(cd "$(dirname "${BASH_SOURCE[0]}")/../.." && pwd)
seconds=${1:-600}
shift || true
build=$root/build/fuzz
target=${HEXNAV_FUZZ_TARGET:-fuzz_map_loader}

CC=clang CXX=clang++ cmake -S "$root" -B "$build" -G Ninja -DCMAKE_BUILD_TYPE=RelWithDebInfo \
  -DHEXNAV_FUZZ=ON -DHEXNAV_CUDA=OFF -DHEXNAV_PYTHON=OFF -DHEXNAV_BENCHMARKS=OFF -DHEXNAV_TORCH=OFF >/dev/null
ninja -C "$build" -j"${HEXNAV_FUZZ_JOBS:-2}" "$target"

mkdir -p "$build/crashes"
case $target in
  fuzz_map_loader)
    mkdir -p "$build/corpus"
    exec "$build/tests/fuzz/fuzz_map_loader" \
      -max_total_time="$seconds" -timeout=10 -rss_limit_mb=2048 -max_len=65536 \
      -dict="$root/tests/fuzz/map.dict" -artifact_prefix="$build/crashes/" -print_final_stats=1 \
      "$@" "$build/corpus" "$root/tests/fuzz/corpus" ;;
  fuzz_env_config)
    # the environment's memory limit is the fuzzed memory_limit_bytes (built
    # configurations are small): one allocation over 1 GiB is a finding
    mkdir -p "$build/corpus-env-config"
    LSAN_OPTIONS=suppressions=$root/tests/fuzz/lsan.supp exec "$build/tests/fuzz/fuzz_env_config" \
      -max_total_time="$seconds" -timeout=10 -rss_limit_mb=3072 -malloc_limit_mb=1024 -max_len=4096 \
      -artifact_prefix="$build/crashes/" -print_final_stats=1 \
      "$@" "$build/corpus-env-config" "$root/tests/fuzz/env_config_corpus" ;;
  *) echo "run.sh: unknown HEXNAV_FUZZ_TARGET '$target' (fuzz_map_loader or fuzz_env_config)" >&2; exit 2 ;;
esac
