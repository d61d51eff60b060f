// The GPU side of source-level profiling: cubin capture, the SASS metrics pass, the PC sampling
// pass, PC-to-line correlation and the kernel-level check. Call sequences follow
// docs/cupti-metrics.md, section 3, and CUPTI's headers; every CUPTI call is checked and its
// failure becomes the part's one-line reason.
#include "profiling/source_collector.h"

#include <unistd.h>

#include <algorithm>
#include <chrono>
#include <cstdlib>
#include <filesystem>
#include <fstream>
#include <map>
#include <mutex>
#include <optional>
#include <set>
#include <stdexcept>
#include <tuple>
#include <utility>
#include <vector>

#include "profiling/advisor.h"
#include "profiling/cupti_api.h"
#include "profiling/gpu_devices.h"
#include "profiling/metrics_collector.h"
#include "profiling/occupancy.h"
#include "profiling/sass_lines.h"
#include "profiling/sass_listing.h"
#include "renderers/core/stopwatch.h"

#ifdef RAYLAB_HAVE_CUPTI
#include <cuda.h>
#include <cuda_runtime_api.h>
#endif

namespace raylab {

const char* build_source_root() {
#ifdef RAYLAB_SOURCE_ROOT
  return RAYLAB_SOURCE_ROOT;
#else
  return "";
#endif
}

namespace {

using Clock = std::chrono::steady_clock;

nlohmann::json unavailable_part(const std::string& reason) {
  return {{"status", "unavailable"}, {"reason", reason}};
}

// Stall reasons as CUPTI names them carry this prefix; ncu's source view drops it.
constexpr std::string_view kStallPrefix = "smsp__pcsamp_warps_issue_stalled_";
constexpr std::string_view kNotIssuedSuffix = "_not_issued";
constexpr size_t kAdviceFindings = 5;  // a kernel's findings a profile carries

}  // namespace

#ifndef RAYLAB_HAVE_CUPTI

std::string start_cubin_capture() {
  return "raylab was built without CUPTI";
}
void stop_cubin_capture() {}
size_t captured_cubin_count() {
  return 0;
}

nlohmann::json collect_source_profile(const std::function<void()>&, const SourceCollectOptions&,
                                      const std::string&) {
  const std::string reason = "raylab was built without CUPTI";
  return {{"sass", unavailable_part(reason)},
          {"sampling", unavailable_part(reason)},
          {"check", unavailable_part(reason)},
          {"launches", unavailable_part(reason)},
          {"kernels", nlohmann::json::array()}};
}

#else

namespace {

// Runs `undo` when the scope ends, or earlier through run(): CUPTI's enable/disable pairs.
class AtExit {
 public:
  explicit AtExit(std::function<void()> undo) : undo_(std::move(undo)) {}
  ~AtExit() { run(); }
  AtExit(const AtExit&) = delete;
  AtExit& operator=(const AtExit&) = delete;
  void run() {
    if (undo_) std::exchange(undo_, nullptr)();
  }

 private:
  std::function<void()> undo_;
};

// ---------------------------------------------------------------------------------------------
// Cubin capture.

struct CubinStore {
  std::mutex mutex;
  std::map<uint64_t, std::vector<uint8_t> > by_crc;
  CUpti_SubscriberHandle subscriber = nullptr;
  bool subscribed = false;
  std::string error;  // the first failure inside the callback
};
CubinStore& cubins() {
  static CubinStore store;
  return store;
}

void CUPTIAPI on_resource(void*, CUpti_CallbackDomain domain, CUpti_CallbackId cbid,
                          const void* data) {
  if (domain != CUPTI_CB_DOMAIN_RESOURCE || cbid != CUPTI_CBID_RESOURCE_MODULE_LOADED) return;
  const auto* resource = static_cast<const CUpti_ResourceData*>(data);
  const auto* module = static_cast<const CUpti_ModuleResourceData*>(resource->resourceDescriptor);
  if (!module || !module->pCubin || module->cubinSize == 0) return;
  const cupti::Api* a = cupti::api(nullptr);
  if (!a) return;
  CUpti_GetCubinCrcParams crc{};
  crc.size = CUpti_GetCubinCrcParamsSize;
  crc.cubin = module->pCubin;
  crc.cubinSize = module->cubinSize;
  CubinStore& store = cubins();
  std::lock_guard<std::mutex> lock(store.mutex);
  if (auto r = a->cuptiGetCubinCrc(&crc); r != CUPTI_SUCCESS) {
    if (store.error.empty()) store.error = cupti::error_message(*a, "cuptiGetCubinCrc", r);
    return;
  }
  const auto* bytes = reinterpret_cast<const uint8_t*>(module->pCubin);
  store.by_crc.try_emplace(crc.cubinCrc, bytes, bytes + module->cubinSize);
}

const std::vector<uint8_t>* find_cubin(uint64_t crc) {
  CubinStore& store = cubins();
  std::lock_guard<std::mutex> lock(store.mutex);
  auto it = store.by_crc.find(crc);
  if (it != store.by_crc.end()) return &it->second;  // entries are never erased
  // The SASS metrics API reports the CRC in 32 bits (CUpti_SassMetrics_Data::cubinCrc), the
  // CRC call and PC sampling in 64: match on the low half when the whole does not.
  for (const auto& [full, bytes] : store.by_crc)
    if ((full & 0xffffffffu) == (crc & 0xffffffffu)) return &bytes;
  return nullptr;
}

std::string cuda_error(const char* call, cudaError_t e) {
  return std::string(call) + " failed: " + cudaGetErrorName(e) + " (" + cudaGetErrorString(e) + ")";
}

// The current context, through the runtime (raylab does not link libcuda).
std::string current_context(CUcontext& ctx, int& device) {
  if (cudaError_t e = cudaFree(nullptr); e != cudaSuccess)
    return cuda_error("cudaFree(0) (creating the CUDA context)", e);
  if (cudaError_t e = cudaGetDevice(&device); e != cudaSuccess)
    return cuda_error("cudaGetDevice", e);
  void* fn = nullptr;
  cudaDriverEntryPointQueryResult query{};
  cudaError_t e =
      cudaGetDriverEntryPointByVersion("cuCtxGetCurrent", &fn, 12000, cudaEnableDefault, &query);
  if (e != cudaSuccess || !fn || query != cudaDriverEntryPointSuccess)
    return "cannot resolve cuCtxGetCurrent through cudaGetDriverEntryPointByVersion";
  if (reinterpret_cast<CUresult (*)(CUcontext*)>(fn)(&ctx) != CUDA_SUCCESS || !ctx)
    return "no current CUDA context";
  return "";
}

// cuptiProfilerInitialize/DeInitialize around a pass, and the device check for `api`.
class ProfilerScope {
 public:
  explicit ProfilerScope(const cupti::Api& a) : a_(a) {}
  ~ProfilerScope() {
    if (!initialized_) return;
    CUpti_Profiler_DeInitialize_Params p{};
    p.structSize = CUpti_Profiler_DeInitialize_Params_STRUCT_SIZE;
    a_.cuptiProfilerDeInitialize(&p);
  }
  std::string init(int device, CUpti_Profiler_API api, const char* what) {
    CUpti_Profiler_Initialize_Params init{};
    init.structSize = CUpti_Profiler_Initialize_Params_STRUCT_SIZE;
    if (auto r = a_.cuptiProfilerInitialize(&init); r != CUPTI_SUCCESS)
      return cupti::error_message(a_, "cuptiProfilerInitialize", r);
    initialized_ = true;
    CUpti_Profiler_DeviceSupported_Params sup{};
    sup.structSize = CUpti_Profiler_DeviceSupported_Params_STRUCT_SIZE;
    sup.cuDevice = device;
    sup.api = api;
    if (auto r = a_.cuptiProfilerDeviceSupported(&sup); r != CUPTI_SUCCESS)
      return cupti::error_message(a_, "cuptiProfilerDeviceSupported", r);
    if (sup.isSupported != CUPTI_PROFILER_CONFIGURATION_SUPPORTED)
      return std::string(what) + " is not supported on this device" +
             (sup.vGpu != CUPTI_PROFILER_CONFIGURATION_SUPPORTED ? " (vGPU)" : "") +
             (sup.confidentialCompute != CUPTI_PROFILER_CONFIGURATION_SUPPORTED
                  ? " (confidential computing)"
                  : "");
    return "";
  }

