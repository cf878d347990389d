#!/usr/bin/env bash
# Builds the GPU test and benchmark binaries here (the ci preset: sm_90,
# CUDA 13, Release) into .prebuilt/ (with PREBUILD_LEARN=1 the learner's
# programs too, below), to be carried to the GPU machine with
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
# PREBUILD_LEARN=1: also the LibTorch programs (hexnav_learn_tests,
# hexnav_bench_learn, hexnav) against the GPU machine's PyTorch 2.11.0+cu130,
# whose wheel (downloaded once into build/torch-2.11.0) gives the headers and
# libraries to link; its CUDA libraries (cuDNN, cuBLAS, ...) are the GPU
# machine's, so the link allows them undefined here. There,
# perf/device-run.sh puts torch's library folder on the loader's path.
if [[ ${PREBUILD_LEARN:-0} == 1 ]]; then
  torch_dir=build/torch-2.11.0
  if [[ ! -f $torch_dir/torch/share/cmake/Torch/TorchConfig.cmake ]]; then
    mkdir -p "$torch_dir"
    python3 -m pip download torch==2.11.0 --no-deps -d "$torch_dir" -q
    (cd "$torch_dir" && python3 -m zipfile -e torch-2.11.0-*.whl . && rm -f torch-2.11.0-*.whl)
  fi
  cmake -S . -B build/prebuilt-learn -G Ninja -DCMAKE_BUILD_TYPE=Release -DCMAKE_CUDA_ARCHITECTURES=90 \
    -DCMAKE_PREFIX_PATH="$PWD/$torch_dir/torch/share/cmake" -DHEXNAV_TORCH=ON -DHEXNAV_TESTS=ON -DHEXNAV_PYTHON=OFF \
    -DHEXNAV_DISTRIBUTED=OFF -DHEXNAV_BENCHMARKS=ON "-DCMAKE_EXE_LINKER_FLAGS=-Wl,--allow-shlib-undefined" >/dev/null
  # the test binary's own test discovery cannot run here (no CUDA libraries): ninja's exit status decides
  ninja -C build/prebuilt-learn hexnav_learn_tests hexnav_bench_learn hexnav | tail -n 1
  mkdir -p .prebuilt/samples
  cp build/prebuilt-learn/tests/hexnav_learn_tests .prebuilt/tests/
  cp build/prebuilt-learn/perf/hexnav_bench_learn .prebuilt/perf/
  cp build/prebuilt-learn/samples/hexnav .prebuilt/samples/
  strip .prebuilt/tests/hexnav_learn_tests .prebuilt/perf/hexnav_bench_learn .prebuilt/samples/hexnav
fi
# xz: a fifth of the size (perf/device-run.sh unpacks them), so the programs,
# .devdeps and a run's checkpoints fit one call's 64 MiB
xz -T0 -6 -f .prebuilt/*/hexnav*
ls -la .prebuilt/*/; cat .prebuilt/COMMIT
# The step kernels' registers and spills (ptxas -v on the same command): a
# spill or a block fewer per SM shows up here before any device time is spent.
compile=$(ninja -C "$build" -t commands kernels/CMakeFiles/hexnav_kernels.dir/env_step.cu.o | tail -n 1)
compile=${compile/\/usr\/bin\/ccache /}
compile=$(sed -E 's# -o [^ ]*env_step\.cu\.o# -o /tmp/hexnav_ptxas_check.o#' <<<"$compile")
report=$(cd "$build" && eval "$compile -Xptxas -v" 2>&1 | grep -E "Compiling entry|spill|Used")
python3 - "$report" <<'PY'
import re, sys
kernel = None
for line in sys.argv[1].splitlines():
    if m := re.search(r"_ZN6hexnav\d+(\w+?)E", line): kernel = m.group(1)
    elif m := re.search(r"(\d+) bytes spill stores", line): spill = int(m.group(1))
    elif m := re.search(r"Used (\d+) registers", line):
        print(f"ptxas: {kernel:28} {m.group(1):>4} registers, {spill} bytes spilled" + ("   <-- spills" if spill else ""))
PY
