# libFuzzer targets, built when HEXNAV_FUZZ=ON with clang. The fuzzer only
# finds what it can see, so the whole chain (maps, geom) is compiled with
# coverage instrumentation, AddressSanitizer and UndefinedBehaviorSanitizer:
# this adds them to hexnav_flags, which every hexnav target links. Build in a
# directory of its own; tests/fuzz/run.sh configures build/fuzz.
if(NOT CMAKE_CXX_COMPILER_ID MATCHES "Clang")
  message(FATAL_ERROR "hexnav: HEXNAV_FUZZ needs clang (configure with CC=clang CXX=clang++)")
endif()

target_compile_options(hexnav_flags INTERFACE
  $<$<COMPILE_LANGUAGE:CXX>:-fsanitize=fuzzer-no-link,address,undefined -fno-sanitize-recover=undefined
                            -fno-omit-frame-pointer>
  # CGAL's arrangement iterators downcast their base iterator (a CGAL idiom
  # that UBSan's vptr check reports inside the Boolean operations): keep that
  # one check off where CGAL is compiled.
  $<$<AND:$<COMPILE_LANGUAGE:CXX>,$<STREQUAL:$<TARGET_PROPERTY:NAME>,hexnav_geom>>:-fno-sanitize=vptr>)
target_link_options(hexnav_flags INTERFACE -fsanitize=address,undefined)

# parse_map on arbitrary bytes: only hexnav::Error may escape; a map that
# loads must also save, reload to identical geometry and prepare.
add_executable(fuzz_map_loader fuzz_map_loader.cpp)
target_link_libraries(fuzz_map_loader PRIVATE hexnav_flags hexnav_maps)
target_link_options(fuzz_map_loader PRIVATE -fsanitize=fuzzer)
