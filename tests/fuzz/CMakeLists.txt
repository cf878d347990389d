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

# The configuration (env_config_target.h): settings within and beyond their
# bounds through validate_config, and the small valid ones built and stepped.
add_executable(fuzz_env_config fuzz_env_config.cpp env_config_target.cpp)
target_link_libraries(fuzz_env_config PRIVATE hexnav_flags hexnav_runtime)
target_link_options(fuzz_env_config PRIVATE -fsanitize=fuzzer)
# a short run on the corpus (seconds), in a copy so the corpus stays as committed
add_test(NAME "fuzz_env_config runs its corpus and 20 s more without a finding"
         COMMAND ${CMAKE_COMMAND} -E env LSAN_OPTIONS=suppressions=${CMAKE_CURRENT_SOURCE_DIR}/lsan.supp
                 sh -c "rm -rf env_config_run && cp -r ${CMAKE_CURRENT_SOURCE_DIR}/env_config_corpus env_config_run && \
                        $<TARGET_FILE:fuzz_env_config> -max_total_time=20 -timeout=10 -malloc_limit_mb=1024 \
                        -rss_limit_mb=3072 env_config_run"
         WORKING_DIRECTORY ${CMAKE_CURRENT_BINARY_DIR})
