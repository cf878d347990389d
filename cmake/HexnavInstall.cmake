# The installable library: `cmake --install <build> --prefix P` puts
#   P/include/hexnav/<layer>/*.h   the public headers, in runtime/'s layout
#                                  (#include <hexnav/env/batch_env.h>)
#   P/lib/libhexnav.so             every host layer (and the CUDA backend where
#                                  it was built) in one shared library
#   P/lib/cmake/hexnav/            the package: find_package(hexnav) gives
#                                  hexnav::runtime, and hexnav::cuda where the
#                                  CUDA backend was built
# The installed headers are plain C++: no CUDA, LibTorch, Embree, GEOS or CGAL
# headers (the learner and the LibTorch tensor export are not installed).
# samples/install_consumer/ is a project that uses the package; the CTest
# test install_consumer installs this build into a temporary prefix and
# builds and runs it there.

include(GNUInstallDirs)
include(CMakePackageConfigHelpers)

# The layers of libhexnav.so: their objects, and through the static
# libraries their own dependencies (GEOS, CGAL, Embree, OpenMP, cudart),
# which stay private to the shared library.
set(_hexnav_layers hexnav_geom hexnav_maps hexnav_render hexnav_obs hexnav_env hexnav_cpu hexnav_runtime
                   hexnav_eval)
if(HEXNAV_CUDA)
  list(APPEND _hexnav_layers hexnav_kernels)
endif()
add_library(hexnav_library SHARED)
foreach(_layer IN LISTS _hexnav_layers)
  target_sources(hexnav_library PRIVATE $<TARGET_OBJECTS:${_layer}>)
endforeach()
target_link_libraries(hexnav_library PRIVATE ${_hexnav_layers} hexnav_flags)
# The headers' own includes ("env/config.h") resolve against include/hexnav;
# users write <hexnav/env/batch_env.h> against include/. -ffp-contract=off:
# the headers' inline formulas (HEXNAV_HD) round in a user's code as in the
# library's.
target_include_directories(hexnav_library INTERFACE
  $<INSTALL_INTERFACE:${CMAKE_INSTALL_INCLUDEDIR}>
  $<INSTALL_INTERFACE:${CMAKE_INSTALL_INCLUDEDIR}/hexnav>)
target_compile_features(hexnav_library INTERFACE cxx_std_17)
target_compile_options(hexnav_library INTERFACE $<$<COMPILE_LANG_AND_ID:CXX,GNU,Clang>:-ffp-contract=off>)
set(_hexnav_rpath "$ORIGIN")
if(HEXNAV_CUDA)
  list(APPEND _hexnav_rpath "${CUDAToolkit_LIBRARY_DIR}")  # libcudart, for users' links and runs
endif()
set_target_properties(hexnav_library PROPERTIES
  OUTPUT_NAME hexnav EXPORT_NAME runtime
  VERSION ${PROJECT_VERSION} SOVERSION ${PROJECT_VERSION_MAJOR}
  INSTALL_RPATH "${_hexnav_rpath}")
add_library(hexnav::runtime ALIAS hexnav_library)
set(_hexnav_exported hexnav_library)

if(HEXNAV_CUDA)
  # The CUDA backend is inside libhexnav.so; hexnav::cuda says it is there
  # (HEXNAV_WITH_CUDA) for users who want to require it.
  add_library(hexnav_cuda_backend INTERFACE)
  target_link_libraries(hexnav_cuda_backend INTERFACE hexnav_library)
  target_compile_definitions(hexnav_cuda_backend INTERFACE HEXNAV_WITH_CUDA)
  set_target_properties(hexnav_cuda_backend PROPERTIES EXPORT_NAME cuda)
  add_library(hexnav::cuda ALIAS hexnav_cuda_backend)
  list(APPEND _hexnav_exported hexnav_cuda_backend)
endif()

# Public headers: every runtime header but the learner's, the LibTorch
# export's and the two that include a dependency's headers (GEOS, OpenMP).
file(GLOB_RECURSE _hexnav_headers RELATIVE ${PROJECT_SOURCE_DIR}/runtime CONFIGURE_DEPENDS
     ${PROJECT_SOURCE_DIR}/runtime/*.h)
list(FILTER _hexnav_headers EXCLUDE REGEX "^(learn|tensors)/")
list(REMOVE_ITEM _hexnav_headers geom/geos_util.h core/parallel.h)
foreach(_header IN LISTS _hexnav_headers)
  get_filename_component(_dir ${_header} DIRECTORY)
  install(FILES ${PROJECT_SOURCE_DIR}/runtime/${_header}
          DESTINATION ${CMAKE_INSTALL_INCLUDEDIR}/hexnav/${_dir} COMPONENT library)
endforeach()

install(TARGETS ${_hexnav_exported} EXPORT hexnavTargets
        LIBRARY DESTINATION ${CMAKE_INSTALL_LIBDIR} COMPONENT library)
install(EXPORT hexnavTargets NAMESPACE hexnav:: DESTINATION ${CMAKE_INSTALL_LIBDIR}/cmake/hexnav
        COMPONENT library)
if(HEXNAV_CUDA)
  set(HEXNAV_CUDA_BOOL TRUE)
else()
  set(HEXNAV_CUDA_BOOL FALSE)
endif()
configure_package_config_file(${PROJECT_SOURCE_DIR}/cmake/hexnavConfig.cmake.in
                              ${PROJECT_BINARY_DIR}/hexnavConfig.cmake
                              INSTALL_DESTINATION ${CMAKE_INSTALL_LIBDIR}/cmake/hexnav)
write_basic_package_version_file(${PROJECT_BINARY_DIR}/hexnavConfigVersion.cmake
                                 COMPATIBILITY SameMinorVersion)
install(FILES ${PROJECT_BINARY_DIR}/hexnavConfig.cmake ${PROJECT_BINARY_DIR}/hexnavConfigVersion.cmake
        DESTINATION ${CMAKE_INSTALL_LIBDIR}/cmake/hexnav COMPONENT library)
