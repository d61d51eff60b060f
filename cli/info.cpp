// raylab info: what this build can do and what it sees.
#include <cstdio>
#include <iostream>
#include <memory>

#include "cli/command.h"
#include "experiments/environment.h"
#include "renderers/registry.h"
#include "renderers/scene/scene.h"

namespace raylab::cli {
namespace {

nlohmann::json variants_json() {
  nlohmann::json list = nlohmann::json::array();
  for (const VariantInfo& v : Registry::instance().variants())
    list.push_back({{"name", v.name},
                    {"description", v.description},
                    {"device", v.device == Device::Cuda ? "cuda" : "cpu"},
                    {"precision", v.precision},
                    {"supports", describe_features(v.supported_features)},
                    {"max_depth", v.max_depth}});
  return list;
}

void print_text(const nlohmann::json& j) {
  const auto& b = j["build"];
  const auto& f = b["features"];
  std::printf("raylab %s (commit %s, %s build)\n", b["version"].get<std::string>().c_str(),
              b["git_commit"].get<std::string>().c_str(),
              b["build_type"].get<std::string>().c_str());
  std::printf("compiler: %s\n\n", b["compiler"].get<std::string>().c_str());
  auto yes = [](bool v) { return v ? "yes" : "no"; };
  std::printf("features:\n");
  std::printf("  CUDA     %s%s\n", yes(f["cuda"].get<bool>()),
              f["cuda"].get<bool>()
                  ? (" (sm_" + f["cuda_architectures"].get<std::string>() + ")").c_str()
                  : "");
  std::printf("  CUPTI    %s\n", yes(f["cupti"].get<bool>()));
  std::printf("  NVTX     %s\n", yes(f["nvtx"].get<bool>()));
  std::printf("  OpenMP   %s (%d threads)\n", yes(f["openmp"].get<bool>()),
              f["openmp_threads"].get<int>());
  std::printf("  Embree   %s\n\n", yes(f["embree"].get<bool>()));

  std::printf("variants:\n");
  for (const auto& v : j["variants"])
    std::printf("  %-16s %-4s %-5s depth<=%-3d %s\n      supports: %s\n",
                v["name"].get<std::string>().c_str(), v["device"].get<std::string>().c_str(),
                v["precision"].get<std::string>().c_str(), v["max_depth"].get<int>(),
                v["description"].get<std::string>().c_str(),
                v["supports"].get<std::string>().c_str());
  if (j["variants"].empty()) std::printf("  (none registered)\n");

  const auto& g = j["gpus"];
  std::printf("\nCUDA devices (driver %s, runtime %s):\n",
              g["driver_version"].get<std::string>().c_str(),
              g["runtime_version"].get<std::string>().c_str());
  if (g["devices"].empty())
    std::printf("  none: %s\n", g["reason_none"].get<std::string>().c_str());
  for (const auto& d : g["devices"])
    std::printf("  [%d] %s, compute capability %s, %.1f GiB, %d SMs\n", d["index"].get<int>(),
                d["name"].get<std::string>().c_str(),
                d["compute_capability"].get<std::string>().c_str(),
                d["memory_bytes"].get<double>() / (1024.0 * 1024 * 1024), d["sm_count"].get<int>());
  const auto& h = j["host"];
  std::printf("\nhost: %s, %s, %d logical cores\n", h["hostname"].get<std::string>().c_str(),
              h["cpu_model"].get<std::string>().c_str(), h["logical_cores"].get<int>());
}

const CommandRegistrar kInfo{
    0, [](CLI::App& app) {
      auto* cmd = app.add_subcommand(
          "info",
          "Print the version, build features, registered variants and visible CUDA devices");
      auto as_json = std::make_shared<bool>(false);
      cmd->add_flag("--json", *as_json, "Print the same as JSON");
      cmd->callback([as_json] {
        nlohmann::json j = {{"build", build_info_json()},
                            {"variants", variants_json()},
                            {"gpus", gpu_info_json()},
                            {"host", host_info_json()}};
        if (*as_json)
          std::cout << j.dump(2) << "\n";
        else
          print_text(j);
      });
    }};

}  // namespace
}  // namespace raylab::cli
