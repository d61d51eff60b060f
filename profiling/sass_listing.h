// Per-line counters read off the kernels' SASS: CUPTI's SASS metrics on GH100 count no fp64 or
// conversion instructions (smsp__sass_thread_inst_executed_op_d* are not offered: the chip's
// list, recorded in every profile's sass.available, has none), so the advisor's fp64 cause
// takes them from the code itself. A source profile records each line's PC offsets with their
// thread instructions executed; `cuobjdump -sass` of the same cubin gives each offset's opcode;
// their product is the line's fp64 (or conversion) thread instructions, exactly, but for
// predicated-off threads, which smsp__sass_thread_inst_executed counts too.
#pragma once

#include <cstdint>
#include <istream>
#include <map>
#include <nlohmann/json.hpp>
#include <string>
#include <string_view>
#include <vector>

namespace raylab {

// The derived counters (kDerivedCounterPrefix, source_profile.h): thread instructions of fp64
// arithmetic (DADD, DMUL, DFMA, DSETP, DMNMX, DSET, DMMA) and of conversions (F2F, F2I, I2F,
// F2IP, I2FP, I2I, FRND), as smsp__sass_thread_inst_executed counts them.
inline constexpr const char* kListingFp64 = "raylab__sass_thread_inst_executed_op_fp64";
inline constexpr const char* kListingConversion = "raylab__sass_thread_inst_executed_op_conversion";

enum class SassClass { kOther, kFp64, kConversion };

// The class of one instruction's opcode with its modifiers ("DFMA", "F2F.F64.F32", "DSETP.GT.AND").
SassClass classify_sass_opcode(std::string_view opcode);

// Each function's instructions by offset, as `cuobjdump -sass` (or `nvdisasm`) prints them:
// function (mangled, as CUPTI names it, in canonical_function_name's form: sass_lines.h) ->
// offset -> opcode with modifiers (the predicate dropped). A function listed
// twice with different code (two cubins defining one name) is left out: its PCs could be
// either's.
using SassListing = std::map<std::string, std::map<uint64_t, std::string>>;
SassListing parse_cuobjdump_sass(std::istream& in);

// `cuobjdump -sass FILE` (a cubin, an object or an executable with a fatbin) into `text`; "" or
// why it could not run. cuobjdump is RAYLAB_CUOBJDUMP, else on PATH, else the toolkit's.
std::string run_cuobjdump_sass(const std::string& file, std::string& text);

// A CUDA tool (cuobjdump, nvdisasm): `env_var` when set, else on PATH, else the toolkit's bin;
// "" when none is found.
std::string find_cuda_tool(const char* name, const char* env_var);
std::string shell_quoted(const std::string& s);
// Runs a shell command with its stderr joined to stdout, which goes into `text`; its status.
int run_capturing(const std::string& command, std::string& text);

struct ListingAnnotation {
  size_t kernels = 0;                   // annotated
  std::vector<std::string> not_listed;  // kernels whose function the listing lacks
  size_t offsets_not_listed = 0;        // PCs of listed kernels with no instruction there
};

// Adds kListingFp64 and kListingConversion to every line (from its pc_offsets and
// pc_thread_inst_executed) and to the totals of each kernel of a source profile's `kernels`
// found in `listing`. Lines without PC lists (profiles before the advisor) get nothing.
ListingAnnotation annotate_with_listing(nlohmann::json& kernels, const SassListing& listing);

// The profile part that says what was annotated, from where.
nlohmann::json listing_part(const ListingAnnotation& a, const std::string& source);

}  // namespace raylab
