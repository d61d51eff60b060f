#include "experiments/worker_process.h"

#include <fcntl.h>
#include <sys/prctl.h>
#include <sys/wait.h>
#include <unistd.h>

#include <cerrno>
#include <csignal>
#include <cstring>
#include <filesystem>
#include <stdexcept>
#include <thread>

extern char** environ;

namespace raylab {

namespace {

// sigaction, not signal(): it is safe between fork and exec.
void set_disposition(int signal_number, void (*handler)(int)) {
  struct sigaction action = {};
  action.sa_handler = handler;
  ::sigemptyset(&action.sa_mask);
  ::sigaction(signal_number, &action, nullptr);
}

void close_fd(int& fd) {
  if (fd >= 0) ::close(fd);
  fd = -1;
}

}  // namespace

std::string describe_wait_status(int status) {
  if (WIFEXITED(status)) return "exited with code " + std::to_string(WEXITSTATUS(status));
  if (WIFSIGNALED(status)) {
    int sig = WTERMSIG(status);
    const char* name = ::strsignal(sig);
    return "was killed by signal " + std::to_string(sig) +
           (name ? " (" + std::string(name) + ")" : "");
  }
  return "ended with wait status " + std::to_string(status);
}

std::string current_executable() {
  return std::filesystem::read_symlink("/proc/self/exe").string();
}

WorkerProcess::WorkerProcess(const std::string& program, const std::vector<std::string>& argv,
                             const std::vector<std::pair<std::string, std::string>>& env) {
  if (argv.empty()) throw std::runtime_error("worker: no command");
  // Everything the child needs is built before fork: between fork and exec only
  // async-signal-safe calls are allowed.
  std::vector<std::string> env_text;
  for (char** e = environ; *e; ++e) {
    std::string entry = *e;
    bool replaced = false;
    for (const auto& [name, value] : env)
      replaced = replaced || entry.compare(0, name.size() + 1, name + "=") == 0;
    if (!replaced) env_text.push_back(entry);
  }
  for (const auto& [name, value] : env) env_text.push_back(name + "=" + value);
  std::vector<char*> envp, args;
  for (std::string& e : env_text) envp.push_back(e.data());
  envp.push_back(nullptr);
  const std::string program_copy = program;
  std::vector<std::string> argv_copy = argv;
  for (std::string& a : argv_copy) args.push_back(a.data());
  args.push_back(nullptr);

  int in_pipe[2], out_pipe[2];
  if (::pipe2(in_pipe, O_CLOEXEC) != 0)
    throw std::runtime_error("worker: pipe: " + std::string(std::strerror(errno)));
  if (::pipe2(out_pipe, O_CLOEXEC) != 0) {
    ::close(in_pipe[0]);
    ::close(in_pipe[1]);
    throw std::runtime_error("worker: pipe: " + std::string(std::strerror(errno)));
  }
  pid_t parent = ::getpid();
  pid_t pid = ::fork();
  if (pid < 0) {
    int err = errno;
    for (int fd : {in_pipe[0], in_pipe[1], out_pipe[0], out_pipe[1]}) ::close(fd);
    throw std::runtime_error("worker: fork: " + std::string(std::strerror(err)));
  }
  if (pid == 0) {
    // dup2 clears O_CLOEXEC on the copies; the originals close at exec.
    ::dup2(in_pipe[0], STDIN_FILENO);
    ::dup2(out_pipe[1], STDOUT_FILENO);
    // dup2 onto itself (a coordinator started with stdin or stdout closed) keeps O_CLOEXEC.
    ::fcntl(STDIN_FILENO, F_SETFD, 0);
    ::fcntl(STDOUT_FILENO, F_SETFD, 0);
    ::prctl(PR_SET_PDEATHSIG, SIGKILL);
    if (::getppid() != parent) ::_exit(1);  // the coordinator died before prctl took effect
    set_disposition(SIGINT, SIG_IGN);
    set_disposition(SIGTERM, SIG_DFL);
    set_disposition(SIGPIPE, SIG_DFL);
    ::execve(program_copy.c_str(), args.data(), envp.data());
    const char* what = "raylab: cannot start a worker: exec failed\n";
    ssize_t ignored = ::write(STDERR_FILENO, what, std::strlen(what));
    (void)ignored;
    ::_exit(127);
  }
  pid_ = pid;
  ::close(in_pipe[0]);
  ::close(out_pipe[1]);
  to_child_ = in_pipe[1];
  from_child_ = out_pipe[0];
}

WorkerProcess::~WorkerProcess() {
  close_fd(to_child_);
  if (pid_ > 0) {
    ::kill(pid_, SIGKILL);
    int status;
    while (::waitpid(pid_, &status, 0) < 0 && errno == EINTR) {
    }
  }
  close_fd(from_child_);
}

bool WorkerProcess::send_line(const std::string& line) {
  if (to_child_ < 0) return false;
  std::string text = line + "\n";
  size_t done = 0;
  while (done < text.size()) {
    // The coordinator ignores SIGPIPE while workers run: a dead reader gives EPIPE here.
    ssize_t n = ::write(to_child_, text.data() + done, text.size() - done);
    if (n < 0) {
      if (errno == EINTR) continue;
      return false;
    }
    done += size_t(n);
  }
  return true;
}

void WorkerProcess::close_input() {
  close_fd(to_child_);
}

bool WorkerProcess::read_lines(std::vector<std::string>& lines) {
  char buffer[65536];
  ssize_t n;
  do {
    n = ::read(from_child_, buffer, sizeof(buffer));
  } while (n < 0 && errno == EINTR);
  if (n <= 0) return false;  // end of file, or an error that means the same here
  partial_.append(buffer, size_t(n));
  size_t start = 0, newline;
  while ((newline = partial_.find('\n', start)) != std::string::npos) {
    lines.push_back(partial_.substr(start, newline - start));
    start = newline + 1;
  }
  partial_.erase(0, start);
  return true;
}

void WorkerProcess::signal(int signal_number) {
  if (pid_ > 0) ::kill(pid_, signal_number);
}

std::string WorkerProcess::wait_exit(std::chrono::milliseconds grace) {
  if (pid_ <= 0) return "had already exited";
  close_fd(to_child_);
  int status = 0;
  auto deadline = std::chrono::steady_clock::now() + grace;
  while (true) {
    pid_t r = ::waitpid(pid_, &status, WNOHANG);
    if (r == pid_) break;
    if (r < 0 && errno != EINTR) {
      pid_ = -1;
      return "could not be waited for: " + std::string(std::strerror(errno));
    }
    if (std::chrono::steady_clock::now() >= deadline) {
      ::kill(pid_, SIGKILL);
      while (::waitpid(pid_, &status, 0) < 0 && errno == EINTR) {
      }
      break;
    }
    std::this_thread::sleep_for(std::chrono::milliseconds(5));
  }
  pid_ = -1;
  close_fd(from_child_);
  return describe_wait_status(status);
}

}  // namespace raylab
