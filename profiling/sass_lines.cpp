#include "profiling/sass_lines.h"

#include <unistd.h>

#include <cctype>
#include <filesystem>
#include <regex>
#include <sstream>
#include <system_error>
#include <vector>

#include "profiling/sass_listing.h"

namespace raylab {

std::string canonical_function_name(std::string_view mangled) {
  // "_GLOBAL__N__" then eight hex digits and "_": the same length kept, so the name's own
  // length prefixes stay right.
  std::string out(mangled);
  static const std::string tag = "_GLOBAL__N__";
  for (size_t at = out.find(tag); at != std::string::npos; at = out.find(tag, at + 1)) {
    const size_t hash = at + tag.size();
    size_t end = hash;
    while (end < out.size() && std::isxdigit(static_cast<unsigned char>(out[end]))) ++end;
    if (end < out.size() && out[end] == '_' && end > hash)
      for (size_t i = hash; i < end; ++i) out[i] = '0';
  }
  return out;
}

SassLineCounts parse_sass_line_info(std::istream& in) {
  static const std::regex function(R"(^\.text\.(\S+):\s*$)");
  static const std::regex file_line(R"re(//## File "([^"]+)", line (\d+))re");
  static const std::regex instruction(R"(^\s*/\*[0-9a-fA-F]+\*/\s+[^;]*;)");
  SassLineCounts counts;
  FunctionLineCounts* current = nullptr;
  std::pair<std::string, uint32_t> where;
  bool placed = false;
  std::smatch m;
  for (std::string line; std::getline(in, line);) {
    if (std::regex_search(line, m, function)) {
      current = &counts[canonical_function_name(m[1].str())];
      placed = false;
    } else if (std::regex_search(line, m, file_line)) {
      where = {m[1].str(), static_cast<uint32_t>(std::stoul(m[2].str()))};
      placed = true;
    } else if (current && placed && std::regex_search(line, m, instruction)) {
      ++(*current)[where];
    }
  }
  return counts;
}

namespace {

// One path ends the other at a '/' (or they are equal): a profile's relative path against the
// compiler's absolute one.
bool same_file(const std::string& a, const std::string& b) {
  const std::string& longer = a.size() >= b.size() ? a : b;
  const std::string& shorter = a.size() >= b.size() ? b : a;
  if (shorter.empty() || longer.compare(longer.size() - shorter.size(), shorter.size(), shorter))
    return false;
  return longer.size() == shorter.size() || shorter.front() == '/' ||
         longer[longer.size() - shorter.size() - 1] == '/';
}

}  // namespace

const FunctionLineCounts* function_line_counts(const SassLineCounts& counts,
                                               const std::string& function) {
  auto f = counts.find(canonical_function_name(function));
  return f == counts.end() ? nullptr : &f->second;
}

uint32_t line_instructions(const FunctionLineCounts& counts, const std::string& file,
                           uint32_t line) {
  uint32_t n = 0;
  for (const auto& [where, count] : counts)
    if (where.second == line && same_file(where.first, file)) n += count;
  return n;
}

std::optional<uint32_t> line_instructions(const SassLineCounts& counts, const std::string& function,
                                          const std::string& file, uint32_t line) {
  const FunctionLineCounts* f = function_line_counts(counts, function);
  if (!f) return std::nullopt;
  return line_instructions(*f, file, line);
}

std::string run_nvdisasm_line_info(const std::string& file, std::string& text) {
  const std::string nvdisasm = find_cuda_tool("nvdisasm", "RAYLAB_NVDISASM");
  if (nvdisasm.empty())
    return "nvdisasm not found (RAYLAB_NVDISASM, PATH, the CUDA toolkit's bin): the per-line "
           "instruction counts need the kernels' SASS with line information";
  namespace fs = std::filesystem;
  std::vector<fs::path> cubins;
  fs::path folder;
  if (fs::path(file).extension() == ".cubin") {
    cubins.push_back(file);
  } else {
    const std::string cuobjdump = find_cuda_tool("cuobjdump", "RAYLAB_CUOBJDUMP");
    if (cuobjdump.empty()) return "cuobjdump not found: the cubins of " + file + " cannot be read";
    folder = fs::temp_directory_path() / ("raylab-cubins-" + std::to_string(getpid()));
    std::error_code ec;
    fs::create_directories(folder, ec);
    if (ec) return "cannot make " + folder.string() + ": " + ec.message();
    std::string out;
    const int status =
        run_capturing("cd " + shell_quoted(folder.string()) + " && " + shell_quoted(cuobjdump) +
                          " -xelf all " + shell_quoted(fs::absolute(file).string()),
                      out);
    if (status != 0) {
      fs::remove_all(folder, ec);
      return cuobjdump + " -xelf all " + file + " failed: " + out.substr(0, 300);
    }
    for (const fs::directory_entry& e : fs::directory_iterator(folder))
      if (e.path().extension() == ".cubin") cubins.push_back(e.path());
  }
  text.clear();
  std::string error;
  for (const fs::path& cubin : cubins) {
    std::string part;
    if (run_capturing(shell_quoted(nvdisasm) + " -g -c " + shell_quoted(cubin.string()), part)) {
      error = nvdisasm + " -g -c " + cubin.filename().string() + " failed: " + part.substr(0, 300);
      break;
    }
    text += part;
  }
  std::error_code ec;
  if (!folder.empty()) fs::remove_all(folder, ec);
  if (error.empty() && cubins.empty()) error = file + " holds no cubin";
  return error;
}

std::string disassemble_sass(const std::string& file, SassListing& listing, SassLineCounts& lines,
                             std::string* no_lines) {
  std::string text;
  const std::string why = run_nvdisasm_line_info(file, text);
  if (why.empty()) {
    std::istringstream opcodes(text), per_line(text);
    listing.merge(parse_cuobjdump_sass(opcodes));
    lines.merge(parse_sass_line_info(per_line));
    return "";
  }
  if (no_lines) *no_lines = why;
  if (std::string e = run_cuobjdump_sass(file, text); !e.empty()) return e;
  std::istringstream opcodes(text);
  listing.merge(parse_cuobjdump_sass(opcodes));
  return "";
}

}  // namespace raylab