 private:
  const cupti::Api& a_;
  bool initialized_ = false;
};

// ---------------------------------------------------------------------------------------------
// The SASS metrics pass.

struct SassPass {
  nlohmann::json part;
  std::vector<PcRecord> records;
};

SassPass run_sass_pass(const cupti::Api& a, const std::function<void()>& work) {
  SassPass out;
  const auto start = Clock::now();
  CUcontext ctx = nullptr;
  int device = 0;
  if (std::string e = current_context(ctx, device); !e.empty()) {
    out.part = unavailable_part(e);
    return out;
  }
  ProfilerScope scope(a);
  if (std::string e = scope.init(device, CUPTI_PROFILER_SASS_METRICS, "the SASS metrics API");
      !e.empty()) {
    out.part = unavailable_part(e);
    return out;
  }
  CUpti_Device_GetChipName_Params chip{};
  chip.structSize = CUpti_Device_GetChipName_Params_STRUCT_SIZE;
  chip.deviceIndex = static_cast<size_t>(device);
  if (auto r = a.cuptiDeviceGetChipName(&chip); r != CUPTI_SUCCESS) {
    out.part = unavailable_part(cupti::error_message(a, "cuptiDeviceGetChipName", r));
    return out;
  }
  // Every SASS metric the chip offers, recorded in the profile: which counters a cause could
  // use is then read off a profile, not guessed.
  nlohmann::json available = nlohmann::json::array();
  {
    CUpti_SassMetrics_GetNumOfMetrics_Params count{};
    count.structSize = CUpti_SassMetrics_GetNumOfMetrics_Params_STRUCT_SIZE;
    count.pChipName = chip.pChipName;
    if (a.cuptiSassMetricsGetNumOfMetrics(&count) == CUPTI_SUCCESS && count.numOfMetrics > 0) {
      std::vector<CUpti_SassMetrics_MetricDetails> list(count.numOfMetrics);
      CUpti_SassMetrics_GetMetrics_Params get{};
      get.structSize = CUpti_SassMetrics_GetMetrics_Params_STRUCT_SIZE;
      get.pChipName = chip.pChipName;
      get.numOfMetrics = list.size();
      get.pMetricsList = list.data();
      if (a.cuptiSassMetricsGetMetrics(&get) == CUPTI_SUCCESS)
        for (const CUpti_SassMetrics_MetricDetails& m : list)
          if (m.pMetricName)
            available.push_back(
                {{"name", m.pMetricName},
                 {"description", m.pMetricDescription ? m.pMetricDescription : ""}});
    }
  }
  std::vector<CUpti_SassMetrics_Config> configs;
  std::map<uint64_t, std::string> name_of;
  std::vector<std::string> configured, unsupported;
  for (const std::string& name : source_sass_metrics()) {
    CUpti_SassMetrics_GetProperties_Params props{};
    props.structSize = CUpti_SassMetrics_GetProperties_Params_STRUCT_SIZE;
    props.pChipName = chip.pChipName;
    props.pMetricName = name.c_str();
    if (a.cuptiSassMetricsGetProperties(&props) != CUPTI_SUCCESS) {
      unsupported.push_back(name);
      continue;
    }
    configs.push_back({props.metric.metricId, CUPTI_SASS_METRICS_OUTPUT_GRANULARITY_GPU});
    name_of[props.metric.metricId] = name;
    configured.push_back(name);
  }
  for (const std::string& required : {source_sass_metrics()[0], source_sass_metrics()[1]})
    if (std::find(configured.begin(), configured.end(), required) == configured.end()) {
      out.part = unavailable_part("the SASS metrics API on " + std::string(chip.pChipName) +
                                  " lacks " + required);
      return out;
    }

  CUpti_SassMetricsSetConfig_Params set{};
  set.structSize = CUpti_SassMetricsSetConfig_Params_STRUCT_SIZE;
  set.numOfMetricConfig = configs.size();
  set.pConfigs = configs.data();
  set.deviceIndex = static_cast<uint32_t>(device);
  if (auto r = a.cuptiSassMetricsSetConfig(&set); r != CUPTI_SUCCESS) {
    out.part = unavailable_part(cupti::error_message(a, "cuptiSassMetricsSetConfig", r));
    return out;
  }
  AtExit unset([&] {
    CUpti_SassMetricsUnsetConfig_Params p{};
    p.structSize = CUpti_SassMetricsUnsetConfig_Params_STRUCT_SIZE;
    p.deviceIndex = static_cast<uint32_t>(device);
    a.cuptiSassMetricsUnsetConfig(&p);
  });

  CUpti_SassMetricsEnable_Params enable{};
  enable.structSize = CUpti_SassMetricsEnable_Params_STRUCT_SIZE;
  enable.ctx = ctx;
  enable.enableLazyPatching = 1;  // patch only what the frame launches
  if (auto r = a.cuptiSassMetricsEnable(&enable); r != CUPTI_SUCCESS) {
    out.part = unavailable_part(cupti::error_message(a, "cuptiSassMetricsEnable", r));
    return out;
  }
  size_t dropped = 0;
  AtExit disable([&] {
    CUpti_SassMetricsDisable_Params p{};
    p.structSize = CUpti_SassMetricsDisable_Params_STRUCT_SIZE;
    p.ctx = ctx;
    a.cuptiSassMetricsDisable(&p);
    dropped = p.numOfDroppedRecords;
  });

  const auto frame_start = Clock::now();
  work();
  if (cudaError_t e = cudaDeviceSynchronize(); e != cudaSuccess) {
    out.part =
        unavailable_part(cuda_error("cudaDeviceSynchronize after the SASS-patched frame", e));
    return out;
  }
  const double frame_ms = ms_since(frame_start);

  CUpti_SassMetricsGetDataProperties_Params props{};
  props.structSize = CUpti_SassMetricsGetDataProperties_Params_STRUCT_SIZE;
  props.ctx = ctx;
  if (auto r = a.cuptiSassMetricsGetDataProperties(&props); r != CUPTI_SUCCESS) {
    out.part = unavailable_part(cupti::error_message(a, "cuptiSassMetricsGetDataProperties", r));
    return out;
  }
  const size_t n = props.numOfPatchedInstructionRecords, instances = props.numOfInstances;
  if (n > 0 && instances > 0) {
    std::vector<CUpti_SassMetrics_Data> data(n);
    std::vector<CUpti_SassMetrics_InstanceValue> values(n * instances);
    for (size_t i = 0; i < n; ++i) {
      data[i].structSize = sizeof(CUpti_SassMetrics_Data);
      data[i].pInstanceValues = &values[i * instances];
    }
    CUpti_SassMetricsFlushData_Params flush{};
    flush.structSize = CUpti_SassMetricsFlushData_Params_STRUCT_SIZE;
    flush.ctx = ctx;
    flush.numOfPatchedInstructionRecords = n;
    flush.numOfInstances = instances;
    flush.pMetricsData = data.data();
    const CUptiResult r = a.cuptiSassMetricsFlushData(&flush);
    // One record per instruction and metric: the same PC comes once per metric.
    std::map<std::tuple<uint64_t, std::string, uint64_t>, PcRecord> by_pc;
    for (size_t i = 0; i < n && r == CUPTI_SUCCESS; ++i) {
      const CUpti_SassMetrics_Data& d = data[i];
      const std::string function = d.functionName ? d.functionName : "";
      PcRecord& rec = by_pc[{d.cubinCrc, function, d.pcOffset}];
      rec.function = function;
      rec.cubin_crc = d.cubinCrc;
      rec.pc_offset = d.pcOffset;
      for (size_t k = 0; k < instances; ++k) {
        auto name = name_of.find(d.pInstanceValues[k].metricId);
        if (name != name_of.end()) rec.counters[name->second] += d.pInstanceValues[k].value;
      }
    }
    for (CUpti_SassMetrics_Data& d : data) std::free(const_cast<char*>(d.functionName));
    if (r != CUPTI_SUCCESS) {
      out.part = unavailable_part(cupti::error_message(a, "cuptiSassMetricsFlushData", r));
      return out;
    }
    for (auto& [key, rec] : by_pc) {
      // A metric that stays zero on an instruction may be left out of its record: every
      // instruction carries every configured counter.
      for (const std::string& m : configured) rec.counters.try_emplace(m, 0);
      out.records.push_back(std::move(rec));
    }
  }
  disable.run();
  out.part = {{"status", "ok"},
              {"reason", ""},
              {"metrics", configured},
              {"unsupported", unsupported},
              {"available", available},
              {"records", n},
              {"instructions", out.records.size()},
              {"dropped_records", dropped},
              {"frame_ms", frame_ms},
              {"pass_ms", ms_since(start)}};
  if (out.records.empty()) {
    out.part["status"] = "unavailable";
    out.part["reason"] = "the SASS metrics API returned no record for the frame";
  }
  return out;
}

// ---------------------------------------------------------------------------------------------
// The PC sampling pass.

struct SamplingPass {
  nlohmann::json part;
  std::vector<PcRecord> records;
};

// A PC sampling buffer of `pcs` records, each with room for every stall reason.
struct SamplingBuffer {
  CUpti_PCSamplingData data{};
  std::vector<CUpti_PCSamplingPCData> pcs;
  std::vector<CUpti_PCSamplingStallReason> reasons;
  SamplingBuffer(size_t count, size_t stall_reasons)
      : pcs(count), reasons(count * std::max<size_t>(stall_reasons, 1)) {
    data.size = sizeof(CUpti_PCSamplingData);
    data.collectNumPcs = count;
    data.pPcData = pcs.data();
    for (size_t i = 0; i < count; ++i) {
      pcs[i].size = sizeof(CUpti_PCSamplingPCData);
      pcs[i].stallReason = &reasons[i * std::max<size_t>(stall_reasons, 1)];
    }
  }
};

SamplingPass run_sampling_pass(const cupti::Api& a, const std::function<void()>& work,
                               int period_log2) {
  SamplingPass out;
  const auto start = Clock::now();
  CUcontext ctx = nullptr;
  int device = 0;
  if (std::string e = current_context(ctx, device); !e.empty()) {
    out.part = unavailable_part(e);
    return out;
  }
  CUpti_PCSamplingEnableParams enable{};
  enable.size = CUpti_PCSamplingEnableParamsSize;
  enable.ctx = ctx;
  if (auto r = a.cuptiPCSamplingEnable(&enable); r != CUPTI_SUCCESS) {
    out.part = unavailable_part(
        cupti::error_message(a, "cuptiPCSamplingEnable", r) +
        (r == CUPTI_ERROR_NOT_SUPPORTED ? " (PC sampling is not supported on this device)" : ""));
    return out;
  }
  AtExit disable([&] {
    CUpti_PCSamplingDisableParams p{};
    p.size = CUpti_PCSamplingDisableParamsSize;
    p.ctx = ctx;
    a.cuptiPCSamplingDisable(&p);
  });

  size_t reason_count = 0;
  CUpti_PCSamplingGetNumStallReasonsParams count{};
  count.size = CUpti_PCSamplingGetNumStallReasonsParamsSize;
  count.ctx = ctx;
  count.numStallReasons = &reason_count;
  if (auto r = a.cuptiPCSamplingGetNumStallReasons(&count); r != CUPTI_SUCCESS) {
    out.part = unavailable_part(cupti::error_message(a, "cuptiPCSamplingGetNumStallReasons", r));
    return out;
  }
  std::vector<uint32_t> reason_index(reason_count);
  std::vector<std::vector<char> > reason_text(reason_count,
                                              std::vector<char>(CUPTI_STALL_REASON_STRING_SIZE));
  std::vector<char*> reason_ptrs(reason_count);
  for (size_t i = 0; i < reason_count; ++i) reason_ptrs[i] = reason_text[i].data();
  CUpti_PCSamplingGetStallReasonsParams names{};
  names.size = CUpti_PCSamplingGetStallReasonsParamsSize;
  names.ctx = ctx;
  names.numStallReasons = reason_count;
  names.stallReasonIndex = reason_index.data();
  names.stallReasons = reason_ptrs.data();
  if (auto r = a.cuptiPCSamplingGetStallReasons(&names); r != CUPTI_SUCCESS) {
    out.part = unavailable_part(cupti::error_message(a, "cuptiPCSamplingGetStallReasons", r));
    return out;
  }
  // index -> short name; the "_not_issued" reasons are a subset of the others (samples of
  // warps that did not issue), so they are left out of the histogram rather than counted twice.
  std::map<uint32_t, std::string> reason_of;
  std::vector<std::string> reason_names;
  for (size_t i = 0; i < reason_count; ++i) {
    std::string name(reason_text[i].data());
    if (name.starts_with(kStallPrefix)) name = name.substr(kStallPrefix.size());
    if (name.ends_with(kNotIssuedSuffix)) continue;
    reason_of[reason_index[i]] = name;
    reason_names.push_back(name);
  }

  // The configuration's buffer holds what CUPTI decodes until it is read; it must hold a whole
  // kernel's PCs, since data is flushed after every kernel in kernel-serialized mode.
  constexpr size_t kBufferPcs = 65536;
  SamplingBuffer config_buffer(kBufferPcs, reason_count);
  std::vector<CUpti_PCSamplingConfigurationInfo> info;
  auto attr = [&](CUpti_PCSamplingConfigurationAttributeType type) -> auto& {
    info.push_back({});
    info.back().attributeType = type;
    return info.back().attributeData;
  };
  // Every stall reason, as CUPTI's samples configure it (the _not_issued ones are dropped when
  // read); the buffers above have room for all of them per PC.
  auto& stall_reasons =
      attr(CUPTI_PC_SAMPLING_CONFIGURATION_ATTR_TYPE_STALL_REASON).stallReasonData;
  stall_reasons.stallReasonCount = reason_count;
  stall_reasons.pStallReasonIndex = reason_index.data();
  attr(CUPTI_PC_SAMPLING_CONFIGURATION_ATTR_TYPE_ENABLE_START_STOP_CONTROL)
      .enableStartStopControlData.enableStartStopControl = 1;
  attr(CUPTI_PC_SAMPLING_CONFIGURATION_ATTR_TYPE_COLLECTION_MODE)
      .collectionModeData.collectionMode = CUPTI_PC_SAMPLING_COLLECTION_MODE_KERNEL_SERIALIZED;
  attr(CUPTI_PC_SAMPLING_CONFIGURATION_ATTR_TYPE_OUTPUT_DATA_FORMAT)
      .outputDataFormatData.outputDataFormat = CUPTI_PC_SAMPLING_OUTPUT_DATA_FORMAT_PARSED;
  attr(CUPTI_PC_SAMPLING_CONFIGURATION_ATTR_TYPE_SAMPLING_DATA_BUFFER)
      .samplingDataBufferData.samplingDataBuffer = &config_buffer.data;
  // 32 bytes a PC and stall reason, for the largest kernels (tens of thousands of PCs).
  attr(CUPTI_PC_SAMPLING_CONFIGURATION_ATTR_TYPE_SCRATCH_BUFFER_SIZE)
      .scratchBufferSizeData.scratchBufferSize = size_t(64) << 20;
  if (period_log2 > 0)
    attr(CUPTI_PC_SAMPLING_CONFIGURATION_ATTR_TYPE_SAMPLING_PERIOD)
        .samplingPeriodData.samplingPeriod = static_cast<uint32_t>(period_log2);
  CUpti_PCSamplingConfigurationInfoParams config{};
  config.size = CUpti_PCSamplingConfigurationInfoParamsSize;
  config.ctx = ctx;
  config.numAttributes = info.size();
  config.pPCSamplingConfigurationInfo = info.data();
  if (auto r = a.cuptiPCSamplingSetConfigurationAttribute(&config); r != CUPTI_SUCCESS) {
    std::string which;
    for (const auto& i : info)
      if (i.attributeStatus != CUPTI_SUCCESS)
        which += (which.empty() ? " (attribute " : ", ") + std::to_string(int(i.attributeType));
    out.part =
        unavailable_part(cupti::error_message(a, "cuptiPCSamplingSetConfigurationAttribute", r) +
                         (which.empty() ? "" : which + ")"));
    return out;
  }
  // The period in force, as CUPTI chose it when not given.
  uint32_t period = static_cast<uint32_t>(period_log2);
  {
    CUpti_PCSamplingConfigurationInfo q{};
    q.attributeType = CUPTI_PC_SAMPLING_CONFIGURATION_ATTR_TYPE_SAMPLING_PERIOD;
    CUpti_PCSamplingConfigurationInfoParams get{};
    get.size = CUpti_PCSamplingConfigurationInfoParamsSize;
    get.ctx = ctx;
    get.numAttributes = 1;
    get.pPCSamplingConfigurationInfo = &q;
    if (a.cuptiPCSamplingGetConfigurationAttribute(&get) == CUPTI_SUCCESS)
      period = q.attributeData.samplingPeriodData.samplingPeriod;
  }

  // Nothing of earlier work may run into the sampled range.
  if (cudaError_t e = cudaDeviceSynchronize(); e != cudaSuccess) {
    out.part = unavailable_part(cuda_error("cudaDeviceSynchronize before the sampled frame", e));
    return out;
  }
  CUpti_PCSamplingStartParams start_params{};
  start_params.size = CUpti_PCSamplingStartParamsSize;
  start_params.ctx = ctx;
  if (auto r = a.cuptiPCSamplingStart(&start_params); r != CUPTI_SUCCESS) {
    out.part = unavailable_part(cupti::error_message(a, "cuptiPCSamplingStart", r));
    return out;
  }
  const auto frame_start = Clock::now();
  work();
  const cudaError_t sync = cudaDeviceSynchronize();
  const double frame_ms = ms_since(frame_start);
  CUpti_PCSamplingStopParams stop{};
  stop.size = CUpti_PCSamplingStopParamsSize;
  stop.ctx = ctx;
  const CUptiResult stopped = a.cuptiPCSamplingStop(&stop);
  if (sync != cudaSuccess) {
    out.part = unavailable_part(cuda_error("cudaDeviceSynchronize after the sampled frame", sync));
    return out;
  }
  if (stopped != CUPTI_SUCCESS) {
    out.part = unavailable_part(cupti::error_message(a, "cuptiPCSamplingStop", stopped));
    return out;
  }

  // What CUPTI decoded at stop is already in the configuration's buffer; each later read
  // (into the same buffer, as CUPTI's own tools read it) brings at most its PCs more, until none
  // remain. Reading only into a buffer of our own returned no sample on an H100 (2026-12-17).
  std::map<std::tuple<uint64_t, std::string, uint64_t>, PcRecord> by_pc;
  std::map<uint64_t, std::pair<uint64_t, uint64_t> > totals_of_range;  // range -> total, dropped
  uint64_t non_user = 0;
  bool buffer_full = false;
  std::set<char*> function_names;
  CUpti_PCSamplingData& data = config_buffer.data;
  const auto consume = [&] {
    buffer_full = buffer_full || data.hardwareBufferFull;
    auto& range = totals_of_range[data.rangeId];
    range.first = std::max(range.first, data.totalSamples);
    range.second = std::max(range.second, data.droppedSamples);
    non_user = std::max(non_user, data.nonUsrKernelsTotalSamples);
    for (size_t i = 0; i < data.totalNumPcs; ++i) {
      const CUpti_PCSamplingPCData& pc = config_buffer.pcs[i];
      if (pc.functionName) function_names.insert(pc.functionName);
      const std::string function = pc.functionName ? pc.functionName : "";
      PcRecord& rec = by_pc[{pc.cubinCrc, function, pc.pcOffset}];
      rec.function = function;
      rec.cubin_crc = pc.cubinCrc;
      rec.pc_offset = pc.pcOffset;
      for (size_t s = 0; s < pc.stallReasonCount; ++s) {
        auto name = reason_of.find(pc.stallReason[s].pcSamplingStallReasonIndex);
        if (name == reason_of.end()) continue;  // a _not_issued reason
        rec.stalls[name->second] += pc.stallReason[s].samples;
        rec.samples += pc.stallReason[s].samples;
      }
    }
  };
  consume();
  size_t reads = 0;
  for (bool first = true; first || data.remainingNumPcs > 0; first = false) {
    if (++reads > 10000) break;
    data.totalNumPcs = 0;
    CUpti_PCSamplingGetDataParams get{};
    get.size = CUpti_PCSamplingGetDataParamsSize;
    get.ctx = ctx;
    get.pcSamplingData = &data;
    const CUptiResult r = a.cuptiPCSamplingGetData(&get);
    if (r == CUPTI_ERROR_OUT_OF_MEMORY) buffer_full = true;
    if (r != CUPTI_SUCCESS && r != CUPTI_ERROR_OUT_OF_MEMORY) {
      for (char* f : function_names) std::free(f);
      out.part = unavailable_part(cupti::error_message(a, "cuptiPCSamplingGetData", r));
      return out;
    }
    consume();
  }
  for (char* f : function_names) std::free(f);
  uint64_t total = 0, dropped = 0;
  for (const auto& [id, t] : totals_of_range) {
    total += t.first;
    dropped += t.second;
  }
  for (auto& [key, rec] : by_pc) out.records.push_back(std::move(rec));
  out.part = {{"status", "ok"},
              {"reason", ""},
              {"period_log2", period},
              {"period_cycles", period > 0 && period < 64 ? (uint64_t(1) << period) : 0},
              {"collection_mode", "kernel-serialized"},
              {"samples", total},
              {"dropped", dropped},
              {"hardware_buffer_full", buffer_full},
              {"non_user_kernel_samples", non_user},
              {"reads", reads},
              {"frame_ms", frame_ms},
              {"pass_ms", ms_since(start)},
              {"stall_reasons", reason_names}};
  if (out.records.empty()) {
    out.part["status"] = "unavailable";
    out.part["reason"] = "PC sampling returned no sample for the frame (" + std::to_string(total) +
                         " samples counted, " + std::to_string(dropped) +
                         " dropped); try a shorter --sampling-period";
  }
  return out;
}

// ---------------------------------------------------------------------------------------------
// Launch shapes: each kernel's grid, block and dynamic shared memory as launched, then its
// registers, local memory and occupancy, for the advisor's occupancy and local-memory causes.
// Driver-API callbacks around the plain frame see every launch, the runtime's included (they
// end in cuLaunchKernel or cuLaunchKernelEx).

struct LaunchShape {
  CUfunction function = nullptr;
  uint32_t grid[3] = {0, 0, 0}, block[3] = {0, 0, 0};
  uint32_t dynamic_shared = 0;
  uint64_t launches = 0;
  bool varied = false;  // a later launch of the same kernel had another shape
};
struct LaunchStore {
  std::mutex mutex;
  std::map<std::string, LaunchShape> by_symbol;
};
LaunchStore& launch_store() {
  static LaunchStore store;
  return store;
}

template <class Params>
LaunchShape shape_of_launch(const Params& p) {
  LaunchShape s;
  s.function = p.f;
  s.grid[0] = p.gridDimX, s.grid[1] = p.gridDimY, s.grid[2] = p.gridDimZ;
  s.block[0] = p.blockDimX, s.block[1] = p.blockDimY, s.block[2] = p.blockDimZ;
  s.dynamic_shared = p.sharedMemBytes;
  return s;
}
template <class Params>
LaunchShape shape_of_launch_ex(const Params& p) {
  LaunchShape s;
  s.function = p.f;
  if (!p.config) return s;
  const CUlaunchConfig& c = *p.config;
  s.grid[0] = c.gridDimX, s.grid[1] = c.gridDimY, s.grid[2] = c.gridDimZ;
  s.block[0] = c.blockDimX, s.block[1] = c.blockDimY, s.block[2] = c.blockDimZ;
  s.dynamic_shared = c.sharedMemBytes;
  return s;
}

void CUPTIAPI on_launch(void*, CUpti_CallbackDomain domain, CUpti_CallbackId cbid,
                        const void* data) {
  if (domain != CUPTI_CB_DOMAIN_DRIVER_API) return;
  const auto* cb = static_cast<const CUpti_CallbackData*>(data);
  if (cb->callbackSite != CUPTI_API_ENTER || !cb->symbolName || !cb->functionParams) return;
  LaunchShape s;
  switch (cbid) {
    case CUPTI_DRIVER_TRACE_CBID_cuLaunchKernel:
      s = shape_of_launch(*static_cast<const cuLaunchKernel_params*>(cb->functionParams));
      break;
    case CUPTI_DRIVER_TRACE_CBID_cuLaunchKernel_ptsz:
      s = shape_of_launch(*static_cast<const cuLaunchKernel_ptsz_params*>(cb->functionParams));
      break;
    case CUPTI_DRIVER_TRACE_CBID_cuLaunchKernelEx:
      s = shape_of_launch_ex(*static_cast<const cuLaunchKernelEx_params*>(cb->functionParams));
      break;
    case CUPTI_DRIVER_TRACE_CBID_cuLaunchKernelEx_ptsz:
      s = shape_of_launch_ex(*static_cast<const cuLaunchKernelEx_ptsz_params*>(cb->functionParams));
      break;
    default:
      return;
  }
  LaunchStore& store = launch_store();
  std::lock_guard<std::mutex> lock(store.mutex);
  LaunchShape& seen = store.by_symbol[cb->symbolName];
  if (seen.launches == 0) {
    seen = s;
  } else if (!std::equal(s.block, s.block + 3, seen.block) ||
             s.dynamic_shared != seen.dynamic_shared) {
    seen.varied = true;
  }
  ++seen.launches;
}

// Runs `work` with the launch callbacks on; "" or why no shape could be taken.
std::string capture_launches(const cupti::Api& a, const std::function<void()>& work) {
  {
    LaunchStore& store = launch_store();
    std::lock_guard<std::mutex> lock(store.mutex);
    store.by_symbol.clear();
  }
  CUpti_SubscriberHandle subscriber = nullptr;
  std::string error;
  if (auto r = a.cuptiSubscribe(&subscriber, &on_launch, nullptr); r != CUPTI_SUCCESS) {
    error = cupti::error_message(a, "cuptiSubscribe (launch shapes)", r);
  } else {
    for (CUpti_CallbackId id :
         {CUPTI_DRIVER_TRACE_CBID_cuLaunchKernel, CUPTI_DRIVER_TRACE_CBID_cuLaunchKernel_ptsz,
          CUPTI_DRIVER_TRACE_CBID_cuLaunchKernelEx, CUPTI_DRIVER_TRACE_CBID_cuLaunchKernelEx_ptsz})
      if (auto r = a.cuptiEnableCallback(1, subscriber, CUPTI_CB_DOMAIN_DRIVER_API, id);
          r != CUPTI_SUCCESS && error.empty())
        error = cupti::error_message(a, "cuptiEnableCallback (kernel launch)", r);
  }
  work();
  cudaDeviceSynchronize();
  if (subscriber) a.cuptiUnsubscribe(subscriber);
  return error;
}

template <class Fn>
Fn* driver_entry(const char* name) {
  void* fn = nullptr;
  cudaDriverEntryPointQueryResult query{};
  if (cudaGetDriverEntryPointByVersion(name, &fn, 12000, cudaEnableDefault, &query) !=
          cudaSuccess ||
      query != cudaDriverEntryPointSuccess)
    return nullptr;
  return reinterpret_cast<Fn*>(fn);
}

// The captured shapes with each kernel's resources and occupancy, by symbol.
std::map<std::string, nlohmann::json> launch_resources(int device) {
  std::map<std::string, nlohmann::json> out;
  using GetAttribute = CUresult(int*, CUfunction_attribute, CUfunction);
  using MaxBlocks = CUresult(int*, CUfunction, int, size_t);
  // The runtime may launch a CUkernel (a library's context-independent handle) cast to a
  // CUfunction; cuFuncGetAttribute refuses those, cuKernelGetAttribute takes them (with the
  // device). The occupancy call accepts both.
  using KernelAttribute = CUresult(int*, CUfunction_attribute, CUkernel, CUdevice);
  using GetDevice = CUresult(CUdevice*, int);
  auto* get_attribute = driver_entry<GetAttribute>("cuFuncGetAttribute");
  auto* kernel_attribute = driver_entry<KernelAttribute>("cuKernelGetAttribute");
  CUdevice cu_device = 0;
  auto* get_device = driver_entry<GetDevice>("cuDeviceGet");
  const bool have_device = get_device && get_device(&cu_device, device) == CUDA_SUCCESS;
  auto* max_blocks = driver_entry<MaxBlocks>("cuOccupancyMaxActiveBlocksPerMultiprocessor");
  cudaDeviceProp prop{};
  const bool have_prop = cudaGetDeviceProperties(&prop, device) == cudaSuccess;
  SmLimits sm;
  if (have_prop) {
    sm.max_threads = static_cast<uint32_t>(prop.maxThreadsPerMultiProcessor);
    sm.max_blocks = static_cast<uint32_t>(prop.maxBlocksPerMultiProcessor);
    sm.registers = static_cast<uint32_t>(prop.regsPerMultiprocessor);
    sm.shared_bytes = static_cast<uint32_t>(prop.sharedMemPerMultiprocessor);
    sm.reserved_shared_per_block = static_cast<uint32_t>(prop.reservedSharedMemPerBlock);
    sm.warp_size = static_cast<uint32_t>(prop.warpSize);
  }
  LaunchStore& store = launch_store();
  std::lock_guard<std::mutex> lock(store.mutex);
  for (const auto& [symbol, s] : store.by_symbol) {
    const uint32_t threads = s.block[0] * s.block[1] * s.block[2];
    nlohmann::json j = {{"grid", {s.grid[0], s.grid[1], s.grid[2]}},
                        {"block", {s.block[0], s.block[1], s.block[2]}},
                        {"threads_per_block", threads},
                        {"dynamic_shared_bytes", s.dynamic_shared},
                        {"launches", s.launches},
                        {"shapes_varied", s.varied}};
    std::string attribute_error;
    auto attribute = [&](CUfunction_attribute which) -> std::optional<int> {
      int v = 0;
      if (!s.function) return std::nullopt;
      const CUresult f =
          get_attribute ? get_attribute(&v, which, s.function) : CUDA_ERROR_NOT_FOUND;
      if (f == CUDA_SUCCESS) return v;
      const CUresult k =
          kernel_attribute && have_device
              ? kernel_attribute(&v, which, reinterpret_cast<CUkernel>(s.function), cu_device)
              : CUDA_ERROR_NOT_FOUND;
      if (k == CUDA_SUCCESS) return v;
      attribute_error = "cuFuncGetAttribute: CUresult " + std::to_string(int(f)) +
                        ", cuKernelGetAttribute: CUresult " + std::to_string(int(k));
      return std::nullopt;
    };
    const auto regs = attribute(CU_FUNC_ATTRIBUTE_NUM_REGS);
    const auto local = attribute(CU_FUNC_ATTRIBUTE_LOCAL_SIZE_BYTES);
    const auto shared = attribute(CU_FUNC_ATTRIBUTE_SHARED_SIZE_BYTES);
    const auto max_threads = attribute(CU_FUNC_ATTRIBUTE_MAX_THREADS_PER_BLOCK);
    auto opt = [](const std::optional<int>& v) {
      return v ? nlohmann::json(*v) : nlohmann::json(nullptr);
    };
    j["registers_per_thread"] = opt(regs);
    j["local_bytes_per_thread"] = opt(local);
    j["static_shared_bytes"] = opt(shared);
    j["max_threads_per_block"] = opt(max_threads);
    if (!attribute_error.empty()) j["attribute_error"] = attribute_error;
    if (regs && shared && have_prop) {
      KernelResources k{threads, static_cast<uint32_t>(*regs),
                        static_cast<uint32_t>(*shared) + s.dynamic_shared};
      j["occupancy"] = to_json(theoretical_occupancy(k, sm));
    }
    int blocks = 0;
    if (max_blocks && s.function &&
        max_blocks(&blocks, s.function, static_cast<int>(threads), s.dynamic_shared) ==
            CUDA_SUCCESS)
      j["cuda_active_blocks"] = blocks;
    out[symbol] = std::move(j);
  }
  return out;
}

// ---------------------------------------------------------------------------------------------
// PC to line.

class Correlator {
 public:
  explicit Correlator(const cupti::Api& a) : a_(a) {}
  SourceLocation operator()(const PcRecord& r) {
    auto key = std::make_tuple(r.cubin_crc, r.function, r.pc_offset);
    if (auto it = cache_.find(key); it != cache_.end()) return it->second;
    SourceLocation loc;
    const std::vector<uint8_t>* cubin = find_cubin(r.cubin_crc);
    if (!cubin) {
      missing_cubins_.insert(r.cubin_crc);
    } else {
      CUpti_GetSassToSourceCorrelationParams p{};
      p.size = CUpti_GetSassToSourceCorrelationParamsSize;
      p.cubin = cubin->data();
      p.cubinSize = cubin->size();
      p.functionName = r.function.c_str();
      p.pcOffset = r.pc_offset;
      if (a_.cuptiGetSassToSourceCorrelation(&p) == CUPTI_SUCCESS && p.lineNumber > 0 &&
          p.fileName) {
        loc.file = normalise_source_path(p.dirName ? p.dirName : "", p.fileName, "");
        loc.line = p.lineNumber;
      }
      std::free(p.fileName);
      std::free(p.dirName);
    }
    cache_.emplace(std::move(key), loc);
    return loc;
  }
  const std::set<uint64_t>& missing_cubins() const { return missing_cubins_; }

