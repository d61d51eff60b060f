// A child process spoken to through two pipes, one line at a time: what the coordinator
// (coordinator.h) holds for each of its workers. The child's stdin and stdout are the pipes,
// its stderr is ours. It dies with us (PR_SET_PDEATHSIG: a coordinator killed with SIGKILL
// leaves no orphan holding a GPU) and ignores SIGINT: Ctrl-C on a terminal reaches the whole
// process group, and only the coordinator decides what a stop means (it tells each worker with
// SIGTERM).
#pragma once

#include <sys/types.h>

#include <chrono>
#include <string>
#include <utility>
#include <vector>

namespace raylab {

class WorkerProcess {
 public:
  // Starts `program` (a path; "/proc/self/exe" is this executable) with `argv` and this
  // process's environment plus `env` (each NAME=VALUE replaces one of ours). Throws
  // std::runtime_error when it cannot fork; a program that cannot be executed exits 127 with
  // the reason on stderr.
  WorkerProcess(const std::string& program, const std::vector<std::string>& argv,
                const std::vector<std::pair<std::string, std::string>>& env);
  ~WorkerProcess();  // a child still running is killed (SIGKILL) and reaped
  WorkerProcess(const WorkerProcess&) = delete;
  WorkerProcess& operator=(const WorkerProcess&) = delete;

  pid_t pid() const { return pid_; }
  int output_fd() const { return from_child_; }  // for poll()

  // Writes `line` and a newline; false when the child no longer reads (it has exited).
  bool send_line(const std::string& line);
  // End of input: the child finishes what it has and exits.
  void close_input();
  // Reads what the child has written and appends its complete lines to `lines`; false at end
  // of file (the child closed its stdout: it has exited or is exiting).
  bool read_lines(std::vector<std::string>& lines);

  void signal(int signal_number);
  // Reaps the child, waiting up to `grace` before killing it, and says how it ended: "exited
  // with code 1", "was killed by signal 9 (Killed)".
  std::string wait_exit(std::chrono::milliseconds grace = std::chrono::seconds(5));
  bool exited() const { return pid_ <= 0; }

 private:
  pid_t pid_ = -1;
  int to_child_ = -1, from_child_ = -1;
  std::string partial_;  // output after the last newline
};

// "exited with code N" / "was killed by signal N (NAME)" for a waitpid() status.
std::string describe_wait_status(int status);

// This executable's path (where /proc/self/exe points), for a worker's argv[0].
std::string current_executable();

}  // namespace raylab
