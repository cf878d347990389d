cmake_minimum_required(VERSION 3.24)
project(hexnav VERSION 0.1.0 LANGUAGES C CXX)

# CUDA is a language of the build wherever nvcc is found: kernels/ compiles in
# CI even though no device runs there.
include(CheckLanguage)
check_language(CUDA)
set(_hexnav_cuda_default OFF)
if(CMAKE_CUDA_COMPILER)
  set(_hexnav_cuda_default ON)
endif()
option(HEXNAV_CUDA "Build the CUDA backend (kernels/)" ${_hexnav_cuda_default})
option(HEXNAV_TESTS "Build the Catch2 tests" ON)
option(HEXNAV_PYTHON "Build the Python module (nanobind)" ON)
option(HEXNAV_TORCH "Build the LibTorch tensor export" ON)
option(HEXNAV_BENCHMARKS "Build the benchmarks in perf/" ON)
option(HEXNAV_FUZZ "Build libFuzzer targets (needs clang)" OFF)
option(HEXNAV_SANITIZE "Build with AddressSanitizer and UndefinedBehaviorSanitizer" OFF)

if(HEXNAV_CUDA)
  if(NOT DEFINED CMAKE_CUDA_ARCHITECTURES)
    set(CMAKE_CUDA_ARCHITECTURES 90)
  endif()
  enable_language(CUDA)
  find_package(CUDAToolkit REQUIRED)
endif()

set(CMAKE_CXX_STANDARD 17)
set(CMAKE_CXX_STANDARD_REQUIRED ON)
set(CMAKE_CXX_EXTENSIONS OFF)
set(CMAKE_CUDA_STANDARD 17)
set(CMAKE_CUDA_STANDARD_REQUIRED ON)
set(CMAKE_POSITION_INDEPENDENT_CODE ON)
if(NOT CMAKE_BUILD_TYPE AND NOT CMAKE_CONFIGURATION_TYPES)
  set(CMAKE_BUILD_TYPE RelWithDebInfo)
endif()

find_program(HEXNAV_CCACHE ccache)
if(HEXNAV_CCACHE)
  set(CMAKE_C_COMPILER_LAUNCHER ${HEXNAV_CCACHE})
  set(CMAKE_CXX_COMPILER_LAUNCHER ${HEXNAV_CCACHE})
  set(CMAKE_CUDA_COMPILER_LAUNCHER ${HEXNAV_CCACHE})
endif()

list(APPEND CMAKE_MODULE_PATH ${CMAKE_CURRENT_SOURCE_DIR}/cmake)
include(HexnavDeps)

# Flags every hexnav target shares. -ffp-contract=off: no fused multiply-add on
# the host, so CPU and CUDA backends round identically (DESIGN section 7).
add_library(hexnav_flags INTERFACE)
target_compile_options(hexnav_flags INTERFACE
  $<$<COMPILE_LANGUAGE:CXX>:-Wall -Wextra -ffp-contract=off>
  $<$<COMPILE_LANGUAGE:CUDA>:--fmad=false --expt-relaxed-constexpr>)
# GCC 12's SLP vectorizer drops float rounding in {double(float(x)),
# double(float(y))} (seen with 12.2 at -O2: the function compiles to a bare
# ret), which breaks float32-exact geometry and backend parity. Loop
# vectorisation stays on.
if(CMAKE_CXX_COMPILER_ID STREQUAL "GNU")
  target_compile_options(hexnav_flags INTERFACE $<$<COMPILE_LANGUAGE:CXX>:-fno-tree-slp-vectorize>)
endif()
if(HEXNAV_SANITIZE)
  # UBSan's vptr check fires inside CGAL's own arrangement iterators (a
  # static downcast from its face base to the face type, in CGAL 5.5's
  # headers): off for the one library that instantiates CGAL.
  target_compile_options(hexnav_flags INTERFACE
    $<$<COMPILE_LANGUAGE:CXX>:-fsanitize=address,undefined -fno-omit-frame-pointer -fno-sanitize-recover=undefined>
    $<$<AND:$<COMPILE_LANGUAGE:CXX>,$<STREQUAL:$<TARGET_PROPERTY:NAME>,hexnav_geom>>:-fno-sanitize=vptr>)
  target_link_options(hexnav_flags INTERFACE -fsanitize=address,undefined)
endif()

add_subdirectory(runtime)
if(HEXNAV_CUDA)
  add_subdirectory(kernels)
endif()
add_subdirectory(samples)
# libhexnav, its public headers and the CMake package (cmake --install);
# not part of a Python wheel's build.
if(NOT SKBUILD)
  include(HexnavInstall)
endif()
if(HEXNAV_PYTHON)
  add_subdirectory(bindings)
endif()
if(HEXNAV_TESTS)
  enable_testing()
  add_subdirectory(tests)
endif()
if(HEXNAV_BENCHMARKS)
  add_subdirectory(perf)
endif()
