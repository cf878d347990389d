file(GLOB hexnav_cli_sources CONFIGURE_DEPENDS hexnav/*.cpp)
add_executable(hexnav ${hexnav_cli_sources})
target_link_libraries(hexnav PRIVATE hexnav_flags hexnav_maps CLI11::CLI11 nlohmann_json::nlohmann_json hexnav_stb)
