#pragma once
// `hexnav eval` (the evaluation protocol of DESIGN section 8: splits,
// difficulties, reference policies, eval.json / eval.csv, figures, contact
// sheets), `hexnav sweep` (the deployment-time truncation sweep: one
// checkpoint at other M and K_cell) and `hexnav explain` (saliency of one
// observation). Learned policies need LibTorch (HEXNAV_WITH_TRAIN); the
// reference policies run without it.
#include <CLI/CLI.hpp>

#include "cli_common.h"

namespace hexnav::cli {

// Registers `eval`, `sweep` and (with LibTorch) `explain` on `app`.
void add_eval_commands(CLI::App& app, Action* action);

}  // namespace hexnav::cli
