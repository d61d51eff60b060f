// Running another program to its end: raylab's report scripts and the second variant of
// `profile --source --against` (a raylab of its own, so CUPTI starts clean).
#pragma once

#include <string>
#include <vector>

namespace raylab::cli {

struct ChildExit {
  int code = 0;    // the exit status, when it exited
  int signal = 0;  // the signal that stopped it, else 0
  int status() const { return signal ? 128 + signal : code; }
};

// Starts words[0] (a path) with words as its argv and this process's environment, after
// flushing stdout and stderr, and waits for it. Throws std::runtime_error "cannot run
// <words[0]>: <why>" when it cannot be started, or when waiting fails.
ChildExit run_child(std::vector<std::string> words);

}  // namespace raylab::cli
