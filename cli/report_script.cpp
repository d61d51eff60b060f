#include "cli/report_script.h"

#include <spawn.h>
#include <sys/wait.h>
#include <unistd.h>

#include <cerrno>
#include <cstdio>
#include <cstring>
#include <iostream>
#include <stdexcept>

#include "experiments/environment.h"

extern char** environ;

namespace raylab::cli {
namespace {
constexpr const char* kPython = "/usr/bin/python3";
}  // namespace

// Runs `python3 <source_dir>/reports/<script> args...` and returns its exit status.
int run_report_script(const std::string& script, const std::vector<std::string>& args) {
  const std::string path = source_dir() + "/reports/" + script;
  if (access(path.c_str(), R_OK) != 0)
    throw std::runtime_error(path + ": " + std::strerror(errno) +
                             " (set RAYLAB_SOURCE_DIR to the raylab source tree)");
  std::vector<std::string> words = {kPython, path};
  words.insert(words.end(), args.begin(), args.end());
  std::vector<char*> argv;
  for (std::string& w : words) argv.push_back(w.data());
  argv.push_back(nullptr);
  std::cout.flush();
  std::fflush(stdout);
  pid_t pid = 0;
  if (int rc = posix_spawn(&pid, kPython, nullptr, nullptr, argv.data(), environ); rc != 0)
    throw std::runtime_error(std::string("cannot run ") + kPython + ": " + std::strerror(rc) +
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

}  // namespace raylab::cli
