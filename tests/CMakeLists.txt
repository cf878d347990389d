# Catch2 tests: one executable, files tests/test_<layer>_<thing>.cpp.
file(GLOB hexnav_test_sources CONFIGURE_DEPENDS test_*.cpp)
add_executable(hexnav_tests main.cpp ${hexnav_test_sources})
target_link_libraries(hexnav_tests PRIVATE hexnav_flags hexnav_maps GEOS::geos_c Catch2::Catch2
                      nlohmann_json::nlohmann_json)
target_compile_definitions(hexnav_tests PRIVATE HEXNAV_TEST_DATA="${CMAKE_CURRENT_SOURCE_DIR}")
include(Catch)
catch_discover_tests(hexnav_tests)

if(HEXNAV_FUZZ)
  add_subdirectory(fuzz)
endif()
