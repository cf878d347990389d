// The `hexnav` command-line program. Each command group registers itself
// (maps_command.h, ...); main parses, then runs the chosen command's action.
#include <CLI/CLI.hpp>
#include <exception>
#include <iostream>
#include <new>

#include "cli_common.h"
#include "collide_command.h"
#include "core/error.h"
#include "eval_command.h"
#include "maps_command.h"
#include "observe_command.h"
#include "oracle_command.h"
#include "rollout_command.h"
#if defined(HEXNAV_WITH_TRAIN)
#include "train_command.h"
#endif

int main(int argc, char** argv) {
  CLI::App app{"hexnav: a batch simulator for goal-conditioned 2D navigation (HEX-PMA)", "hexnav"};
  app.set_version_flag("--version", "hexnav 0.1.0");
  app.require_subcommand(1);

  hexnav::cli::Action action;
  hexnav::cli::add_maps_command(app, &action);
  hexnav::cli::add_observe_command(app, &action);
  hexnav::cli::add_collide_command(app, &action);
  hexnav::cli::add_rollout_command(app, &action);
  hexnav::cli::add_oracle_command(app, &action);
  hexnav::cli::add_eval_commands(app, &action);
#if defined(HEXNAV_WITH_TRAIN)
  hexnav::cli::add_train_command(app, &action);
#endif

  try {
    app.parse(argc, argv);
  } catch (const CLI::ParseError& e) {
    return hexnav::cli::report_parse_error(app, e);
  }
  if (!action) {
    std::cerr << "hexnav: error: no command chosen\nRun 'hexnav --help' for usage.\n";
    return hexnav::cli::kExitUsageError;
  }
  try {
    return action();
  } catch (const hexnav::Error& e) {
    std::cerr << "hexnav: error: " << e.what() << "\n";
  } catch (const std::bad_alloc&) {
    std::cerr << "hexnav: error: out of memory\n";
  } catch (const std::exception& e) {
    std::cerr << "hexnav: internal error: " << e.what() << "\n";
  }
  return hexnav::cli::kExitRuntimeError;
}
