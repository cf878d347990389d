# The install_consumer test (cmake -P): installs the build tree BUILD_DIR
# into a fresh prefix under WORK_DIR, configures and builds
# samples/install_consumer against it (only that sample's one file is
# compiled) and runs it.
#   -DBUILD_DIR=... -DSOURCE_DIR=... -DWORK_DIR=... -DGENERATOR=... [-DCXX_COMPILER=...]
foreach(var BUILD_DIR SOURCE_DIR WORK_DIR GENERATOR)
  if(NOT DEFINED ${var})
    message(FATAL_ERROR "install_consumer.cmake: -D${var}=... is required")
  endif()
endforeach()

function(run what)
  execute_process(COMMAND ${ARGN} RESULT_VARIABLE rc OUTPUT_VARIABLE out ERROR_VARIABLE err)
  if(NOT rc EQUAL 0)
    message(FATAL_ERROR "install_consumer: ${what} failed (${rc}):\n${out}\n${err}")
  endif()
  set(last_output "${out}" PARENT_SCOPE)
endfunction()

file(REMOVE_RECURSE "${WORK_DIR}")
set(prefix "${WORK_DIR}/prefix")
run("cmake --install" ${CMAKE_COMMAND} --install "${BUILD_DIR}" --prefix "${prefix}" --component library)

# the installed headers are plain C++: none includes CUDA, LibTorch or a
# dependency that find_package(hexnav) does not provide
file(GLOB_RECURSE headers "${prefix}/include/hexnav/*.h")
list(LENGTH headers count)
if(count LESS 20)
  message(FATAL_ERROR "install_consumer: only ${count} headers installed under ${prefix}/include/hexnav")
endif()
foreach(h IN LISTS headers)
  file(STRINGS "${h}" includes REGEX "^#include <(cuda|torch|ATen|c10|embree|geos|CGAL|omp|nanobind)")
  if(includes)
    message(FATAL_ERROR "install_consumer: ${h} includes ${includes}")
  endif()
endforeach()

set(compiler_args)
if(DEFINED CXX_COMPILER)
  list(APPEND compiler_args "-DCMAKE_CXX_COMPILER=${CXX_COMPILER}")
endif()
run("configuring the consumer" ${CMAKE_COMMAND} -S "${SOURCE_DIR}/samples/install_consumer" -B "${WORK_DIR}/build"
    -G "${GENERATOR}" -DCMAKE_BUILD_TYPE=Release "-DCMAKE_PREFIX_PATH=${prefix}" ${compiler_args})
run("building the consumer" ${CMAKE_COMMAND} --build "${WORK_DIR}/build")
run("running the consumer" "${WORK_DIR}/build/hexnav_consumer")
message(STATUS "${last_output}")
if(NOT last_output MATCHES "10 steps of 4 environments, 40 env-steps, .*deterministic: yes")
  message(FATAL_ERROR "install_consumer: unexpected output: ${last_output}")
endif()
