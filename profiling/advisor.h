// raylab advise: the paper's performance analysis done by the tool. From a source profile
// (per-line SASS counters, PC-sampling stall reasons, each kernel's launch and resources) it
// finds the lines responsible for a documented catalogue of causes, estimates what fixing each
// would gain in kernel time, and says what to change (docs/advisor.md). With the profile of a
// variant that fixes some of them, it tells which findings that variant fixed and sets the sum
// of their estimates beside the measured gain. CUDA-free: it runs on recorded profiles.
#pragma once

#include <cstdint>
#include <map>
#include <nlohmann/json.hpp>
#include <optional>
#include <string>
#include <vector>

#include "profiling/sass_lines.h"
#include "profiling/source_profile.h"

namespace raylab {

// The catalogue (docs/advisor.md has each cause's evidence and estimate).
struct AdvisorCause {
  const char* id;
  const char* title;
  const char* advice;  // one sentence: what to change
};
const std::vector<AdvisorCause>& advisor_catalogue();

// A finding's lines, with the samples they hold.
struct FindingLine {
  std::string file;
  uint32_t line = 0;
  std::optional<std::string> code;
  uint64_t samples = 0;
  nlohmann::json evidence;  // this line's counters for the cause
};

struct Finding {
  std::string cause;  // an id of advisor_catalogue()
  std::string kernel;
  std::vector<FindingLine> lines;  // the heaviest first
  nlohmann::json evidence;         // the kernel-wide figures that make the cause fire
  // Kernel-time gain if fixed, as a share of the kernel's time (0.1 = 10% faster); nullopt when
  // the profile has no PC samples to estimate from.
  std::optional<double> gain;
  double standalone_gain = 0;  // before samples claimed by a higher-ranked finding are removed
  double removed_samples = 0;
  bool bound = false;          // the estimate is an upper bound (a perfect fix), not a typical one
  std::string model;           // the estimate written out, with this finding's numbers
  double evidence_amount = 0;  // what "fixed" is judged on (check_pair), in the cause's unit
  bool minor = false;          // its gain under kMinorGain once allocated: ranked after the others
};

struct KernelAdvice {
  std::string name, function;
  uint64_t samples = 0;
  nlohmann::json launch;          // the profile's launch record (null where it has none)
  std::vector<Finding> findings;  // ranked, the minor ones last
  std::map<std::string, std::string> not_evaluated;  // cause -> the counter or record missing
  size_t minor_findings = 0;  // of them, each under 0.5% of the samples once allocated
};

// What the advisor knows beyond the kernel's own profile.
struct AdviseContext {
  // The frame's pixels, so that a kernel whose warps each render many pixels (persistent
  // threads) has its stores counted per warp of pixels, not per warp launched; 0 if unknown.
  uint64_t pixels = 0;
  // The features the profiled scene uses (renderers/core/features.h), where known.
  std::optional<uint32_t> scene_features;
  // The binary's SASS with line information (nvdisasm -g), where given: what a kernel compiled
  // for fewer features has on each line (the unneeded-features cause).
  const SassLineCounts* line_info = nullptr;
};

// Every kernel of a source-profile document, heaviest first, each with its ranked findings.
// The scene's features come from the profile's `scene_features`, else from its scene file
// (as named, or under its source_root). Throws std::runtime_error (naming `what`, the
// profile's file) on a document of another schema or a malformed kernel.
std::vector<KernelAdvice> advise_profile(const nlohmann::json& profile, const std::string& what,
                                         const SassLineCounts* line_info = nullptr);
KernelAdvice advise_kernel(const KernelSourceProfile& k, const nlohmann::json& launch,
                           const AdviseContext& context);
inline KernelAdvice advise_kernel(const KernelSourceProfile& k, const nlohmann::json& launch,
                                  uint64_t pixels = 0) {
  AdviseContext c;
  c.pixels = pixels;
  return advise_kernel(k, launch, c);
}

// The feature set a kernel was compiled for, read off its mangled name (the first template
// argument that is kAllFeatures or one of kSpecialisedFeatureSets: `ILj4294967295E`), or
// nullopt for a kernel not templated on features.
std::optional<uint32_t> kernel_feature_set(const std::string& mangled);

// The `advice` part of a source profile: per kernel of `kernels` (a profile's "kernels" array)
// its top findings, as the advice document has them. Written by the collector into every
// profile, so a report shows the findings without running the advisor.
nlohmann::json advice_for_kernels(const nlohmann::json& kernels, size_t top,
                                  const AdviseContext& context);

// The advice document (docs/results-schema.md, "Advice schema"): `top` findings a kernel.
nlohmann::json advice_json(const nlohmann::json& profile, const std::vector<KernelAdvice>& advice,
                           size_t top, const std::string& profile_file);

// The terminal table of one kernel's top findings.
std::string format_findings(const KernelAdvice& k, size_t top);

// Which of `before`'s findings the variant profiled in `after` fixed, and which findings it
// brought (docs/advisor.md, "Checking an estimate"). A finding is fixed when what its cause
// measures (fp64 instructions, local instructions, excess sectors, ...) falls below a tenth
// in `after`: on the finding's own lines where `after` still has them, else kernel-wide. A
// finding of `after` is introduced when `before` had under a tenth of its cause. The predicted
// time ratio is (1 - fixed gains) / (1 - introduced gains), each sample counted once within its
// profile; the measured one is t_after / t_before when times are given.
struct PairCheck {
  std::string before_variant, after_variant, kernel_before, kernel_after;
  std::vector<std::pair<Finding, bool>> findings;  // before's, with whether after fixed it
  std::vector<Finding> introduced;                 // after's that before lacked
  double fixed_gain = 0, introduced_cost = 0;
  bool includes_bounds = false;  // a bound's estimate is in one of the sums
  // Where the occupancy differs: before, after, the latency share, the gain it gives and the
  // model written out (null otherwise); its factor replaces the occupancy findings.
  nlohmann::json occupancy;
  double predicted_gain = 0;  // 1 - (1 - fixed_gain) x occupancy time / (1 - introduced_cost)
  std::optional<double> before_ms, after_ms, measured_gain;  // measured: 1 - after/before
};
PairCheck check_pair(const KernelAdvice& before, const KernelSourceProfile& before_kernel,
                     const KernelAdvice& after, const KernelSourceProfile& after_kernel);
nlohmann::json to_json(const PairCheck& p);
std::string format_pair(const PairCheck& p);

}  // namespace raylab
