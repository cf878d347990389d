#include "figures.h"

#include <cstdlib>
#include <filesystem>
#include <fstream>
#include <sstream>
#include <system_error>

namespace fs = std::filesystem;

namespace hexnav::cli {

namespace {

std::string shell_quoted(const std::string& s) {
  std::string q = "'";
  for (char c : s) q += c == '\'' ? std::string("'\\''") : std::string(1, c);
  return q + "'";
}

}  // namespace

std::string plots_package_root() {
  std::error_code ec;
  const fs::path program = fs::read_symlink("/proc/self/exe", ec);
  if (ec) return "";
  const fs::path dir = program.parent_path();
  for (const fs::path& root : {dir / ".." / "bindings", dir / ".." / "share" / "hexnav" / "python"}) {
    if (fs::is_regular_file(root / "hexnav" / "plots.py", ec)) return fs::weakly_canonical(root, ec).string();
  }
  return "";
}

namespace {

// The environment a python3 call of this program runs with.
std::string python_environment() {
  std::string env = "MPLBACKEND=Agg ";
  const std::string root = plots_package_root();
  if (!root.empty()) {
    const char* old = std::getenv("PYTHONPATH");
    env += "PYTHONPATH=" + shell_quoted(root + (old && *old ? ":" + std::string(old) : std::string())) + " ";
  }
  return env;
}

}  // namespace

bool run_python(const std::vector<std::string>& args, const std::string& log, std::string* printed) {
  std::string cmd = python_environment() + "python3";
  for (const std::string& a : args) cmd += " " + shell_quoted(a);
  const std::string out = log + ".out";
  cmd += " >" + shell_quoted(out) + " 2>" + shell_quoted(log);
  const int status = std::system(cmd.c_str());
  std::ifstream in(out);
  std::stringstream text;
  text << in.rdbuf();
  *printed = text.str();
  while (!printed->empty() && (printed->back() == '\n' || printed->back() == ' ')) printed->pop_back();
  std::error_code ec;
  fs::remove(out, ec);
  if (status == 0 && fs::file_size(log, ec) == 0) fs::remove(log, ec);
  return status == 0;
}

std::string run_plots(const std::vector<std::string>& args, const std::string& log) {
  const std::string probe = python_environment() + "python3 -c 'import matplotlib, hexnav.plots' >/dev/null 2>&1";
  if (std::system(probe.c_str()) != 0) {
    if (std::system("python3 -c 'import matplotlib' >/dev/null 2>&1") != 0)
      return "skipped (python3 with matplotlib is not available: pip install matplotlib, or ./setup.sh)";
    return "skipped (no hexnav Python package beside this program or on python3's path: pip install ., or "
           "PYTHONPATH=<build>/bindings)";
  }
  std::vector<std::string> command = {"-m", "hexnav.plots"};
  command.insert(command.end(), args.begin(), args.end());
  std::string drawn;
  if (!run_python(command, log, &drawn)) return "skipped (python3 -m hexnav.plots failed; see " + log + ")";
  return drawn.empty() ? "drawn" : drawn;
}

}  // namespace hexnav::cli
