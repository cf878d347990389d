include(GNUInstallDirs)
file(GLOB hexnav_cli_sources CONFIGURE_DEPENDS hexnav/*.cpp)
# `hexnav train` where LibTorch is
if(NOT HEXNAV_TORCH)
  list(FILTER hexnav_cli_sources EXCLUDE REGEX "train_command\\.cpp$")
endif()
if(hexnav_cli_sources)
  add_executable(hexnav ${hexnav_cli_sources})
  target_link_libraries(hexnav PRIVATE hexnav_flags hexnav_maps hexnav_render hexnav_runtime hexnav_obs hexnav_cpu hexnav_eval CLI11::CLI11 nlohmann_json::nlohmann_json hexnav_stb)
  if(HEXNAV_TORCH)
    target_link_libraries(hexnav PRIVATE hexnav_learn)
    target_compile_definitions(hexnav PRIVATE HEXNAV_WITH_TRAIN)
  endif()
  # `cmake --install <build> --component cli`: P/bin/hexnav, which keeps the
  # run paths of the libraries it links outside the build (LibTorch's), and
  # the pure-Python part of the hexnav package in P/share/hexnav/python,
  # where the program finds hexnav.plots for its figures (figures.h). Not
  # in a wheel's build (the wheel has the package).
  if(NOT SKBUILD)
    set_target_properties(hexnav PROPERTIES INSTALL_RPATH_USE_LINK_PATH TRUE)
    install(TARGETS hexnav RUNTIME DESTINATION ${CMAKE_INSTALL_BINDIR} COMPONENT cli)
    install(FILES ${PROJECT_SOURCE_DIR}/bindings/hexnav/__init__.py ${PROJECT_SOURCE_DIR}/bindings/hexnav/plots.py
                  ${PROJECT_SOURCE_DIR}/bindings/hexnav/vector_env.py
            DESTINATION ${CMAKE_INSTALL_DATADIR}/hexnav/python/hexnav COMPONENT cli)
  endif()
endif()
