// Subcommands register themselves (one file each: info.cpp, scene.cpp, render.cpp, ...), so the
// executable's main needs no list. A command's callback throws on failure; main turns the
// exception into one "raylab: error: ..." line and a non-zero exit.
#pragma once

#include <CLI/CLI.hpp>
#include <functional>
#include <stdexcept>
#include <string>

namespace raylab::cli {

// Exit codes: 0 ok, 1 the work failed, 2 bad usage or bad input.
class UsageError : public std::runtime_error {
 public:
  using std::runtime_error::runtime_error;
};

// Thrown by a command that has already printed its outcome and only sets the exit code.
struct ExitCode {
  int code;
};

struct CommandRegistrar {
  // `order` fixes where the command appears in --help.
  CommandRegistrar(int order, std::function<void(CLI::App&)> add);
};

}  // namespace raylab::cli
