#include <algorithm>
#include <cstdio>
#include <exception>
#include <vector>

#include "cli/command.h"

namespace raylab::cli {
namespace {
struct Entry {
  int order;
  std::function<void(CLI::App&)> add;
};
std::vector<Entry>& entries() {
  static std::vector<Entry> list;
  return list;
}
}  // namespace

CommandRegistrar::CommandRegistrar(int order, std::function<void(CLI::App&)> add) {
  entries().push_back({order, std::move(add)});
}
}  // namespace raylab::cli

int main(int argc, char** argv) {
  using namespace raylab::cli;
  CLI::App app{
      "raylab: a profiling testbed for GPU ray tracing. Renders scenes with CPU and CUDA "
      "variants, sweeps experiments, collects CUPTI metrics, and reports tables and charts.",
      "raylab"};
  app.require_subcommand(1);
  app.set_version_flag("--version", std::string(RAYLAB_VERSION));
  auto& list = entries();
  std::stable_sort(list.begin(), list.end(),
                   [](const Entry& a, const Entry& b) { return a.order < b.order; });
  for (const Entry& e : list) e.add(app);
  try {
    app.parse(argc, argv);
  } catch (const CLI::ParseError& e) {
    int code = app.exit(e);
    return code == 0 ? 0 : 2;
  } catch (const ExitCode& e) {
    return e.code;
  } catch (const UsageError& e) {
    std::fprintf(stderr, "raylab: error: %s\n", e.what());
    return 2;
  } catch (const std::exception& e) {
    std::fprintf(stderr, "raylab: error: %s\n", e.what());
    return 1;
  }
  return 0;
}
