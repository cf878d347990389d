# A project that uses an installed hexnav (cmake --install of a hexnav build):
#   cmake -S samples/install_consumer -B build-consumer -DCMAKE_PREFIX_PATH=<prefix>
#   cmake --build build-consumer && build-consumer/hexnav_consumer
# The CTest test install_consumer does exactly this in a temporary prefix.
cmake_minimum_required(VERSION 3.24)
project(hexnav_consumer LANGUAGES CXX)

find_package(hexnav 0.1 REQUIRED)

add_executable(hexnav_consumer main.cpp)
target_link_libraries(hexnav_consumer PRIVATE hexnav::runtime)
