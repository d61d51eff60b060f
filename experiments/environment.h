// What a result must carry to be trusted later: the build and the machine it ran on.
#pragma once

#include <nlohmann/json.hpp>
#include <string>

namespace raylab {

struct BuildInfo {
  std::string version, git_commit, build_type, compiler, cxx_flags, cuda_architectures;
  bool cuda = false, cupti = false, nvtx = false, openmp = false, embree = false;
  int openmp_threads = 0;
};

BuildInfo build_info();
nlohmann::json build_info_json();

// Host: name, CPU model, logical cores, memory. GPUs: from query_gpus(), with driver and
// runtime versions, or the reason there are none.
nlohmann::json host_info_json();
nlohmann::json gpu_info_json();

// Now, as the header's dates are written: "2026-12-13T11:00:00Z".
std::string utc_now_iso();

// Where raylab's own scripts live (reports/*.py, experiments/bench/): $RAYLAB_SOURCE_DIR, else
// the source tree it was built from.
std::string source_dir();

}  // namespace raylab
