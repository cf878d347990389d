# Benchmarks: they print their figures beside the bounds (not tests).
add_executable(hexnav_bench bench_env.cpp)
target_link_libraries(hexnav_bench PRIVATE hexnav_flags hexnav_runtime hexnav_maps CLI11::CLI11
                      nlohmann_json::nlohmann_json)
if(HEXNAV_CUDA)
  target_link_libraries(hexnav_bench PRIVATE hexnav_kernels CUDA::cudart)
  target_compile_definitions(hexnav_bench PRIVATE HEXNAV_WITH_CUDA)
endif()

add_executable(hexnav_reset_tries reset_tries.cpp)
target_link_libraries(hexnav_reset_tries PRIVATE hexnav_flags hexnav_env hexnav_maps CLI11::CLI11)

# The oracle planner's build and query times per family (issue 16).
add_executable(hexnav_bench_oracle bench_oracle.cpp)
target_link_libraries(hexnav_bench_oracle PRIVATE hexnav_flags hexnav_eval hexnav_maps CLI11::CLI11
                      nlohmann_json::nlohmann_json)
