// CUPTI Activity API tracing with range attribution through external correlation ids
// (docs/cupti-metrics.md, section 4). CUPTI's activity state is process-wide, so is ours: one
// trace at a time.
#include "profiling/activity_trace.h"

#include <cxxabi.h>

#include <atomic>
#include <cstdlib>
#include <map>
#include <mutex>
#include <string_view>
#include <unordered_map>

#include "profiling/cupti_api.h"
#include "profiling/gpu_devices.h"
#include "profiling/nvtx.h"

namespace raylab {

std::string short_kernel_name(const std::string& symbol) {
  std::string name = symbol;
  int status = 0;
  if (char* demangled = abi::__cxa_demangle(symbol.c_str(), nullptr, nullptr, &status)) {
    if (status == 0) name = demangled;
    std::free(demangled);
  }
  // Cut the parameter list, then the return type and namespaces, at template depth 0.
  int depth = 0;
  size_t args = std::string::npos, start = 0;
  for (size_t i = 0; i < name.size(); ++i) {
    char c = name[i];
    if (c == '<') ++depth;
    if (c == '>' && depth > 0) --depth;
    if (depth != 0) continue;
    // nvcc puts a .cu file's internal kernels in an anonymous namespace: a name segment, not
    // the parameter list.
    static constexpr std::string_view kAnonymous = "(anonymous namespace)";
    if (name.compare(i, kAnonymous.size(), kAnonymous) == 0) {
      i += kAnonymous.size() - 1;
      continue;
    }
    if (c == '(' && i > 0) {
      args = i;
      break;
    }
    if (c == ' ') start = i + 1;
    if (c == ':' && i + 1 < name.size() && name[i + 1] == ':') start = i + 2;
  }
  name = name.substr(0, args);
  return start < name.size() ? name.substr(start) : name;
}

#ifdef RAYLAB_HAVE_CUPTI
namespace {

struct RawKernel {
  std::string name;
  uint64_t start = 0, end = 0;
  uint32_t correlation = 0;
  uint32_t shared_memory_config_bytes = 0;
  uint32_t registers_per_thread = 0;
};
struct RawMemcpy {
  uint8_t kind = 0;
  uint64_t bytes = 0, start = 0, end = 0;
  uint32_t correlation = 0;
};

// Everything the CUPTI threads and the traced threads share.
struct TraceState {
  std::mutex mutex;
  std::vector<RawKernel> kernels;
  std::vector<RawMemcpy> memcpys;
  std::unordered_map<uint32_t, uint64_t> external_of;  // CUDA correlation id -> range id
  std::unordered_map<std::string, uint64_t> range_ids;
  std::vector<std::string> range_names{""};  // id 0: no range
  const cupti::Api* api = nullptr;
};
TraceState g_state;
std::atomic<bool> g_trace_in_use{false};

constexpr size_t kBufferBytes = 8u << 20;
constexpr CUpti_ActivityKind kKinds[] = {
    CUPTI_ACTIVITY_KIND_CONCURRENT_KERNEL, CUPTI_ACTIVITY_KIND_MEMCPY,
    // External correlation records only precede API records, so API tracing is on too.
    CUPTI_ACTIVITY_KIND_RUNTIME, CUPTI_ACTIVITY_KIND_EXTERNAL_CORRELATION};

void CUPTIAPI request_buffer(uint8_t** buffer, size_t* size, size_t* max_records) {
  *buffer = static_cast<uint8_t*>(std::aligned_alloc(8, kBufferBytes));
  *size = *buffer ? kBufferBytes : 0;
  *max_records = 0;
}

void CUPTIAPI complete_buffer(CUcontext, uint32_t, uint8_t* buffer, size_t, size_t valid) {
  const cupti::Api* a = g_state.api;
  if (a && buffer && valid > 0) {
    std::lock_guard<std::mutex> lock(g_state.mutex);
    CUpti_Activity* record = nullptr;
    while (a->cuptiActivityGetNextRecord(buffer, valid, &record) == CUPTI_SUCCESS) {
      switch (record->kind) {
        case CUPTI_ACTIVITY_KIND_CONCURRENT_KERNEL:
        case CUPTI_ACTIVITY_KIND_KERNEL: {
          const auto* k = reinterpret_cast<const CUpti_ActivityKernel10*>(record);
          g_state.kernels.push_back({k->name ? short_kernel_name(k->name) : "", k->start, k->end,
                                     k->correlationId, k->sharedMemoryExecuted,
                                     k->registersPerThread});
          break;
        }
        case CUPTI_ACTIVITY_KIND_MEMCPY: {
          const auto* m = reinterpret_cast<const CUpti_ActivityMemcpy6*>(record);
          g_state.memcpys.push_back({m->copyKind, m->bytes, m->start, m->end, m->correlationId});
          break;
        }
        case CUPTI_ACTIVITY_KIND_EXTERNAL_CORRELATION: {
          const auto* e = reinterpret_cast<const CUpti_ActivityExternalCorrelation*>(record);
          if (e->externalKind == CUPTI_EXTERNAL_CORRELATION_KIND_CUSTOM0)
            g_state.external_of[e->correlationId] = e->externalId;
          break;
        }
        default:
          break;
      }
    }
  }
  std::free(buffer);
}

// NvtxRange's hook: a range name becomes a stable id on CUPTI's external-correlation stack.
void range_hook(const char* name_or_null) {
  const cupti::Api* a = g_state.api;
  if (!a) return;
  if (name_or_null) {
    uint64_t id;
    {
      std::lock_guard<std::mutex> lock(g_state.mutex);
      auto [it, added] = g_state.range_ids.try_emplace(name_or_null, g_state.range_names.size());
      if (added) g_state.range_names.push_back(name_or_null);
      id = it->second;
    }
    a->cuptiActivityPushExternalCorrelationId(CUPTI_EXTERNAL_CORRELATION_KIND_CUSTOM0, id);
  } else {
    uint64_t last = 0;
    a->cuptiActivityPopExternalCorrelationId(CUPTI_EXTERNAL_CORRELATION_KIND_CUSTOM0, &last);
  }
}

std::string memcpy_kind(uint8_t kind) {
  switch (kind) {
    case CUPTI_ACTIVITY_MEMCPY_KIND_HTOD:
      return "HtoD";
    case CUPTI_ACTIVITY_MEMCPY_KIND_DTOH:
      return "DtoH";
    case CUPTI_ACTIVITY_MEMCPY_KIND_HTOA:
      return "HtoA";
    case CUPTI_ACTIVITY_MEMCPY_KIND_ATOH:
      return "AtoH";
    case CUPTI_ACTIVITY_MEMCPY_KIND_ATOA:
      return "AtoA";
    case CUPTI_ACTIVITY_MEMCPY_KIND_ATOD:
      return "AtoD";
    case CUPTI_ACTIVITY_MEMCPY_KIND_DTOA:
      return "DtoA";
    case CUPTI_ACTIVITY_MEMCPY_KIND_DTOD:
      return "DtoD";
    case CUPTI_ACTIVITY_MEMCPY_KIND_HTOH:
      return "HtoH";
    case CUPTI_ACTIVITY_MEMCPY_KIND_PTOP:
      return "PtoP";
    default:
      return "unknown";
  }
}

// Caller holds g_state.mutex.
std::string range_of(uint32_t correlation) {
  auto it = g_state.external_of.find(correlation);
  if (it == g_state.external_of.end() || it->second >= g_state.range_names.size()) return "";
  return g_state.range_names[it->second];
}

void flush(const cupti::Api* a) {
  if (a) a->cuptiActivityFlushAll(CUPTI_ACTIVITY_FLAG_FLUSH_FORCED);
}

}  // namespace

ActivityTrace::ActivityTrace() {
  if (g_trace_in_use.exchange(true)) {
    reason_ = "another ActivityTrace is active in this process (CUPTI allows one)";
    return;
  }
  // Before any CUPTI call: without a driver some of them crash (docs/cupti-metrics.md, 5).
  GpuInventory gpus = query_gpus();
  if (gpus.devices.empty()) {
    reason_ = "no CUDA device: " + gpus.reason_none;
    g_trace_in_use = false;
    return;
  }
  const cupti::Api* a = cupti::api(&reason_);
  if (!a) {
    g_trace_in_use = false;
    return;
  }
  g_state.api = a;
  if (auto r = a->cuptiActivityRegisterCallbacks(&request_buffer, &complete_buffer);
      r != CUPTI_SUCCESS) {
    reason_ = cupti::error_message(*a, "cuptiActivityRegisterCallbacks", r);
    g_state.api = nullptr;
    g_trace_in_use = false;
    return;
  }
  for (CUpti_ActivityKind kind : kKinds) {
    if (auto r = a->cuptiActivityEnable(kind); r != CUPTI_SUCCESS) {
      reason_ = cupti::error_message(*a, "cuptiActivityEnable", r);
      for (CUpti_ActivityKind k : kKinds) a->cuptiActivityDisable(k);
      g_state.api = nullptr;
      g_trace_in_use = false;
      return;
    }
  }
  nvtx_detail::g_range_hook.store(&range_hook, std::memory_order_release);
  available_ = true;
}

ActivityTrace::~ActivityTrace() {
  if (!available_) return;
  nvtx_detail::g_range_hook.store(nullptr, std::memory_order_release);
  const cupti::Api* a = g_state.api;
  flush(a);
  for (CUpti_ActivityKind kind : kKinds) a->cuptiActivityDisable(kind);
  {
    std::lock_guard<std::mutex> lock(g_state.mutex);
    g_state.kernels.clear();
    g_state.memcpys.clear();
    g_state.external_of.clear();
  }
  // g_state.api stays set: ranges opened during the trace still pop through the hook.
  g_trace_in_use = false;
}

bool ActivityTrace::available() const {
  return available_;
}
std::string ActivityTrace::reason() const {
  return reason_;
}

std::vector<KernelRecord> ActivityTrace::kernels() {
  std::vector<KernelRecord> out;
  if (!available_) return out;
  flush(g_state.api);
  std::lock_guard<std::mutex> lock(g_state.mutex);
  for (const RawKernel& k : g_state.kernels)
    out.push_back({k.name, range_of(k.correlation), static_cast<double>(k.start),
                   static_cast<double>(k.end), k.shared_memory_config_bytes,
                   k.registers_per_thread});
  g_state.kernels.clear();
  return out;
}

std::vector<MemcpyRecord> ActivityTrace::memcpys() {
  std::vector<MemcpyRecord> out;
  if (!available_) return out;
  flush(g_state.api);
  std::lock_guard<std::mutex> lock(g_state.mutex);
  for (const RawMemcpy& m : g_state.memcpys)
    out.push_back({memcpy_kind(m.kind), m.bytes, static_cast<double>(m.start),
                   static_cast<double>(m.end), range_of(m.correlation)});
  g_state.memcpys.clear();
  return out;
}

#else  // !RAYLAB_HAVE_CUPTI

ActivityTrace::ActivityTrace() : reason_("raylab was built without CUPTI") {}
ActivityTrace::~ActivityTrace() = default;
bool ActivityTrace::available() const {
  return false;
}
std::string ActivityTrace::reason() const {
  return reason_;
}
std::vector<KernelRecord> ActivityTrace::kernels() {
  return {};
}
std::vector<MemcpyRecord> ActivityTrace::memcpys() {
  return {};
}

#endif

}  // namespace raylab
