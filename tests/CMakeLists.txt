# Catch2 tests: one executable, files tests/test_<layer>_<thing>.cpp.
file(GLOB hexnav_test_sources CONFIGURE_DEPENDS test_*.cpp)
# fuzz/env_config_target.cpp: the configuration fuzz target, whose corpus
# and a short random run are a test (test_env_config_fuzz.cpp)
# The command line's settings options (samples/hexnav/cli_common.cpp) are
# tested in process (test_env_settings.cpp).
add_executable(hexnav_tests main.cpp ${hexnav_test_sources} fuzz/env_config_target.cpp
               ${PROJECT_SOURCE_DIR}/samples/hexnav/cli_common.cpp)
target_include_directories(hexnav_tests PRIVATE ${CMAKE_CURRENT_SOURCE_DIR} ${PROJECT_SOURCE_DIR}/samples/hexnav)
target_link_libraries(hexnav_tests PRIVATE hexnav_flags hexnav_maps GEOS::geos_c Catch2::Catch2
                      nlohmann_json::nlohmann_json CLI11::CLI11)
target_link_libraries(hexnav_tests PRIVATE hexnav_cpu)
target_link_libraries(hexnav_tests PRIVATE hexnav_obs)
target_link_libraries(hexnav_tests PRIVATE hexnav_runtime)
target_link_libraries(hexnav_tests PRIVATE hexnav_eval)
target_compile_definitions(hexnav_tests PRIVATE HEXNAV_TEST_DATA="${CMAKE_CURRENT_SOURCE_DIR}"
                           HEXNAV_TRAJECTORY_HASHES="$<TARGET_FILE:hexnav_trajectory_hashes>")

# Rolls out a seeded batch and prints per-environment hashes: the determinism
# test runs it in separate processes with 1 thread and with all threads.
add_executable(hexnav_trajectory_hashes trajectory_hashes.cpp)
target_link_libraries(hexnav_trajectory_hashes PRIVATE hexnav_flags hexnav_runtime)
add_dependencies(hexnav_tests hexnav_trajectory_hashes)

# The command-line tests (test_cli_*.cpp) run the built hexnav program.
target_compile_definitions(hexnav_tests PRIVATE HEXNAV_CLI="$<TARGET_FILE:hexnav>")
add_dependencies(hexnav_tests hexnav)

# The layers (tests/check_layers.py): no file includes a header of a higher
# layer; and the checker itself reports an upward include in a scratch tree.
find_package(Python3 COMPONENTS Interpreter)
if(Python3_Interpreter_FOUND)
  add_test(NAME layers_include_only_lower_layers
           COMMAND Python3::Interpreter ${CMAKE_CURRENT_SOURCE_DIR}/check_layers.py ${PROJECT_SOURCE_DIR})
  add_test(NAME layers_checker_reports_an_upward_include
           COMMAND Python3::Interpreter ${CMAKE_CURRENT_SOURCE_DIR}/check_layers.py --self-test)
endif()

list(APPEND CMAKE_MODULE_PATH ${Catch2_DIR})
include(Catch)
catch_discover_tests(hexnav_tests)

# The installed library (cmake/HexnavInstall.cmake) used by a project of its
# own: installs this build into a temporary prefix, builds
# samples/install_consumer against it and runs it. Not under the sanitizers
# (a user's program would have to link their runtime first).
if(TARGET hexnav_library AND NOT HEXNAV_SANITIZE)
  add_test(NAME install_consumer
           COMMAND ${CMAKE_COMMAND} -DBUILD_DIR=${PROJECT_BINARY_DIR} -DSOURCE_DIR=${PROJECT_SOURCE_DIR}
                   -DWORK_DIR=${CMAKE_CURRENT_BINARY_DIR}/install_consumer -DGENERATOR=${CMAKE_GENERATOR}
                   -DCXX_COMPILER=${CMAKE_CXX_COMPILER} -P ${CMAKE_CURRENT_SOURCE_DIR}/install_consumer.cmake)
