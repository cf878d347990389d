#pragma once
// `hexnav oracle`: shortest path lengths through a map's free space (the
// oracle planner of runtime/eval, DESIGN section 8) for queries read as JSON
// on stdin, optionally drawn over the map as PNG.
#include <CLI/CLI.hpp>

#include "cli_common.h"

namespace hexnav::cli {

// Registers `oracle` on `app`; when the command line chooses it, its work is
// stored in *action.
void add_oracle_command(CLI::App& app, Action* action);

}  // namespace hexnav::cli
