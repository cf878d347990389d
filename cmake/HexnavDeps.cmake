# Finds every dependency; a missing one stops the configure step and names the
# Debian package that provides it.
function(hexnav_require_package name debian_package)
  find_package(${name} ${ARGN} QUIET)
  if(NOT ${name}_FOUND)
    message(FATAL_ERROR
      "hexnav: ${name} not found. Install it with: apt-get install ${debian_package}")
  endif()
endfunction()

function(hexnav_require_header var header debian_package)
  find_path(${var} NAMES ${header} PATH_SUFFIXES ${ARGN})
  if(NOT ${var})
    message(FATAL_ERROR
      "hexnav: header ${header} not found. Install it with: apt-get install ${debian_package}")
  endif()
endfunction()

hexnav_require_package(Eigen3 libeigen3-dev NO_MODULE)
hexnav_require_package(embree libembree-dev 3)
hexnav_require_package(GEOS libgeos-dev)
hexnav_require_package(CGAL libcgal-dev)
hexnav_require_package(nlohmann_json nlohmann-json3-dev)
hexnav_require_package(CLI11 libcli11-dev)
hexnav_require_header(HEXNAV_RANDOM123_DIR Random123/philox.h librandom123-dev)
hexnav_require_header(HEXNAV_STB_DIR stb_image_write.h libstb-dev stb)
if(HEXNAV_TESTS)
  hexnav_require_package(Catch2 catch2)
endif()

add_library(hexnav_random123 INTERFACE)
target_include_directories(hexnav_random123 SYSTEM INTERFACE ${HEXNAV_RANDOM123_DIR})
add_library(hexnav_stb INTERFACE)
target_include_directories(hexnav_stb SYSTEM INTERFACE ${HEXNAV_STB_DIR})

if(HEXNAV_TORCH)
  # Debian's LibTorch 1.13 (CPU) in CI; on a GPU machine point CMAKE_PREFIX_PATH
  # at torch.utils.cmake_prefix_path for PyTorch's LibTorch (CUDA).
  hexnav_require_package(Torch "libtorch-dev (or PyTorch's LibTorch via CMAKE_PREFIX_PATH)")
endif()
