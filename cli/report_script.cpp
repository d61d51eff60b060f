#include "cli/report_script.h"

#include <spawn.h>
#include <sys/wait.h>
#include <unistd.h>

#include <cerrno>
#include <cstdio>
#include <cstdlib>
#include <cstring>
#include <iostream>
#include <stdexcept>

#include "experiments/environment.h"

extern char** environ;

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
  const char* py = python.c_str();
  if (access(path.c_str(), R_OK) != 0)
    throw std::runtime_error(path + ": " + std::strerror(errno) +
                             " (set RAYLAB_SOURCE_DIR to the raylab source tree)");
  std::vector<std::string> words = {py, path};
  words.insert(words.end(), args.begin(), args.end());
  std::vector<char*> argv;
  for (std::string& w : words) argv.push_back(w.data());
  argv.push_back(nullptr);
  std::cout.flush();
  std::fflush(stdout);
  pid_t pid = 0;
  if (int rc = posix_spawn(&pid, py, nullptr, nullptr, argv.data(), environ); rc != 0)
    throw std::runtime_error(std::string("cannot run ") + py + ": " + std::strerror(rc) +
                             " (install python3, python3-matplotlib and python3-numpy)");
  int status = 0;
  while (waitpid(pid, &status, 0) < 0)
    if (errno != EINTR) throw std::runtime_error(std::string("waitpid: ") + std::strerror(errno));
  if (WIFEXITED(status)) return WEXITSTATUS(status);
  if (WIFSIGNALED(status))
    std::fprintf(stderr, "raylab: error: %s stopped by signal %d\n", script.c_str(),
                 WTERMSIG(status));
  return 1;
}

int run_report_script(const std::string& script, const std::vector<std::string>& args) {
  return run_python_script("reports/" + script, args);
}

}  // namespace raylab::cli
