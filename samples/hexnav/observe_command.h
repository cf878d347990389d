#pragma once
// `hexnav observe`: the observation (HEX, TRIS or RASTER) of an agent on a map, as JSON.
#include <CLI/CLI.hpp>

#include "cli_common.h"

namespace hexnav::cli {

// Registers `observe` on `app`; chosen on the command line, it stores its work in *action.
void add_observe_command(CLI::App& app, Action* action);

}  // namespace hexnav::cli
