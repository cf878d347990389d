#pragma once
// `hexnav maps`: generate, validate, triangulate, measure and draw maps.
#include <CLI/CLI.hpp>

#include "cli_common.h"

namespace hexnav::cli {

// Registers `maps` and its subcommands (generate, validate, triangulate,
// stats, render) on `app`; the one the command line chooses stores its work
// in *action.
void add_maps_command(CLI::App& app, Action* action);

}  // namespace hexnav::cli
