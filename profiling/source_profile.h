// Source-level profiles: per-instruction counters (CUPTI SASS metrics) and PC samples summed per
// source line, the figures derived from them, the diff of two kernels by line, and their JSON
// (docs/results-schema.md, "Source profile schema"). CUDA-free: the collector
// (source_collector.h) produces the per-PC records; everything here runs and is tested on a
// machine without a GPU.
#pragma once

#include <cstdint>
#include <functional>
#include <map>
#include <nlohmann/json.hpp>
#include <optional>
#include <string>
#include <string_view>
#include <vector>

namespace raylab {

// The prefix of the counters raylab derives rather than CUPTI counts (sass_listing.h): the
// kernel-level check leaves them out.
inline constexpr std::string_view kDerivedCounterPrefix = "raylab__";

// The SASS metrics a source profile asks for, per instruction. The first two are required; the
// rest are recorded where the device offers them.
const std::vector<std::string>& source_sass_metrics();

// One instruction's counters, from the SASS metrics API or from PC sampling (the same PC may
// come once from each; the aggregation adds them up).
struct PcRecord {
  std::string function;  // the kernel's symbol as CUPTI names it
  uint64_t cubin_crc = 0;
  uint64_t pc_offset = 0;
  std::map<std::string, uint64_t> counters;  // SASS metric -> value
  uint64_t samples = 0;
  std::map<std::string, uint64_t> stalls;  // stall reason (short name) -> samples
};

struct SourceLocation {
  std::string file;  // empty: the PC has no line information
  uint32_t line = 0;
};
// Maps a PC to where it was written: for inlined code, the callee's line.
using LineResolver = std::function<SourceLocation(const PcRecord&)>;

struct LineProfile {
  std::string file;  // relative to the source root when under it
  uint32_t line = 0;
  std::optional<std::string> code;
  uint32_t pcs = 0;
  // The line's instructions, as offsets in their function, with each one's warp and thread
  // instructions executed: with the binary's SASS (the same cubin) they give any opcode
  // class's count on the line, offline, where the SASS metrics API has no counter for it.
  std::vector<uint64_t> pc_offsets, pc_inst, pc_thread_inst;
  std::map<std::string, uint64_t> counters;
  uint64_t samples = 0;
  std::map<std::string, uint64_t> stalls;
};

// The figures of the schema's `derived`; nullopt where the denominator is zero or a counter
// is missing.
struct LineFigures {
  std::optional<double> inst_share, threads_per_inst, pred_on_threads_per_inst;
  std::optional<uint64_t> divergent_branch_targets;
  std::optional<double> divergent_share, sectors_per_request, ideal_sectors_per_request,
      shared_wavefronts_per_ideal, sample_share;
};

struct KernelSourceProfile {
  std::string name;      // short name, as the range profiler and the activity trace print it
  std::string function;  // the symbol
  uint64_t cubin_crc = 0;
  bool has_line_info = false;
  uint32_t instructions = 0;               // distinct PCs seen
  std::map<std::string, uint64_t> totals;  // every counter summed over the kernel
  uint64_t samples = 0;
  std::map<std::string, uint64_t> stalls;
  std::vector<LineProfile> lines;  // sorted by file, then line
  LineProfile unattributed;        // PCs without line information
};

LineFigures line_figures(const LineProfile& line, const KernelSourceProfile& kernel);

// Sums `records` per kernel and per source line. `source_root` (the checkout raylab was built
// from) makes paths under it relative; `read_code` fills each line's text (pass nullptr to
// leave it empty). Kernels come heaviest first (by smsp__sass_inst_executed, then samples).
std::vector<KernelSourceProfile> aggregate_by_line(
    const std::vector<PcRecord>& records, const LineResolver& resolve,
    const std::string& source_root,
    const std::function<std::optional<std::string>(const std::string& file, uint32_t line)>&
        read_code);

// Reads line `line` (1-based) of `path`, caching files; nullopt when it cannot.
class SourceFileCache {
 public:
  explicit SourceFileCache(std::string root) : root_(std::move(root)) {}
  std::optional<std::string> line(const std::string& file, uint32_t line);

 private:
  std::string root_;
  std::map<std::string, std::optional<std::vector<std::string>>> files_;
};

// `dir` + `file` as the line table gives them, lexically normalised, relative to `root` when
// under it.
std::string normalise_source_path(const std::string& dir, const std::string& file,
                                  const std::string& root);

nlohmann::json to_json(const KernelSourceProfile& k);
// Throws std::runtime_error naming the field on a malformed document.
KernelSourceProfile kernel_source_profile_from_json(const nlohmann::json& j);

// The kernel of a source-profile document named `name` (short name, or a prefix of it such as
// "render_bvh"), or the heaviest kernel when `name` is empty. Throws std::runtime_error naming
// the kernels there are when none matches.
const nlohmann::json& pick_kernel(const nlohmann::json& profile, const std::string& name);

// Checks a document's schema and version; throws std::runtime_error naming `what` (its file).
void check_source_profile_doc(const nlohmann::json& doc, const std::string& what);

struct SourceDiffSide {
  std::string variant, kernel, profile;
};
// The diff document of the schema: lines matched by file and line, ranked by score.
nlohmann::json diff_source_kernels(const KernelSourceProfile& a, const SourceDiffSide& a_side,
                                   const KernelSourceProfile& b, const SourceDiffSide& b_side);

// The terminal table of a kernel's top `top` lines by samples (by instructions when the kernel
// has no samples): file:line, code, instruction share, threads per instruction, divergence,
// the top stall reason.
std::string format_top_lines(const KernelSourceProfile& k, size_t top);
// The top `top` lines of a diff document as a table.
std::string format_diff_lines(const nlohmann::json& diff, size_t top);

// The kernel-level check: for every counter in `per_line_totals`, the sum over lines plus the
// unattributed PCs against `kernel_level` (the range profiler's <metric>.sum of the same
// kernel). Returns the schema's `check` rows; `ok` is false when any differs or is missing.
nlohmann::json check_against_kernel_level(
    const std::vector<KernelSourceProfile>& kernels,
    const std::map<std::string, std::map<std::string, double>>& kernel_level, bool& ok);

// What a source-profile document was taken of, for its opening fields.
struct SourceProfileSubject {
  std::string variant, scene;                          // the scene's file or its name in a spec
  uint32_t scene_features = 0;                         // renderers/core/features.h
  uint32_t width = 0, height = 0, spp = 0, depth = 0;  // as rendered
  uint64_t seed = 0;
  std::string gpu, source_root, kernel_choice;
};
// The fields every source-profile document opens with (docs/results-schema.md): the schema,
// the variant, the scene and the features it uses, the settings, the GPU, the source root and
// the kernel the renderer chose. Its writers add their own (a point's id, a summary line).
nlohmann::json source_profile_header(const SourceProfileSubject& s);

}  // namespace raylab
