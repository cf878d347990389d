// The extension module hexnav._hexnav (DESIGN section 4, "Python"), one
// file per area: maps.cpp (hexnav.Map and its loaders), settings.cpp (the
// settings table, keyword arguments and JSON), observations.cpp (observe),
// environment.cpp (_BatchEnv). Each area has its pytest file in tests/.
#include "common.h"

NB_MODULE(_hexnav, m) {
  using namespace hexnav;
  m.doc() = "hexnav: batched 2D navigation environments with geometric observations (C++ core)";
#if defined(HEXNAV_VERSION)
  m.attr("__version__") = HEXNAV_VERSION;
#endif

  nb::exception<Error>(m, "Error", PyExc_ValueError);

  register_maps(m);
  register_settings(m);
  register_observations(m);
  register_environment(m);
}
