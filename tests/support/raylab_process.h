// A test fixture that runs the built `raylab` binary: a fresh folder per test, specs written
// into it, the process started with extra environment variables, its output in log.txt, and
// waits on the results file as it grows.
#pragma once

#include <fcntl.h>
#include <gtest/gtest.h>
#include <signal.h>
#include <spawn.h>
#include <sys/wait.h>
#include <unistd.h>

#include <chrono>
#include <cstdlib>
#include <filesystem>
#include <fstream>
#include <map>
#include <nlohmann/json.hpp>
#include <set>
#include <sstream>
#include <string>
#include <thread>
#include <vector>

extern char** environ;

namespace raylab::testing {

class RaylabProcessTest : public ::testing::Test {
 protected:
  // RAYLAB_TEST_BINARY runs a raylab built elsewhere (a test binary carried to the device with
  // its .prebuilt/raylab, whose build folder is not there).
  inline static const std::string kRaylab = [] {
    const char* env = std::getenv("RAYLAB_TEST_BINARY");
    return env && *env ? std::string(env) : std::string(RAYLAB_BINARY_DIR "/raylab");
  }();

  void SetUp() override {
    ASSERT_TRUE(std::filesystem::exists(kRaylab)) << kRaylab << " is not built";
    dir_ = std::filesystem::temp_directory_path() /
           ("raylab_run_" + std::to_string(::getpid()) + "_" +
            ::testing::UnitTest::GetInstance()->current_test_info()->name());
    std::filesystem::remove_all(dir_);
    std::filesystem::create_directories(dir_);
  }
  void TearDown() override {
    if (!HasFailure()) std::filesystem::remove_all(dir_);
  }

  std::string write_spec(const std::string& name, const std::string& text) {
    std::string path = (dir_ / name).string();
    std::ofstream(path) << text;
    return path;
  }

  // Starts raylab with `args` and our environment plus `env` (NAME -> VALUE; an empty VALUE
  // removes NAME), output appended to dir/log.txt, or stdout alone to `stdout_path`; stdin
  // from `stdin_path` when given.
  pid_t start(std::vector<std::string> args, const std::map<std::string, std::string>& env = {},
              const std::string& stdin_path = "", const std::string& stdout_path = "") {
    args.insert(args.begin(), kRaylab);
    std::vector<char*> argv;
    for (auto& a : args) argv.push_back(a.data());
    argv.push_back(nullptr);
    std::vector<std::string> env_text;
    for (char** e = environ; *e; ++e) {
      std::string entry = *e;
      std::string name = entry.substr(0, entry.find('='));
      if (!env.count(name)) env_text.push_back(entry);
    }
    for (const auto& [name, value] : env)
      if (!value.empty()) env_text.push_back(name + "=" + value);
    std::vector<char*> envp;
    for (auto& e : env_text) envp.push_back(e.data());
    envp.push_back(nullptr);
    posix_spawn_file_actions_t actions;
    posix_spawn_file_actions_init(&actions);
    std::string log = (dir_ / "log.txt").string();
    posix_spawn_file_actions_addopen(&actions, 2, log.c_str(), O_WRONLY | O_CREAT | O_APPEND, 0644);
    if (stdout_path.empty())
      posix_spawn_file_actions_adddup2(&actions, 2, 1);
    else
      posix_spawn_file_actions_addopen(&actions, 1, stdout_path.c_str(),
                                       O_WRONLY | O_CREAT | O_TRUNC, 0644);
    if (!stdin_path.empty())
      posix_spawn_file_actions_addopen(&actions, 0, stdin_path.c_str(), O_RDONLY, 0);
    pid_t pid = -1;
    int rc = posix_spawn(&pid, kRaylab.c_str(), &actions, nullptr, argv.data(), envp.data());
    posix_spawn_file_actions_destroy(&actions);
    EXPECT_EQ(rc, 0);
    return pid;
  }

  static int wait_exit(pid_t pid) {
    int status = 0;
    waitpid(pid, &status, 0);
    if (WIFSIGNALED(status)) return 128 + WTERMSIG(status);
    return WEXITSTATUS(status);
  }

  int run(const std::vector<std::string>& args,
          const std::map<std::string, std::string>& env = {}) {
    return wait_exit(start(args, env));
  }

  std::string log() const {
    std::ifstream in(dir_ / "log.txt");
    std::stringstream s;
    s << in.rdbuf();
    return s.str();
  }
  void clear_log() const { std::ofstream(dir_ / "log.txt", std::ios::trunc); }

  static size_t count_lines(const std::string& path) {
    std::ifstream in(path);
    std::string line;
    size_t n = 0;
    while (std::getline(in, line)) n += line.empty() ? 0 : 1;
    return n;
  }

  // Waits until the .jsonl has `lines` lines (header + records), or the process ended.
  static bool wait_for_lines(const std::string& jsonl, size_t lines, pid_t pid) {
    auto deadline = std::chrono::steady_clock::now() + std::chrono::seconds(120);
    while (std::chrono::steady_clock::now() < deadline) {
      if (count_lines(jsonl) >= lines) return true;
      int status;
      if (waitpid(pid, &status, WNOHANG) == pid) return false;
      std::this_thread::sleep_for(std::chrono::milliseconds(2));
    }
    return false;
  }

  static std::multiset<std::string> ids(const std::vector<nlohmann::json>& records) {
    std::multiset<std::string> out;
    for (const nlohmann::json& r : records) out.insert(r["id"].get<std::string>());
    return out;
  }

  std::filesystem::path dir_;
};

}  // namespace raylab::testing
