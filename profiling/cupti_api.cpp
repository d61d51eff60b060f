#include "profiling/cupti_api.h"

#ifdef RAYLAB_HAVE_CUPTI

#include <dlfcn.h>

#include <mutex>
#include <vector>

namespace raylab::cupti {
namespace {

struct Loaded {
  Api api;
  bool ok = false;
  std::string reason;
};

Loaded load() {
  Loaded l;
  // The toolkit's copy first (the one raylab was built against), then whatever the loader
  // finds, so an installed driver-side CUPTI also works.
  std::vector<std::string> candidates;
#ifdef RAYLAB_CUPTI_LIBRARY_PATH
  candidates.push_back(RAYLAB_CUPTI_LIBRARY_PATH);
#endif
  candidates.push_back("libcupti.so.13");
  candidates.push_back("libcupti.so");
  void* handle = nullptr;
  std::string errors;
  for (const std::string& path : candidates) {
    handle = dlopen(path.c_str(), RTLD_NOW | RTLD_GLOBAL);
    if (handle) break;
    const char* e = dlerror();
    errors += (errors.empty() ? "" : "; ") + std::string(e ? e : path);
  }
  if (!handle) {
    l.reason = "CUPTI missing at run time (" + errors +
               "); install the CUDA toolkit's CUPTI or add its lib directory to LD_LIBRARY_PATH";
    return l;
  }
#define RAYLAB_CUPTI_LOAD(fn)                                                        \
  l.api.fn = reinterpret_cast<decltype(&::fn)>(dlsym(handle, #fn));                  \
  if (!l.api.fn) {                                                                   \
    l.reason = "CUPTI at run time lacks " #fn " (raylab needs CUPTI 13.0 or newer)"; \
    return l;                                                                        \
  }
  RAYLAB_CUPTI_FUNCTIONS(RAYLAB_CUPTI_LOAD)
#undef RAYLAB_CUPTI_LOAD
  l.ok = true;
  return l;
}

}  // namespace

const Api* api(std::string* reason) {
  static const Loaded loaded = load();  // thread-safe, and never unloaded: CUPTI threads live on
  if (!loaded.ok) {
    if (reason) *reason = loaded.reason;
    return nullptr;
  }
  return &loaded.api;
}

std::string error_message(const Api& a, const char* call, CUptiResult result) {
  const char* text = nullptr;
  if (a.cuptiGetResultString(result, &text) != CUPTI_SUCCESS || !text) text = "unknown error";
  std::string msg = std::string(call) + " failed: " + text;
  switch (result) {
    case CUPTI_ERROR_INSUFFICIENT_PRIVILEGES:
      msg +=
          " (ERR_NVGPUCTRPERM: GPU performance counters are restricted to admin users; run as "
          "root or with CAP_PERFMON/CAP_SYS_ADMIN, or set 'options nvidia "
          "NVreg_RestrictProfilingToAdminUsers=0' in /etc/modprobe.d and reload the driver; a "
          "container needs --cap-add=SYS_ADMIN or a host that allows it)";
      break;
    case CUPTI_ERROR_VIRTUALIZED_DEVICE_INSUFFICIENT_PRIVILEGES:
      msg += " (vGPU: enable profiling for this VM on the hypervisor)";
      break;
    case CUPTI_ERROR_HARDWARE_BUSY:
      msg +=
          " (the counters are held by another profiler or DCGM: stop ncu/nsys, or run "
          "'dcgmi profile --pause')";
      break;
    case CUPTI_ERROR_MULTIPLE_SUBSCRIBERS_NOT_SUPPORTED:
      msg +=
          " (another CUPTI client is attached to this process: do not run raylab under ncu or "
          "nsys)";
      break;
    case CUPTI_ERROR_MIG_DEVICE_NOT_SUPPORTED:
      msg += " (profiling a MIG instance is not supported)";
      break;
    case CUPTI_ERROR_CONFIDENTIAL_COMPUTING_NOT_SUPPORTED:
      msg += " (confidential computing mode blocks profiling)";
      break;
    case CUPTI_ERROR_INVALID_METRIC_NAME:
      msg += " (a metric is not supported on this device)";
      break;
    default:
      break;
  }
  return msg;
}

}  // namespace raylab::cupti

#endif  // RAYLAB_HAVE_CUPTI
