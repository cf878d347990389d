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

# The learner's compute profile (issue 18): deployment latency, update time
# eager and as a CUDA graph, implied training throughput.
if(TARGET hexnav_learn)
  add_executable(hexnav_bench_learn bench_learn.cpp)
  target_link_libraries(hexnav_bench_learn PRIVATE hexnav_flags hexnav_learn CLI11::CLI11
                        nlohmann_json::nlohmann_json)
  if(TARGET torch_cuda)
    target_compile_definitions(hexnav_bench_learn PRIVATE HEXNAV_LEARN_CUDA_GRAPHS)
  endif()
endif()
