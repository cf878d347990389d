# The install_cli test (cmake -P): installs the build tree BUILD_DIR's `cli`
# component (bin/hexnav and the pure-Python hexnav package) into a fresh
# prefix under WORK_DIR, trains a tiny run with the installed program, from
# WORK_DIR and with no PYTHONPATH (nothing of the source or the build tree
# on the way), and checks that its curves.png was drawn by hexnav.plots.
#   -DBUILD_DIR=... -DWORK_DIR=...
foreach(var BUILD_DIR WORK_DIR)
  if(NOT DEFINED ${var})
    message(FATAL_ERROR "install_cli.cmake: -D${var}=... is required")
  endif()
endforeach()

function(run what)
  execute_process(COMMAND ${ARGN} WORKING_DIRECTORY "${WORK_DIR}" RESULT_VARIABLE rc OUTPUT_VARIABLE out
                  ERROR_VARIABLE err)
  if(NOT rc EQUAL 0)
    message(FATAL_ERROR "install_cli: ${what} failed (${rc}):\n${out}\n${err}")
  endif()
  set(last_output "${out}" PARENT_SCOPE)
endfunction()

file(REMOVE_RECURSE "${WORK_DIR}")
file(MAKE_DIRECTORY "${WORK_DIR}")
set(prefix "${WORK_DIR}/prefix")
run("cmake --install" ${CMAKE_COMMAND} --install "${BUILD_DIR}" --prefix "${prefix}" --component cli)
foreach(f bin/hexnav share/hexnav/python/hexnav/plots.py share/hexnav/python/hexnav/__init__.py)
  if(NOT EXISTS "${prefix}/${f}")
    message(FATAL_ERROR "install_cli: ${prefix}/${f} was not installed")
  endif()
endforeach()

set(ENV{PYTHONPATH} "")
set(ENV{MPLBACKEND} "Agg")
run("hexnav train from the prefix" "${prefix}/bin/hexnav" train --size small --device cpu --envs 4 --pool-size 8
    --budget simple --warmup 32 --steps 96 --batch 8 --log-every 32 --checkpoint-every 1000000 --no-progress
    --out "${WORK_DIR}/run")
message(STATUS "${last_output}")
if(NOT last_output MATCHES "curves: [^\n]*curves\\.png")
  message(FATAL_ERROR "install_cli: the installed hexnav did not draw curves.png:\n${last_output}")
endif()
file(READ "${WORK_DIR}/run/curves.png" signature LIMIT 8 HEX)
if(NOT signature STREQUAL "89504e470d0a1a0a")
  message(FATAL_ERROR "install_cli: ${WORK_DIR}/run/curves.png is not a PNG (starts ${signature})")
endif()
