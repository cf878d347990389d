# The CUDA backend: kernels (.cu) and their host code, one static library.
# --fmad=false (hexnav_flags): no contraction into FMA, so the kernels round
# exactly as the CPU backend does (DESIGN section 7).
file(GLOB hexnav_kernels_sources CONFIGURE_DEPENDS *.cu *.cpp)
add_library(hexnav_kernels STATIC ${hexnav_kernels_sources})
target_include_directories(hexnav_kernels PUBLIC ${CMAKE_CURRENT_SOURCE_DIR})
target_link_libraries(hexnav_kernels PUBLIC hexnav_core hexnav_maps hexnav_obs hexnav_env CUDA::cudart
                      PRIVATE hexnav_flags)
target_compile_options(hexnav_kernels PRIVATE $<$<COMPILE_LANGUAGE:CUDA>:-lineinfo --extended-lambda>)
set_target_properties(hexnav_kernels PROPERTIES CUDA_SEPARABLE_COMPILATION OFF)
