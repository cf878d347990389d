#pragma once
// File helpers shared by the tests that write maps and run the CLI.
#include <sys/wait.h>
#include <unistd.h>

#include <cstdlib>
#include <filesystem>
#include <fstream>
#include <sstream>
#include <string>
#include <vector>

namespace hexnav::test {

// A fresh directory under the system temp dir, removed at scope exit.
struct TempDir {
  std::filesystem::path path;
  explicit TempDir(const std::string& prefix = "hexnav_test") {
    static int counter = 0;
    path = std::filesystem::temp_directory_path() /
           (prefix + "_" + std::to_string(::getpid()) + "_" + std::to_string(counter++));
    std::filesystem::remove_all(path);
    std::filesystem::create_directories(path);
  }
  ~TempDir() {
    std::error_code ec;
    std::filesystem::remove_all(path, ec);
  }
  std::string file(const std::string& name) const { return (path / name).string(); }
};

inline void write_text(const std::string& path, const std::string& text) {
  std::ofstream out(path, std::ios::binary);
  out << text;
}

inline std::string read_text(const std::string& path) {
  std::ifstream in(path, std::ios::binary);
  std::ostringstream ss;
  ss << in.rdbuf();
  return ss.str();
}

// The file starts with the PNG signature.
inline bool is_png(const std::string& path) {
  const std::string bytes = read_text(path);
  return bytes.size() > 8 && bytes.compare(0, 8, "\x89PNG\r\n\x1a\n") == 0;
}

// The argument in single quotes for /bin/sh.
inline std::string shell_quoted(const std::string& arg) {
  std::string q = "'";
  for (char c : arg) q += c == '\'' ? std::string("'\\''") : std::string(1, c);
  return q + "'";
}

struct Run {
  int code = -1;  // exit status, -1 if the program did not exit normally
  std::string out, err;
};

// Runs `program` with `args` and `input` on its stdin; its output goes
// through files in `dir`.
inline Run run_program(const std::string& program, const TempDir& dir, const std::vector<std::string>& args,
                       const std::string& input = "") {
  static int counter = 0;
  const std::string stem = dir.file("run" + std::to_string(counter++));
  write_text(stem + ".in", input);
  std::string command = shell_quoted(program);
  for (const std::string& a : args) command += " " + shell_quoted(a);
  command += " < " + shell_quoted(stem + ".in") + " > " + shell_quoted(stem + ".out") + " 2> " +
             shell_quoted(stem + ".err");
  const int status = std::system(command.c_str());
  Run r;
  r.code = WIFEXITED(status) ? WEXITSTATUS(status) : -1;
  r.out = read_text(stem + ".out");
  r.err = read_text(stem + ".err");
  return r;
}

}  // namespace hexnav::test
