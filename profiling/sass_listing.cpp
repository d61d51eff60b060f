#include "profiling/sass_listing.h"

#include <unistd.h>

#include <array>
#include <cstdio>
#include <cstdlib>
#include <filesystem>
#include <regex>
#include <set>
#include <sstream>

#include "profiling/sass_lines.h"

namespace raylab {
namespace {

std::string_view base_of(std::string_view opcode) {
  return opcode.substr(0, opcode.find('.'));
}

bool executable(const std::filesystem::path& p) {
  return !p.empty() && access(p.c_str(), X_OK) == 0;
}

}  // namespace

std::string find_cuda_tool(const char* name, const char* env_var) {
  if (const char* env = std::getenv(env_var); env && *env) return env;
  if (const char* path = std::getenv("PATH")) {
    std::stringstream dirs(path);
    for (std::string dir; std::getline(dirs, dir, ':');)
      if (executable(std::filesystem::path(dir) / name))
        return (std::filesystem::path(dir) / name).string();
  }
#ifdef RAYLAB_CUDA_BIN_DIR
  if (executable(std::filesystem::path(RAYLAB_CUDA_BIN_DIR) / name))
    return (std::filesystem::path(RAYLAB_CUDA_BIN_DIR) / name).string();
#endif
  const std::filesystem::path usual = std::filesystem::path("/usr/local/cuda/bin") / name;
  return executable(usual) ? usual.string() : "";
}

std::string shell_quoted(const std::string& s) {
  std::string out = "'";
  for (char c : s) out += c == '\'' ? std::string("'\\''") : std::string(1, c);
  return out + "'";
}

int run_capturing(const std::string& command, std::string& text) {
  FILE* pipe = popen((command + " 2>&1").c_str(), "r");
  if (!pipe) return -1;
  text.clear();
  std::array<char, 65536> buf;
  for (size_t n; (n = std::fread(buf.data(), 1, buf.size(), pipe)) > 0;) text.append(buf.data(), n);
  return pclose(pipe);
}

SassClass classify_sass_opcode(std::string_view opcode) {
  static const std::set<std::string_view> fp64 = {"DADD",  "DMUL", "DFMA", "DSETP",
                                                  "DMNMX", "DSET", "DMMA"};
  static const std::set<std::string_view> conversion = {"F2F",  "F2I", "I2F", "F2IP",
                                                        "I2FP", "I2I", "FRND"};
  const std::string_view base = base_of(opcode);
  if (fp64.count(base)) return SassClass::kFp64;
  if (conversion.count(base)) return SassClass::kConversion;
  return SassClass::kOther;
}

SassListing parse_cuobjdump_sass(std::istream& in) {
  // "        /*0a10*/  @!P0 DFMA R4, R2, R6, R4 ;   /* 0x... */": offset, then the instruction
  // up to its semicolon; the encoding's own lines have no instruction.
  static const std::regex instruction(R"(^\s*/\*([0-9a-fA-F]+)\*/\s+([^;]*?)\s*;)");
  static const std::regex predicate(R"(^@!?U?P[T0-9]+\s+)");
  // cuobjdump names a function "Function : NAME"; nvdisasm opens its code with "NAME:" after
  // its section's ".text.NAME:" (the same instructions, without encodings).
  static const std::regex function(R"(^\s*Function\s*:\s*(\S+))");
  static const std::regex nvdisasm_function(R"(^\.text\.(\S+):\s*$)");
  SassListing listing;
  std::set<std::string> ambiguous;
  std::string current;
  std::map<uint64_t, std::string> code;
  auto finish = [&] {
    if (current.empty()) return;
    auto [it, inserted] = listing.try_emplace(current, code);
    if (!inserted && it->second != code) ambiguous.insert(current);
    current.clear();
    code.clear();
  };
  std::smatch m;
  for (std::string line; std::getline(in, line);) {
    if (std::regex_search(line, m, function) || std::regex_search(line, m, nvdisasm_function)) {
      finish();
      current = canonical_function_name(m[1].str());
    } else if (line.find("code for sm_") != std::string::npos ||
               line.find("Fatbin ") != std::string::npos) {
      finish();
    } else if (!current.empty() && std::regex_search(line, m, instruction)) {
      const uint64_t offset = std::stoull(m[1].str(), nullptr, 16);
      std::string text = std::regex_replace(m[2].str(), predicate, "");
      code[offset] = text.substr(0, text.find_first_of(" \t"));
    }
  }
  finish();
  for (const std::string& name : ambiguous) listing.erase(name);
  return listing;
}

std::string run_cuobjdump_sass(const std::string& file, std::string& text) {
  const std::string tool = find_cuda_tool("cuobjdump", "RAYLAB_CUOBJDUMP");
  if (tool.empty())
    return "cuobjdump not found (RAYLAB_CUOBJDUMP, PATH, the CUDA toolkit's bin): the fp64 "
           "and conversion counters need the kernels' SASS";
  const int status = run_capturing(shell_quoted(tool) + " -sass " + shell_quoted(file), text);
  if (status != 0) {
    const std::string tail = text.substr(text.size() > 300 ? text.size() - 300 : 0);
    return tool + " -sass " + file + " failed: " + tail;
  }
  return "";
}

ListingAnnotation annotate_with_listing(nlohmann::json& kernels, const SassListing& listing) {
  ListingAnnotation a;
  for (nlohmann::json& k : kernels) {
    const std::string function = k.value("function", "");
    auto code = listing.find(canonical_function_name(function));
    if (code == listing.end()) {
      a.not_listed.push_back(k.value("name", function));
      continue;
    }
    uint64_t fp64_total = 0, conversion_total = 0;
    for (nlohmann::json& l : k["lines"]) {
      if (!l.contains("pc_offsets") || !l.contains("pc_thread_inst_executed")) continue;
      const auto offsets = l["pc_offsets"].get<std::vector<uint64_t>>();
      const auto threads = l["pc_thread_inst_executed"].get<std::vector<uint64_t>>();
      uint64_t fp64 = 0, conversion = 0;
      for (size_t i = 0; i < offsets.size() && i < threads.size(); ++i) {
        auto op = code->second.find(offsets[i]);
        if (op == code->second.end()) {
          ++a.offsets_not_listed;
          continue;
        }
        switch (classify_sass_opcode(op->second)) {
          case SassClass::kFp64:
            fp64 += threads[i];
            break;
          case SassClass::kConversion:
            conversion += threads[i];
            break;
          case SassClass::kOther:
            break;
        }
      }
      l["counters"][kListingFp64] = fp64;
      l["counters"][kListingConversion] = conversion;
      fp64_total += fp64;
      conversion_total += conversion;
    }
    k["totals"][kListingFp64] = fp64_total;
    k["totals"][kListingConversion] = conversion_total;
    ++a.kernels;
  }
  return a;
}

nlohmann::json listing_part(const ListingAnnotation& a, const std::string& source) {
  return {{"status", a.kernels ? "ok" : "unavailable"},
          {"reason", a.kernels ? "" : "the listing has none of the profile's kernels"},
          {"source", source},
          {"kernels", a.kernels},
          {"not_listed", a.not_listed},
          {"offsets_not_listed", a.offsets_not_listed},
          {"counters", {kListingFp64, kListingConversion}}};
}

}  // namespace raylab
