// Runs the real tool binaries from tests and captures exit code, stdout and stderr.
#pragma once

#include <sys/wait.h>
#include <unistd.h>

#include <cstdio>
#include <cstdlib>
#include <functional>
#include <filesystem>
#include <fstream>
#include <sstream>
#include <string>

#include "shaft/core/error.h"

namespace shaft_test {

struct RunResult {
  int exit_code = -1;
  std::string out, err;
};

inline std::string slurp(const std::string& path) {
  std::ifstream in(path, std::ios::binary);
  std::ostringstream ss;
  ss << in.rdbuf();
  return ss.str();
}

/// A fresh directory under the build tree, removed and recreated per call.
inline std::string scratch_dir(const std::string& name) {
  const std::filesystem::path p = std::filesystem::path(SHAFT_BUILD_DIR) / "test-scratch" / name;
  std::filesystem::remove_all(p);
  std::filesystem::create_directories(p);
  return p.string();
}

/// Runs `exe args` through the shell (args are already quoted as needed).
inline RunResult run(const std::string& exe, const std::string& args) {
  static int counter = 0;
  const std::string base = std::string(SHAFT_BUILD_DIR) + "/test-scratch/run-" + std::to_string(getpid()) + "-" +
                           std::to_string(counter++);
  std::filesystem::create_directories(std::string(SHAFT_BUILD_DIR) + "/test-scratch");
  const std::string cmd = "'" + exe + "' " + args + " >'" + base + ".out' 2>'" + base + ".err' </dev/null";
  const int status = std::system(cmd.c_str());
  RunResult r;
  r.exit_code = WIFEXITED(status) ? WEXITSTATUS(status) : 128 + WTERMSIG(status);
  r.out = slurp(base + ".out");
  r.err = slurp(base + ".err");
  std::remove((base + ".out").c_str());
  std::remove((base + ".err").c_str());
  return r;
}

inline void write_text(const std::string& path, const std::string& text) {
  std::ofstream out(path, std::ios::binary);
  out << text;
}

/// The message of the InputError that `f` throws, or "" when it throws none.
inline std::string input_error_of(const std::function<void()>& f) {
  try {
    f();
  } catch (const shaft::InputError& e) {
    return e.what();
  }
  return "";
}

/// Number of lines in `s` (a trailing newline does not start a line).
inline int line_count(const std::string& s) {
  int n = 0;
  for (char c : s) n += c == '\n';
  if (!s.empty() && s.back() != '\n') ++n;
  return n;
}

}  // namespace shaft_test
