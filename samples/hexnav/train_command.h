#pragma once
// `hexnav train`: trains a SAC agent (runtime/learn/trainer.h) into a run
// folder, or resumes one. Built where LibTorch is (HEXNAV_TORCH).
#include <CLI/CLI.hpp>

#include "cli_common.h"

namespace hexnav::cli {

void add_train_command(CLI::App& app, Action* action);

}  // namespace hexnav::cli
