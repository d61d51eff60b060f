#include "experiments/environment.h"

#include <omp.h>
#include <unistd.h>

#include <cstdlib>
#include <ctime>
#include <fstream>
#include <string>
#include <thread>

#include "profiling/gpu_devices.h"

namespace raylab {

#if defined(__clang__)
constexpr const char* kCompiler = "clang " __clang_version__;
#elif defined(__GNUC__)
constexpr const char* kCompiler = "g++ " __VERSION__;
#else
constexpr const char* kCompiler = "unknown";
#endif

BuildInfo build_info() {
  // Constructed, not assigned: g++ 12 misreads assigning these literals (-Wrestrict).
  BuildInfo b{.version = RAYLAB_VERSION,
              .git_commit = RAYLAB_GIT_COMMIT,
              .build_type = RAYLAB_BUILD_TYPE,
              .compiler = kCompiler,
              .cxx_flags = RAYLAB_CXX_FLAGS,
              .cuda_architectures = RAYLAB_CUDA_ARCHS};
#ifdef RAYLAB_HAVE_CUDA
  b.cuda = true;
#endif
#ifdef RAYLAB_HAVE_CUPTI
  b.cupti = true;
#endif
#ifdef RAYLAB_HAVE_NVTX
  b.nvtx = true;
#endif
#ifdef _OPENMP
  b.openmp = true;
  b.openmp_threads = omp_get_max_threads();
#endif
#ifdef RAYLAB_HAVE_EMBREE
  b.embree = true;
#endif
  return b;
}

nlohmann::json build_info_json() {
  BuildInfo b = build_info();
  nlohmann::json j = {{"version", b.version},       {"git_commit", b.git_commit},
                      {"build_type", b.build_type}, {"compiler", b.compiler},
                      {"cxx_flags", b.cxx_flags}};
  j["features"] = {{"cuda", b.cuda},
                   {"cuda_architectures", b.cuda ? b.cuda_architectures : ""},
                   {"cupti", b.cupti},
                   {"nvtx", b.nvtx},
                   {"openmp", b.openmp},
                   {"openmp_threads", b.openmp_threads},
                   {"embree", b.embree}};
  return j;
}

static std::string cpu_model() {
  std::ifstream in("/proc/cpuinfo");
  std::string line;
  while (std::getline(in, line)) {
    if (line.rfind("model name", 0) == 0) {
      auto colon = line.find(':');
      if (colon != std::string::npos) return line.substr(line.find_first_not_of(" ", colon + 1));
    }
  }
  return "unknown";
}

nlohmann::json host_info_json() {
  char host[256] = {0};
  gethostname(host, sizeof(host) - 1);
  long pages = sysconf(_SC_PHYS_PAGES), page = sysconf(_SC_PAGE_SIZE);
  return {{"hostname", host},
          {"cpu_model", cpu_model()},
          {"logical_cores", std::thread::hardware_concurrency()},
          {"memory_bytes", double(pages) * double(page)}};
}

nlohmann::json gpu_info_json() {
  GpuInventory inv = query_gpus();
  nlohmann::json j = {{"driver_version", cuda_version_string(inv.driver_version)},
                      {"runtime_version", cuda_version_string(inv.runtime_version)},
                      {"devices", nlohmann::json::array()}};
  if (inv.devices.empty()) j["reason_none"] = inv.reason_none;
  for (const GpuDevice& d : inv.devices)
    j["devices"].push_back(
        {{"index", d.index},
         {"name", d.name},
         {"compute_capability", std::to_string(d.cc_major) + "." + std::to_string(d.cc_minor)},
         {"memory_bytes", d.memory_bytes},
         {"sm_count", d.sm_count},
         {"sm_clock_khz", d.sm_clock_khz},
         {"memory_clock_khz", d.memory_clock_khz},
         {"memory_bus_bits", d.memory_bus_bits},
         {"uuid", d.uuid}});
  return j;
}

std::string utc_now_iso() {
  std::time_t now = std::time(nullptr);
  std::tm tm{};
  gmtime_r(&now, &tm);
  char text[32];
  std::strftime(text, sizeof(text), "%Y-%m-%dT%H:%M:%SZ", &tm);
  return text;
}

std::string source_dir() {
  if (const char* env = std::getenv("RAYLAB_SOURCE_DIR")) return env;
  return RAYLAB_SOURCE_DIR;
}

}  // namespace raylab
