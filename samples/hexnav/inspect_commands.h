#pragma once
// `hexnav observe`, `hexnav collide`, `hexnav rollout`: look at what the
// simulator computes for one map (an observation as JSON, blocked tests of
// segments, one episode drawn as PNG), for debugging and for checks.
#include <CLI/CLI.hpp>

#include "cli_common.h"

namespace hexnav::cli {

// Registers `observe`, `collide` and `rollout` on `app`; the one the command
// line chooses stores its work in *action.
void add_inspect_commands(CLI::App& app, Action* action);

}  // namespace hexnav::cli