 private:
  const cupti::Api& a_;
  std::map<std::tuple<uint64_t, std::string, uint64_t>, SourceLocation> cache_;
  std::set<uint64_t> missing_cubins_;
};

// The range profiler's <metric>.sum per kernel name over the same frame, for the check. A
// metric the range profiler refuses is dropped and named in `skipped`.
std::string kernel_level_counters(const std::function<void()>& work,
                                  const std::vector<std::string>& sass_metrics,
                                  std::map<std::string, std::map<std::string, double> >& out,
                                  std::vector<std::string>& skipped, nlohmann::json& seen) {
  std::vector<std::string> names;
  for (const std::string& m : sass_metrics) names.push_back(m + ".sum");
  for (size_t attempt = 0; attempt <= sass_metrics.size() && !names.empty(); ++attempt) {
    MetricsResult r = collect_gpu_metrics(names, work);
    if (r.status == "ok") {
      // What the range profiler saw, for a check that finds no kernel of a profiled name.
      seen = {{"kernels", nlohmann::json::array()}, {"note", r.reason}};
      for (const KernelMetrics& k : r.kernels) {
        seen["kernels"].push_back(k.name);
        for (const auto& [name, v] : k.values) out[k.name][name] += v.value;
      }
      return "";
    }
    // "metric X is not supported on GH100 (...)": drop X and try again.
    const std::string prefix = "metric ";
    auto bad = std::find_if(names.begin(), names.end(), [&](const std::string& n) {
      return r.reason.starts_with(prefix + n + " is not supported");
    });
    if (bad == names.end()) return r.reason;
    skipped.push_back(*bad);
    names.erase(bad);
  }
  return names.empty() ? "the range profiler supports none of the SASS counters" : "";
}

// Each profiled kernel's cubin disassembled once (disassemble_sass: nvdisasm -g, else cuobjdump
// -sass), its listing added to the kernels, and each function's instructions per line into
// `line_info` where nvdisasm gave them (the advisor's unneeded-features cause: the specialised
// kernels of the same module are in the same cubin).
nlohmann::json list_captured_cubins(nlohmann::json& kernels, SassLineCounts& line_info) {
  std::set<uint64_t> crcs;
  for (const nlohmann::json& k : kernels) crcs.insert(k.value("cubin_crc", uint64_t(0)));
  SassListing listing;
  std::string error;
  for (uint64_t crc : crcs) {
    const std::vector<uint8_t>* cubin = find_cubin(crc);
    if (!cubin) continue;
    const std::filesystem::path file =
        std::filesystem::temp_directory_path() /
        ("raylab-" + std::to_string(getpid()) + "-" + std::to_string(crc) + ".cubin");
    {
      std::ofstream out(file, std::ios::binary);
      out.write(reinterpret_cast<const char*>(cubin->data()),
                static_cast<std::streamsize>(cubin->size()));
    }
    error = disassemble_sass(file.string(), listing, line_info);
    std::error_code ec;
    std::filesystem::remove(file, ec);
    if (!error.empty()) break;
  }
  if (!error.empty()) return unavailable_part(error);
  return listing_part(annotate_with_listing(kernels, listing), "the captured cubins");
}

// The order of the passes: RAYLAB_SOURCE_PASS_ORDER when set (unknown names are ignored, missing
// ones appended), else sampling, check, launches, sass.
std::vector<std::string> source_pass_order() {
  const std::vector<std::string> all = {"sampling", "check", "launches", "sass"};
  std::vector<std::string> order;
  if (const char* env = std::getenv("RAYLAB_SOURCE_PASS_ORDER")) {
    std::string text = env;
    for (size_t start = 0; start <= text.size();) {
      size_t comma = text.find(',', start);
      if (comma == std::string::npos) comma = text.size();
      const std::string name = text.substr(start, comma - start);
      if (std::find(all.begin(), all.end(), name) != all.end() &&
          std::find(order.begin(), order.end(), name) == order.end())
        order.push_back(name);
      start = comma + 1;
    }
  }
  for (const std::string& name : all)
    if (std::find(order.begin(), order.end(), name) == order.end()) order.push_back(name);
  return order;
}

}  // namespace

std::string start_cubin_capture() {
  std::string reason;
  const cupti::Api* a = cupti::api(&reason);
  if (!a) return reason;
  CubinStore& store = cubins();
  std::lock_guard<std::mutex> lock(store.mutex);
  if (store.subscribed) return "";
  // Eager loading makes every module load, and be captured, with the context; lazy loading
  // would load a variant's module at its first launch, after the capture may have ended.
  setenv("CUDA_MODULE_LOADING", "EAGER", /*overwrite=*/0);
  if (auto r = a->cuptiSubscribe(&store.subscriber, &on_resource, nullptr); r != CUPTI_SUCCESS)
    return cupti::error_message(*a, "cuptiSubscribe (module capture)", r);
  if (auto r = a->cuptiEnableCallback(1, store.subscriber, CUPTI_CB_DOMAIN_RESOURCE,
                                      CUPTI_CBID_RESOURCE_MODULE_LOADED);
      r != CUPTI_SUCCESS) {
    a->cuptiUnsubscribe(store.subscriber);
    return cupti::error_message(*a, "cuptiEnableCallback (module loaded)", r);
  }
  store.subscribed = true;
  return "";
}

void stop_cubin_capture() {
  const cupti::Api* a = cupti::api(nullptr);
  CubinStore& store = cubins();
  std::lock_guard<std::mutex> lock(store.mutex);
  if (!a || !store.subscribed) return;
  a->cuptiUnsubscribe(store.subscriber);
  store.subscribed = false;
}

size_t captured_cubin_count() {
  CubinStore& store = cubins();
  std::lock_guard<std::mutex> lock(store.mutex);
  return store.by_crc.size();
}

nlohmann::json collect_source_profile(const std::function<void()>& work,
                                      const SourceCollectOptions& options,
                                      const std::string& source_root) {
  nlohmann::json doc = {{"kernels", nlohmann::json::array()}};
  auto all_unavailable = [&](const std::string& reason) {
    doc["sass"] = unavailable_part(reason);
    doc["sampling"] = unavailable_part(reason);
    doc["check"] = unavailable_part(reason);
    doc["launches"] = unavailable_part(reason);
    return doc;
  };
  // Before any CUPTI call: without a driver some of them crash (docs/cupti-metrics.md, 5).
  GpuInventory gpus = query_gpus();
  if (gpus.devices.empty()) return all_unavailable("no CUDA device: " + gpus.reason_none);
  std::string reason;
  const cupti::Api* a = cupti::api(&reason);
  if (!a) return all_unavailable(reason);
  // The module callbacks have all fired with the context (eager loading); the range profiler
  // below needs the process's one subscription.
  stop_cubin_capture();
  if (captured_cubin_count() == 0)
    return all_unavailable(
        "no module cubin was captured: source profiling must start before the process's first "
        "CUDA call (start_cubin_capture)");

  // A plain frame for the cost comparison.
  const auto plain_start = Clock::now();
  work();
  cudaDeviceSynchronize();
  const double frame_ms = ms_since(plain_start);

  // The passes, each over one more frame. PC sampling and the range profiler go before the SASS
  // metrics pass: on an H100 (73a4e0a, CUPTI 13.0) both returned nothing for frames that
  // followed a SASS pass in the same process (0 samples; no range), while the SASS pass
  // itself worked after them. RAYLAB_SOURCE_PASS_ORDER (a comma list of sampling, check,
  // launches, sass) reorders them, to find such interactions on a new toolkit.
  std::vector<PcRecord> records;
  std::vector<std::string> sass_metrics;
  std::map<std::string, nlohmann::json> launches;
  std::map<std::string, std::map<std::string, double> > level;
  std::vector<std::string> level_skipped;
  nlohmann::json level_seen;
  std::string level_error = "not run";
  doc["sass"] = {{"status", "not requested"}};
  doc["sampling"] = {{"status", "not requested"}};
  doc["check"] = {{"status", "not requested"}};
  const std::vector<std::string> order = source_pass_order();
  doc["pass_order"] = order;
  for (const std::string& pass : order) {
    if (pass == "launches") {
      // With the launch callbacks on: each kernel's launch shape and resources.
      if (std::string e = capture_launches(*a, work); !e.empty()) {
        doc["launches"] = unavailable_part(e);
      } else {
        int device = 0;
        cudaGetDevice(&device);
        launches = launch_resources(device);
        doc["launches"] = {{"status", launches.empty() ? "unavailable" : "ok"},
                           {"reason", launches.empty() ? "no kernel launch was seen" : ""},
                           {"kernels", launches.size()}};
      }
    } else if (pass == "sass" && options.sass) {
      SassPass sass = run_sass_pass(*a, work);
      doc["sass"] = sass.part;
      if (sass.part["status"] == "ok")
        sass_metrics = sass.part["metrics"].get<std::vector<std::string> >();
      records.insert(records.end(), sass.records.begin(), sass.records.end());
    } else if (pass == "sampling" && options.sampling) {
      SamplingPass sampling = run_sampling_pass(*a, work, options.sampling_period_log2);
      doc["sampling"] = sampling.part;
      records.insert(records.end(), sampling.records.begin(), sampling.records.end());
    } else if (pass == "check" && options.kernel_level_check && options.sass) {
      // Every counter the SASS pass may configure; those the range profiler refuses are
      // dropped and named, those the SASS pass then lacks are not compared.
      level_error =
          kernel_level_counters(work, source_sass_metrics(), level, level_skipped, level_seen);
    }
  }

  Correlator correlate(*a);
  SourceFileCache code(source_root);
  std::vector<KernelSourceProfile> kernels = aggregate_by_line(
      records, std::ref(correlate), source_root,
      [&](const std::string& file, uint32_t line) { return code.line(file, line); });

  if (options.kernel_level_check && !sass_metrics.empty() && level_error != "not run") {
    if (!level_error.empty()) {
      doc["check"] = unavailable_part(level_error);
    } else {
      // Counters the range profiler lacks are not checked, and say so.
      std::vector<KernelSourceProfile> checked = kernels;
      for (KernelSourceProfile& k : checked) {
        for (const std::string& s : level_skipped) {
          const std::string metric = s.substr(0, s.size() - 4);
          k.totals.erase(metric);
          k.unattributed.counters.erase(metric);
          for (LineProfile& l : k.lines) l.counters.erase(metric);
        }
      }
      bool ok = false;
      nlohmann::json rows = check_against_kernel_level(checked, level, ok);
      doc["check"] = {{"status", ok ? "ok" : "failed"},
                      {"reason", ok ? "" : "a per-line sum differs from the kernel-level counter"},
                      {"not_checked", level_skipped},
                      {"kernel_level", level_seen},
                      {"rows", rows}};
    }
  }

  for (const KernelSourceProfile& k : kernels) {
    nlohmann::json j = to_json(k);
    if (auto it = launches.find(k.function); it != launches.end()) j["launch"] = it->second;
    doc["kernels"].push_back(std::move(j));
  }
  if (!correlate.missing_cubins().empty()) {
    std::string crcs;
    for (uint64_t c : correlate.missing_cubins())
      crcs += (crcs.empty() ? "" : ", ") + std::to_string(c);
    doc["missing_cubins"] = crcs;
  }
  // The fp64 and conversion counters the chip's SASS metrics lack, from the SASS of the very
  // cubins that ran (sass_listing.h); without cuobjdump the part says so and the advisor names
  // the counters it could not read.
  SassLineCounts line_info;
  doc["sass_listing"] = list_captured_cubins(doc["kernels"], line_info);
  // The advisor's top findings per kernel (profiling/advisor.h), from what was just measured.
  // A failure here must not cost the measured profile: it is recorded instead.
  try {
    AdviseContext context;
    context.pixels = options.pixels;
    context.scene_features = options.scene_features;
    context.line_info = line_info.empty() ? nullptr : &line_info;
    doc["advice"] = advice_for_kernels(doc["kernels"], kAdviceFindings, context);
  } catch (const std::exception& e) {
    doc["advice"] = {{"error", e.what()}};
  }
  const double sass_ms = doc["sass"].value("frame_ms", 0.0);
  const double sampling_ms = doc["sampling"].value("frame_ms", 0.0);
  doc["costs"] = {{"frame_ms", frame_ms},
                  {"sass_pass_ms", doc["sass"].value("pass_ms", 0.0)},
                  {"sampling_pass_ms", doc["sampling"].value("pass_ms", 0.0)},
                  {"sass_frame_ms", sass_ms},
                  {"sampling_frame_ms", sampling_ms},
                  {"sass_pass_x_frame", frame_ms > 0 ? sass_ms / frame_ms : 0.0},
                  {"sampling_pass_x_frame", frame_ms > 0 ? sampling_ms / frame_ms : 0.0}};
  return doc;
}

#endif  // RAYLAB_HAVE_CUPTI

}  // namespace raylab
