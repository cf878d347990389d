#pragma once
// `hexnav rollout`: one episode with a scripted policy, drawn over its map as PNG.
#include <CLI/CLI.hpp>

#include "cli_common.h"

namespace hexnav::cli {

// Registers `rollout` on `app`; chosen on the command line, it stores its work in *action.
void add_rollout_command(CLI::App& app, Action* action);

}  // namespace hexnav::cli
