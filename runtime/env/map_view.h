#pragma once
// The map view moved to maps/map_view.h; this forward remains only for
// bindings/module.cpp, which includes the old path until the bindings split
// (issue 15) switches it. Remove it then.
#include "maps/map_view.h"
