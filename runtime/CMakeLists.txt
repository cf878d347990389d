# The host library, one static library per layer (DESIGN section 1).

# core: header-only, host-device (math, RNG, predicates, hex lattice).
add_library(hexnav_core INTERFACE)
target_include_directories(hexnav_core INTERFACE ${CMAKE_CURRENT_SOURCE_DIR})
target_link_libraries(hexnav_core INTERFACE hexnav_random123)

# geom: validation (GEOS) and processing (CGAL). CGAL stays inside geom/.
file(GLOB hexnav_geom_sources CONFIGURE_DEPENDS geom/*.cpp)
add_library(hexnav_geom STATIC ${hexnav_geom_sources})
target_link_libraries(hexnav_geom PUBLIC hexnav_core PRIVATE hexnav_flags GEOS::geos_c CGAL::CGAL)

# maps: map type, files, generators, prepared maps.
file(GLOB hexnav_maps_sources CONFIGURE_DEPENDS maps/*.cpp)
add_library(hexnav_maps STATIC ${hexnav_maps_sources})
target_link_libraries(hexnav_maps PUBLIC hexnav_geom PRIVATE hexnav_flags nlohmann_json::nlohmann_json)
