# The host library, one static library per layer (DESIGN section 1). Each
# target links the libraries whose headers its files include; the layers'
# order (core < geom < maps < obs < env < backends < learn/eval < front
# ends) is checked by tests/check_layers.py.

# core: header-only, host-device (math, RNG, predicates, hex lattice).
add_library(hexnav_core INTERFACE)
target_include_directories(hexnav_core INTERFACE ${CMAKE_CURRENT_SOURCE_DIR})
target_link_libraries(hexnav_core INTERFACE hexnav_random123)

# geom: validation (GEOS) and processing (CGAL). CGAL stays inside geom/.
file(GLOB hexnav_geom_sources CONFIGURE_DEPENDS geom/*.cpp)
add_library(hexnav_geom STATIC ${hexnav_geom_sources})
target_link_libraries(hexnav_geom PUBLIC hexnav_core PRIVATE hexnav_flags GEOS::geos_c CGAL::CGAL)

# maps: map type, files, generators, prepared maps.
file(GLOB hexnav_maps_sources CONFIGURE_DEPENDS maps/*.cpp)
add_library(hexnav_maps STATIC ${hexnav_maps_sources})
target_link_libraries(hexnav_maps PUBLIC hexnav_geom PRIVATE hexnav_flags nlohmann_json::nlohmann_json)

# render: a small software rasteriser for map pictures, PNG through stb_image_write.
file(GLOB hexnav_render_sources CONFIGURE_DEPENDS render/*.cpp)
add_library(hexnav_render STATIC ${hexnav_render_sources})
target_link_libraries(hexnav_render PUBLIC hexnav_core hexnav_maps PRIVATE hexnav_flags hexnav_stb)

# cpu: the CPU backend, with its collision queries (Embree 3 finds candidates,
# the shared predicate decides). Embree stays private to this library.
file(GLOB hexnav_cpu_sources CONFIGURE_DEPENDS cpu/*.cpp)
add_library(hexnav_cpu STATIC ${hexnav_cpu_sources})
target_link_libraries(hexnav_cpu PUBLIC hexnav_core hexnav_geom hexnav_maps hexnav_obs hexnav_env
                      PRIVATE hexnav_flags embree)

# obs: the CPU observation builders (HEX, TRIS, RASTER). -fno-trapping-math
# lets GCC if-convert the SoA loops (hex rounding, clamps, markers) and
# -fno-math-errno makes sqrtf one instruction, so they vectorise; neither
# changes a rounded value (perf/VECTORIZATION.md). -fvect-cost-model=dynamic:
# vectorise at RelWithDebInfo's -O2 too (GCC's flag; clang, which builds the
# fuzzers, has its own cost model).
file(GLOB hexnav_obs_sources CONFIGURE_DEPENDS obs/*.cpp)
add_library(hexnav_obs STATIC ${hexnav_obs_sources})
# obs includes core, geom and maps headers (below it: tests/check_layers.py)
target_link_libraries(hexnav_obs PUBLIC hexnav_core hexnav_geom hexnav_maps PRIVATE hexnav_flags)
target_compile_options(hexnav_obs PRIVATE
  $<$<COMPILE_LANGUAGE:CXX>:-fno-trapping-math -fno-math-errno -ftree-vectorize>
  $<$<AND:$<COMPILE_LANGUAGE:CXX>,$<CXX_COMPILER_ID:GNU>>:-fvect-cost-model=dynamic>)

# env: the batch-environment interface, configuration and the map pool.
find_package(OpenMP REQUIRED)
file(GLOB hexnav_env_sources CONFIGURE_DEPENDS env/*.cpp)
add_library(hexnav_env STATIC ${hexnav_env_sources})
target_link_libraries(hexnav_env PUBLIC hexnav_core hexnav_maps hexnav_obs OpenMP::OpenMP_CXX PRIVATE hexnav_flags nlohmann_json::nlohmann_json)

# runtime: make_batch_env, which picks the CPU or the CUDA backend at run time.
add_library(hexnav_runtime STATIC backend/make_batch_env.cpp)
target_link_libraries(hexnav_runtime PUBLIC hexnav_core hexnav_cpu hexnav_env PRIVATE hexnav_flags)
if(HEXNAV_CUDA)
  target_link_libraries(hexnav_runtime PUBLIC hexnav_kernels)
  target_compile_definitions(hexnav_runtime PRIVATE HEXNAV_WITH_CUDA)
endif()

# torch: zero-copy LibTorch views of the backends' buffers. The only library
# outside the learner that sees LibTorch headers.
if(HEXNAV_TORCH)
  add_library(hexnav_torch STATIC tensors/torch_tensors.cpp)
  target_link_libraries(hexnav_torch PUBLIC hexnav_env torch PRIVATE hexnav_flags)

  # learn: the SAC learner and its encoders (DESIGN section 5).
  file(GLOB hexnav_learn_sources CONFIGURE_DEPENDS learn/*.cpp)
  add_library(hexnav_learn STATIC ${hexnav_learn_sources})
  target_include_directories(hexnav_learn PUBLIC ${CMAKE_CURRENT_SOURCE_DIR})
  target_link_libraries(hexnav_learn PUBLIC torch hexnav_torch hexnav_core hexnav_maps hexnav_obs hexnav_env
                        hexnav_runtime hexnav_eval PRIVATE hexnav_flags nlohmann_json::nlohmann_json)

  # Data-parallel training (learn/distributed.cpp, the only file that sees
  # c10d): LibTorch built with USE_DISTRIBUTED and USE_C10D_GLOO, and Gloo's
  # headers, which neither Debian's libtorch-dev nor the PyTorch wheel ships
  # (Debian: libgloo-dev; on the GPU machine, ../shared/tools/device-deps.sh
  # .devdeps libgloo-dev). NCCL: a CUDA LibTorch with USE_C10D_NCCL and nccl.h
  # (the nvidia-nccl-cu13 wheel beside torch, or NCCL_INCLUDE_DIR). Without
  # them hexnav builds, and a data-parallel launch explains what is missing.
  option(HEXNAV_DISTRIBUTED "Data-parallel training through c10d (Gloo; NCCL where found)" ON)
  set(_hexnav_c10d_status "off (HEXNAV_DISTRIBUTED=OFF)")
  if(HEXNAV_DISTRIBUTED)
    get_target_property(_hexnav_torch_defs torch_cpu INTERFACE_COMPILE_DEFINITIONS)
    find_path(HEXNAV_GLOO_INCLUDE_DIR gloo/config.h HINTS ${TORCH_INCLUDE_DIRS})
    if(NOT "USE_C10D_GLOO" IN_LIST _hexnav_torch_defs)
      set(_hexnav_c10d_status "off: this LibTorch has no c10d with Gloo (USE_C10D_GLOO)")
    elseif(NOT HEXNAV_GLOO_INCLUDE_DIR)
      set(_hexnav_c10d_status "off: Gloo's headers (gloo/config.h) not found: apt-get install libgloo-dev, or set HEXNAV_GLOO_INCLUDE_DIR")
    else()
      set_property(SOURCE learn/distributed.cpp APPEND PROPERTY COMPILE_DEFINITIONS HEXNAV_WITH_C10D)
      if(NOT HEXNAV_GLOO_INCLUDE_DIR IN_LIST CMAKE_CXX_IMPLICIT_INCLUDE_DIRECTORIES)
        set_property(SOURCE learn/distributed.cpp APPEND PROPERTY INCLUDE_DIRECTORIES ${HEXNAV_GLOO_INCLUDE_DIR})
      endif()
      set(_hexnav_c10d_status "Gloo")
      set(_hexnav_nccl_status "no CUDA LibTorch")
      if(TARGET torch_cuda)
        get_target_property(_hexnav_torch_cuda_defs torch_cuda INTERFACE_COMPILE_DEFINITIONS)
        execute_process(COMMAND python3 -c "import nvidia.nccl, os; print(os.path.join(list(nvidia.nccl.__path__)[0], 'include'))"
                        OUTPUT_VARIABLE _hexnav_nccl_wheel OUTPUT_STRIP_TRAILING_WHITESPACE ERROR_QUIET)
        find_path(HEXNAV_NCCL_INCLUDE_DIR nccl.h HINTS $ENV{NCCL_INCLUDE_DIR} ${_hexnav_nccl_wheel} ${CUDAToolkit_INCLUDE_DIRS})
        if(NOT "USE_C10D_NCCL" IN_LIST _hexnav_torch_cuda_defs)
          set(_hexnav_nccl_status "this LibTorch has no USE_C10D_NCCL")
        elseif(NOT HEXNAV_NCCL_INCLUDE_DIR)
          set(_hexnav_nccl_status "nccl.h not found (pip install nvidia-nccl-cu13, or set NCCL_INCLUDE_DIR)")
        else()
          set_property(SOURCE learn/distributed.cpp APPEND PROPERTY COMPILE_DEFINITIONS HEXNAV_WITH_NCCL)
          if(NOT HEXNAV_NCCL_INCLUDE_DIR IN_LIST CMAKE_CXX_IMPLICIT_INCLUDE_DIRECTORIES)
            set_property(SOURCE learn/distributed.cpp APPEND PROPERTY INCLUDE_DIRECTORIES ${HEXNAV_NCCL_INCLUDE_DIR})
          endif()
          set(_hexnav_nccl_status "")
          set(_hexnav_c10d_status "Gloo and NCCL (${HEXNAV_NCCL_INCLUDE_DIR})")
        endif()
      endif()
      if(_hexnav_nccl_status)
        string(APPEND _hexnav_c10d_status "; no NCCL: ${_hexnav_nccl_status}; CUDA runs reduce through Gloo")
      endif()
    endif()
  endif()
  message(STATUS "hexnav: data-parallel training (c10d): ${_hexnav_c10d_status}")
  if(TARGET torch_cuda)  # a CUDA LibTorch: each rank binds its GPU (c10::cuda::set_device)
    target_compile_definitions(hexnav_learn PRIVATE HEXNAV_TORCH_CUDA)
    if(HEXNAV_CUDA)  # the learner's fused kernels (kernels/segment_attention.cu) for CUDA tensors
      target_compile_definitions(hexnav_learn PRIVATE HEXNAV_LEARN_CUDA_KERNELS)
    endif()
  endif()
endif()

# eval: the oracle planner (exact shortest paths through the free space) and
# the evaluation protocol (splits, episodes, metrics, contact sheets; no
# LibTorch: the learned policy lives in learn/). CGAL stays inside
# eval/exact_cgal.cpp.
file(GLOB hexnav_eval_sources CONFIGURE_DEPENDS eval/*.cpp)
add_library(hexnav_eval STATIC ${hexnav_eval_sources})
target_link_libraries(hexnav_eval PUBLIC hexnav_core hexnav_geom hexnav_maps hexnav_env hexnav_runtime
                      PRIVATE hexnav_flags hexnav_render OpenMP::OpenMP_CXX CGAL::CGAL nlohmann_json::nlohmann_json)
if(HEXNAV_CUDA)
  # eval/device_copy.cpp reads the CUDA backend's buffers back
  target_link_libraries(hexnav_eval PRIVATE CUDA::cudart)
  target_compile_definitions(hexnav_eval PRIVATE HEXNAV_WITH_CUDA)
endif()
