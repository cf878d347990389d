#pragma once
// Every chart of the command line (training curves, evaluation figures)
// comes from one place: the Python package's plotting module, hexnav.plots
// (bindings/hexnav/plots.py, matplotlib). The package is found beside this
// program, never through the source tree: <program>/../bindings in a build
// tree, <program>/../share/hexnav/python where `cmake --install` put it, or
// wherever python3 already imports it from (a pip-installed wheel).
#include <string>
#include <vector>

namespace hexnav::cli {

// Runs `python3 -m hexnav.plots ARGS...` with its output and errors in
// LOG (removed when empty); returns the line to print: what it drew, or
// plainly why nothing was drawn (no python3 with matplotlib, no hexnav
// package, the module's own error). Never throws: the CSV and JSON that
// the figures come from are written either way.
std::string run_plots(const std::vector<std::string>& args, const std::string& log);

// Runs `python3 ARGS...` with the hexnav package beside this program on its
// path: its output in *printed (trailing blanks cut), its errors in LOG
// (removed when empty). Returns whether it exited 0.
bool run_python(const std::vector<std::string>& args, const std::string& log, std::string* printed);

// The folder of the hexnav package's parent beside this program, or ""
// where there is none (python3's own path is then searched).
std::string plots_package_root();

}  // namespace hexnav::cli
