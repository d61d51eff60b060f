// An NVTX injection library for tests. Loaded by NVTX itself when NVTX_INJECTION64_PATH names
// it (before the process's first NVTX call); it records domain creation, pushes, pops and marks
// as lines "push\t<domain>\t<message>", "pop\t<domain>", "mark\t<domain>\t<message>", which a
// test reads back through the exported raylab_nvtx_recorder_* functions (dlsym).
#include <nvtx3/nvToolsExt.h>

#include <cstddef>
#include <cstring>
#include <deque>
#include <mutex>
#include <string>
#include <vector>

namespace {

std::mutex g_mutex;
std::deque<std::string> g_domains;  // a domain handle is a pointer to its name here
std::vector<std::string> g_events;

const char* domain_name(nvtxDomainHandle_t domain) {
  return domain ? reinterpret_cast<const std::string*>(domain)->c_str() : "(global)";
}

std::string message_of(const nvtxEventAttributes_t* attr) {
  if (!attr) return "";
  switch (attr->messageType) {
    case NVTX_MESSAGE_TYPE_ASCII:
      return attr->message.ascii ? attr->message.ascii : "";
    case NVTX_MESSAGE_TYPE_REGISTERED:
      // Registered strings are handed out as pointers to our copies (see register_string).
      return attr->message.registered
                 ? reinterpret_cast<const std::string*>(attr->message.registered)->c_str()
                 : "";
    default:
      return "(non-ascii message)";
  }
}

void record(std::string line) {
  std::lock_guard<std::mutex> lock(g_mutex);
  g_events.push_back(std::move(line));
}

nvtxDomainHandle_t NVTX_API create_domain(const char* name) {
  std::lock_guard<std::mutex> lock(g_mutex);
  g_domains.emplace_back(name ? name : "");
  g_events.push_back("domain\t" + g_domains.back());
  return reinterpret_cast<nvtxDomainHandle_t>(&g_domains.back());
}
void NVTX_API destroy_domain(nvtxDomainHandle_t) {}
nvtxStringHandle_t NVTX_API register_string(nvtxDomainHandle_t, const char* s) {
  std::lock_guard<std::mutex> lock(g_mutex);
  g_domains.emplace_back(s ? s : "");  // deque: stable addresses
  return reinterpret_cast<nvtxStringHandle_t>(&g_domains.back());
}
int NVTX_API domain_push(nvtxDomainHandle_t d, const nvtxEventAttributes_t* attr) {
  record(std::string("push\t") + domain_name(d) + "\t" + message_of(attr));
  return 0;
}
int NVTX_API domain_pop(nvtxDomainHandle_t d) {
  record(std::string("pop\t") + domain_name(d));
  return 0;
}
void NVTX_API domain_mark(nvtxDomainHandle_t d, const nvtxEventAttributes_t* attr) {
  record(std::string("mark\t") + domain_name(d) + "\t" + message_of(attr));
}
int NVTX_API global_push_ex(const nvtxEventAttributes_t* attr) {
  return domain_push(nullptr, attr);
}
int NVTX_API global_push_a(const char* message) {
  record(std::string("push\t(global)\t") + (message ? message : ""));
  return 0;
}
int NVTX_API global_pop() {
  return domain_pop(nullptr);
}

bool install(NvtxGetExportTableFunc_t get_export_table, NvtxCallbackModule module,
             const std::vector<std::pair<unsigned, NvtxFunctionPointer>>& slots) {
  auto* callbacks =
      static_cast<const NvtxExportTableCallbacks*>(get_export_table(NVTX_ETID_CALLBACKS));
  if (!callbacks) return false;
  NvtxFunctionTable table = nullptr;
  unsigned size = 0;
  if (!callbacks->GetModuleFunctionTable(module, &table, &size) || !table) return false;
  for (const auto& [id, fn] : slots)
    if (id < size && table[id]) *table[id] = fn;
  return true;
}

template <typename F>
NvtxFunctionPointer as_slot(F f) {
  return reinterpret_cast<NvtxFunctionPointer>(f);
}

}  // namespace

extern "C" {

__attribute__((visibility("default"))) int InitializeInjectionNvtx2(
    NvtxGetExportTableFunc_t get_export_table) {
  bool ok = install(get_export_table, NVTX_CB_MODULE_CORE2,
                    {{NVTX_CBID_CORE2_DomainCreateA, as_slot(&create_domain)},
                     {NVTX_CBID_CORE2_DomainDestroy, as_slot(&destroy_domain)},
                     {NVTX_CBID_CORE2_DomainRegisterStringA, as_slot(&register_string)},
                     {NVTX_CBID_CORE2_DomainRangePushEx, as_slot(&domain_push)},
                     {NVTX_CBID_CORE2_DomainRangePop, as_slot(&domain_pop)},
                     {NVTX_CBID_CORE2_DomainMarkEx, as_slot(&domain_mark)}});
  ok = install(get_export_table, NVTX_CB_MODULE_CORE,
               {{NVTX_CBID_CORE_RangePushEx, as_slot(&global_push_ex)},
                {NVTX_CBID_CORE_RangePushA, as_slot(&global_push_a)},
                {NVTX_CBID_CORE_RangePop, as_slot(&global_pop)}}) &&
       ok;
  return ok ? 1 : 0;
}

__attribute__((visibility("default"))) size_t raylab_nvtx_recorder_count() {
  std::lock_guard<std::mutex> lock(g_mutex);
  return g_events.size();
}

// Copies event `index` into `buffer` (NUL-terminated, truncated to `size`); returns its length.
__attribute__((visibility("default"))) size_t raylab_nvtx_recorder_event(size_t index, char* buffer,
                                                                         size_t size) {
  std::lock_guard<std::mutex> lock(g_mutex);
  if (index >= g_events.size()) return 0;
  const std::string& e = g_events[index];
  if (buffer && size > 0) {
    size_t n = e.size() < size - 1 ? e.size() : size - 1;
    std::memcpy(buffer, e.data(), n);
    buffer[n] = '\0';
  }
  return e.size();
}

__attribute__((visibility("default"))) void raylab_nvtx_recorder_clear() {
  std::lock_guard<std::mutex> lock(g_mutex);
  g_events.clear();
}

}  // extern "C"
