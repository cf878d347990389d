#pragma once
// Shared plumbing of the `hexnav` program: how a subcommand hands its work to
// main(), the validators of common options, and exit codes.
#include <CLI/CLI.hpp>
#include <functional>
#include <string>
#include <vector>

namespace hexnav::cli {

// Exit codes: 0 success, 1 runtime error (bad file, failed write, ...),
// 2 usage error (unknown flag, bad value, missing argument).
constexpr int kExitOk = 0;
constexpr int kExitRuntimeError = 1;
constexpr int kExitUsageError = 2;

// What the chosen leaf command runs once the command line parsed; set by its
// CLI11 callback, so main() runs it outside CLI11's error handling.
using Action = std::function<int()>;

// --seed: a decimal unsigned 64-bit integer (CLI11 alone would wrap "-1").
CLI::Validator seed_validator();
// --budget: "simple", "complex" or "PxT" (maps/generators.h parse_budget).
CLI::Validator budget_validator();
// --generator: a family name; with allow_all, also "all".
CLI::Validator generator_validator(bool allow_all);

// Prints a parse error (or the help / version text CLI11 asks for) and
// returns the exit code: 0 for --help and --version, 2 for usage errors,
// which name the command whose --help explains its usage.
int report_parse_error(CLI::App& app, const CLI::ParseError& error);

// "a,b,,c" -> {"a", "b", "c"} (empty items dropped), for list options.
std::vector<std::string> split_commas(const std::string& s);

}  // namespace hexnav::cli
