// Static instructions per source line of every function in a binary, from `nvdisasm -g` (its
// "//## File ..., line N" comments: the line each instruction was compiled from, innermost
// for inlined code, as CUPTI's source correlation places it). The advisor uses them to ask what
// a kernel compiled for fewer features would still run on a line (docs/advisor.md,
// "unneeded-features"), without profiling that kernel. On the H100 profiles of 7e3839d these
// counts equal each line's PC count in the source profile, for every line of both cuda-bvh
// kernels but one (the function's final self-branch, which CUPTI does not list).
#pragma once

#include <cstdint>
#include <istream>
#include <map>
#include <optional>
#include <string>
#include <string_view>
#include <utility>

#include "profiling/sass_listing.h"

namespace raylab {

// A mangled name with its anonymous namespaces' hashes zeroed: `_GLOBAL__N__d32385f6_` differs
// between two builds of the same source (it hashes the build), so a listing of a rebuild names
// the profiled functions by this form.
std::string canonical_function_name(std::string_view mangled);

// One function's instructions by (file as nvdisasm prints it, line).
using FunctionLineCounts = std::map<std::pair<std::string, uint32_t>, uint32_t>;
// Function (canonical) -> its instructions per line.
using SassLineCounts = std::map<std::string, FunctionLineCounts>;
SassLineCounts parse_sass_line_info(std::istream& in);

// The function's counts (its mangled name in any build's form), or nullptr when the listing
// lacks it.
const FunctionLineCounts* function_line_counts(const SassLineCounts& counts,
                                               const std::string& function);
// The instructions on `file`:`line`, where `file` is a profile's path (relative to the source
// root, or absolute) and the listing's paths are the compiler's: they match when one is a
// suffix of the other at a '/'.
uint32_t line_instructions(const FunctionLineCounts& counts, const std::string& file,
                           uint32_t line);
// The same for a function by name; nullopt when the listing lacks the function.
std::optional<uint32_t> line_instructions(const SassLineCounts& counts, const std::string& function,
                                          const std::string& file, uint32_t line);

// `nvdisasm -g -c` of every cubin in FILE (an executable, object or fatbin: its cubins are
// extracted with `cuobjdump -xelf all` into a temporary folder; a .cubin is read as is) into
// `text`; "" or why it could not run. nvdisasm is RAYLAB_NVDISASM, else on PATH, else the
// toolkit's; cuobjdump as run_cuobjdump_sass finds it.
std::string run_nvdisasm_line_info(const std::string& file, std::string& text);

// The SASS of FILE (an executable, object, fatbin or cubin), disassembled once: by nvdisasm -g
// where it is installed, whose listing gives both each instruction's opcode (`listing`, as
// parse_cuobjdump_sass reads it) and each line's instructions (`lines`); else by cuobjdump
// -sass, the opcodes alone, with why there are no lines in `*no_lines`. "" or why neither
// could run.
std::string disassemble_sass(const std::string& file, SassListing& listing, SassLineCounts& lines,
                             std::string* no_lines = nullptr);

}  // namespace raylab
