#pragma once
// `hexnav collide`: which segments read as JSON on stdin are blocked on a map.
#include <CLI/CLI.hpp>

#include "cli_common.h"

namespace hexnav::cli {

// Registers `collide` on `app`; chosen on the command line, it stores its work in *action.
void add_collide_command(CLI::App& app, Action* action);

}  // namespace hexnav::cli