endif()

# The installed program (samples/CMakeLists.txt, component cli) draws a
# run's curves through the installed Python package, away from the source
# and the build tree.
if(TARGET hexnav AND HEXNAV_TORCH AND NOT HEXNAV_SANITIZE AND NOT SKBUILD)
  add_test(NAME install_cli
           COMMAND ${CMAKE_COMMAND} -DBUILD_DIR=${PROJECT_BINARY_DIR} -DWORK_DIR=${CMAKE_CURRENT_BINARY_DIR}/install_cli
                   -P ${CMAKE_CURRENT_SOURCE_DIR}/install_cli.cmake)
  set_tests_properties(install_cli PROPERTIES TIMEOUT 300 ENVIRONMENT OMP_NUM_THREADS=1)
endif()

if(HEXNAV_FUZZ)
  add_subdirectory(fuzz)
endif()

# LibTorch zero-copy tests: their own executable, so that no other test file
# pays for LibTorch's headers.
if(HEXNAV_TORCH)
  add_executable(hexnav_torch_tests torch/test_torch_tensors.cpp)
  target_link_libraries(hexnav_torch_tests PRIVATE hexnav_flags hexnav_torch hexnav_runtime Catch2::Catch2)
  catch_discover_tests(hexnav_torch_tests)

  # The learner's tests (networks, SAC), their own executable.
  file(GLOB hexnav_learn_test_sources CONFIGURE_DEPENDS learn/test_*.cpp)
  add_executable(hexnav_learn_tests main.cpp ${hexnav_learn_test_sources})
  target_link_libraries(hexnav_learn_tests PRIVATE hexnav_flags hexnav_learn Catch2::Catch2)
  target_compile_definitions(hexnav_learn_tests PRIVATE HEXNAV_CLI="$<TARGET_FILE:hexnav>")
  add_dependencies(hexnav_learn_tests hexnav)
  if(TARGET torch_cuda)  # a CUDA LibTorch: the CUDA-graph capture test compiles
    target_compile_definitions(hexnav_learn_tests PRIVATE HEXNAV_LEARN_CUDA_GRAPHS)
  endif()
  # One BLAS and one LibTorch thread per test process (OpenBLAS falls back to
  # OMP_NUM_THREADS where OPENBLAS_NUM_THREADS is unset).
  catch_discover_tests(hexnav_learn_tests PROPERTIES ENVIRONMENT OMP_NUM_THREADS=1)
  # The learning test (test_learn_learns.cpp) is hidden from discovery ([.])
  # and registered on its own: it trains two runs side by side, one a core,
  # so it runs alone, and its 10 minutes are a limit. It runs at seed 0
  # (that file says why that seed and what the others give).
  add_test(NAME "HEX-PMA learns to pass the gap (the learning test)" COMMAND hexnav_learn_tests "[learns]")
  set_tests_properties("HEX-PMA learns to pass the gap (the learning test)" PROPERTIES
                       RUN_SERIAL TRUE TIMEOUT 600 ENVIRONMENT OMP_NUM_THREADS=1)
endif()

# GPU tests: built wherever CUDA compiles, skipped cleanly where no device answers.
if(HEXNAV_CUDA)
  file(GLOB hexnav_gpu_test_sources CONFIGURE_DEPENDS gpu/test_*.cpp)
  add_executable(hexnav_gpu_tests gpu/gpu_main.cpp ${hexnav_gpu_test_sources})
  target_include_directories(hexnav_gpu_tests PRIVATE ${CMAKE_CURRENT_SOURCE_DIR})
  target_link_libraries(hexnav_gpu_tests PRIVATE hexnav_flags hexnav_runtime hexnav_kernels hexnav_eval Catch2::Catch2 CUDA::cudart)
  catch_discover_tests(hexnav_gpu_tests)
endif()
