#include "cli/report_script.h"

#include <unistd.h>

#include <cerrno>
#include <cstdio>
#include <cstdlib>
#include <cstring>
#include <iostream>
#include <stdexcept>

#include "cli/child_process.h"
#include "experiments/environment.h"

namespace raylab::cli {
namespace {
constexpr const char* kSystemPython = "/usr/bin/python3";

// RAYLAB_PYTHON when set (a machine whose Debian python lacks numpy and matplotlib, as the
// device's image, whose own python3 has them); else the project's virtual environment
// (scripts/install-deps.sh: Debian's python with --system-site-packages, plus the PyPI packages
// Debian lacks, such as flip-evaluator) when it is there, else Debian's python: the reports work
// without the venv and say what is missing.
std::string python_for(const std::string& source) {
  if (const char* python = std::getenv("RAYLAB_PYTHON"); python && *python) return python;
  const std::string venv = source + "/.venv/bin/python3";
  return access(venv.c_str(), X_OK) == 0 ? venv : kSystemPython;
}
}  // namespace

// Runs `python3 <source_dir>/<script> args...` and returns its exit status.
int run_python_script(const std::string& script, const std::vector<std::string>& args) {
  const std::string source = source_dir();
  const std::string path = source + "/" + script;
  const std::string python = python_for(source);
  if (access(path.c_str(), R_OK) != 0)
    throw std::runtime_error(path + ": " + std::strerror(errno) +
                             " (set RAYLAB_SOURCE_DIR to the raylab source tree)");
  ChildExit e;
  try {
    std::vector<std::string> words = {python, path};
    words.insert(words.end(), args.begin(), args.end());
    e = run_child(std::move(words));
  } catch (const std::runtime_error& err) {
    throw std::runtime_error(std::string(err.what()) +
                             " (install python3, python3-matplotlib and python3-numpy)");
  }
  if (e.signal) {
    std::fprintf(stderr, "raylab: error: %s stopped by signal %d\n", script.c_str(), e.signal);
    return 1;
  }
  return e.code;
}

int run_report_script(const std::string& script, const std::vector<std::string>& args) {
  return run_python_script("reports/" + script, args);
}

}  // namespace raylab::cli
