#include "profiling/advisor.h"

#include <algorithm>
#include <cmath>
#include <cstdio>
#include <filesystem>
#include <map>
#include <set>
#include <stdexcept>
#include <tuple>

#include "profiling/sass_listing.h"
#include "renderers/core/features.h"
#include "renderers/scene/scene.h"
#include "renderers/scene/scene_json.h"

namespace raylab {
namespace {

// Counters (docs/cupti-metrics.md, section 3).
constexpr const char* kInst = "smsp__sass_inst_executed";
constexpr const char* kThreadInst = "smsp__sass_thread_inst_executed";
constexpr const char* kPredOn = "smsp__sass_thread_inst_executed_pred_on";
constexpr const char* kDivergent = "smsp__sass_branch_targets_threads_divergent";
constexpr const char* kUniform = "smsp__sass_branch_targets_threads_uniform";
constexpr const char* kGlobalOps = "smsp__sass_inst_executed_op_global";
constexpr const char* kSectors = "smsp__sass_sectors_mem_global";
constexpr const char* kSectorsIdeal = "smsp__sass_sectors_mem_global_ideal";
constexpr const char* kShared = "smsp__sass_l1tex_pipe_lsu_wavefronts_mem_shared";
constexpr const char* kSharedIdeal = "smsp__sass_l1tex_pipe_lsu_wavefronts_mem_shared_ideal";
constexpr const char* kDadd = "smsp__sass_thread_inst_executed_op_dadd_pred_on";
constexpr const char* kDmul = "smsp__sass_thread_inst_executed_op_dmul_pred_on";
constexpr const char* kDfma = "smsp__sass_thread_inst_executed_op_dfma_pred_on";
constexpr const char* kConversion = "smsp__sass_thread_inst_executed_op_conversion_pred_on";
constexpr const char* kLocalLd = "smsp__sass_inst_executed_op_local_ld";
constexpr const char* kLocalSt = "smsp__sass_inst_executed_op_local_st";
constexpr const char* kGlobalLd = "smsp__sass_inst_executed_op_global_ld";
constexpr const char* kGlobalSt = "smsp__sass_inst_executed_op_global_st";

// Thresholds, each argued in docs/advisor.md.
constexpr double kFp64LeftoverShare = 0.25;   // fp64 under this share of the threads' work
constexpr double kRmwStoresPerWarp = 1.5;     // a store repeated: inside a loop
constexpr double kUncoalescedRatio = 1.25;    // sectors (or wavefronts) over the ideal
constexpr double kMinShareOfKernel = 0.01;    // of the kernel's sectors or wavefronts
constexpr double kDivergentShare = 0.01;      // of the kernel's branch targets
constexpr double kDependentLoadShare = 0.03;  // of the kernel's samples, on one line
constexpr double kFixedBelow = 0.1;           // evidence left after a fix, as a share
constexpr double kMinorGain = 0.005;          // an estimate under this: ranked last, minor
constexpr size_t kLinesShown = 8;

enum Cause : size_t {
  kFp64,
  kRmwLoop,
  kLocal,
  kUncoalesced,
  kDivergence,
  kBankConflicts,
  kDependentLoad,
  kOccupancy,
  kUnneededFeatures,
  kCauseCount
};

// The stall reasons that more resident warps would hide (a warp waiting on a result or an
// instruction fetch), as against the ones that need an issue slot or a busy pipe.
const std::vector<std::string>& latency_reasons() {
  static const std::vector<std::string> r = {
      "long_scoreboard", "short_scoreboard", "wait",
      "imc_miss",        "branch_resolving", "no_instructions"};
  return r;
}

uint64_t count(const std::map<std::string, uint64_t>& c, const char* name) {
  auto it = c.find(name);
  return it == c.end() ? 0 : it->second;
}
bool has(const KernelSourceProfile& k, const char* name) {
  return k.totals.count(name) > 0;
}
uint64_t stall(const LineProfile& l, const std::string& reason) {
  auto it = l.stalls.find(reason);
  return it == l.stalls.end() ? 0 : it->second;
}
double ratio(double num, double den) {
  return den > 0 ? num / den : 0;
}
// fp64 thread instructions and conversions of a line: CUPTI's counters where the chip offers
// them, else those read off the SASS listing (sass_listing.h; GH100 offers none).
uint64_t fp64_ops(const LineProfile& l) {
  if (l.counters.count(kDfma))
    return count(l.counters, kDadd) + count(l.counters, kDmul) + count(l.counters, kDfma);
  return count(l.counters, kListingFp64);
}
uint64_t conversions(const LineProfile& l) {
  return l.counters.count(kConversion) ? count(l.counters, kConversion)
                                       : count(l.counters, kListingConversion);
}
uint64_t thread_inst(const LineProfile& l) {
  const uint64_t p = count(l.counters, kPredOn);
  return p ? p : count(l.counters, kThreadInst);
}
double threads_per_inst(const LineProfile& l) {
  return ratio(double(count(l.counters, kThreadInst)), double(count(l.counters, kInst)));
}

std::string fmt(const char* f, double v) {
  char buf[64];
  std::snprintf(buf, sizeof buf, f, v);
  return buf;
}
std::string pct(double v) {
  return fmt("%.1f%%", v * 100);
}

// A share of one line's samples of one stall reason that a finding's fix would remove.
struct Claim {
  size_t line;  // index into the kernel's lines
  std::string reason;
  double fraction;
};

struct Candidate {
  Finding finding;
  std::vector<Claim> claims;
};

FindingLine finding_line(const LineProfile& l, nlohmann::json evidence) {
  return {l.file, l.line, l.code, l.samples, std::move(evidence)};
}

// The warps of work a store repeated once per thread would run on: the warps launched, or a
// warp per 32 pixels when that is more (persistent threads each render many pixels). 0 when the
// profile has no launch record.
double work_warps(const nlohmann::json& launch, uint64_t pixels) {
  if (!launch.is_object() || !launch.contains("grid") || !launch.contains("threads_per_block"))
    return 0;
  double blocks = 1;
  for (const auto& g : launch["grid"]) blocks *= g.get<double>();
  const double threads = launch["threads_per_block"].get<double>();
  return std::max(blocks * std::ceil(threads / 32.0), std::ceil(double(pixels) / 32.0));
}

// Claims on every reason of a line, `fraction` of each.
void claim_all(std::vector<Claim>& claims, const LineProfile& l, size_t i, double fraction) {
  for (const auto& [reason, n] : l.stalls)
    if (n) claims.push_back({i, reason, fraction});
}

void add_lines_sorted(Finding& f) {
  std::stable_sort(f.lines.begin(), f.lines.end(), [](const FindingLine& a, const FindingLine& b) {
    return a.samples > b.samples;
  });
}

// Groups of line indices within `gap` lines of each other in one file.
std::vector<std::vector<size_t>> adjacent_groups(const KernelSourceProfile& k,
                                                 const std::vector<size_t>& lines, uint32_t gap) {
  std::vector<size_t> sorted = lines;
  std::sort(sorted.begin(), sorted.end(), [&](size_t a, size_t b) {
    return std::tie(k.lines[a].file, k.lines[a].line) < std::tie(k.lines[b].file, k.lines[b].line);
  });
  std::vector<std::vector<size_t>> groups;
  for (size_t i : sorted) {
    if (!groups.empty()) {
      const LineProfile& last = k.lines[groups.back().back()];
      if (last.file == k.lines[i].file && k.lines[i].line - last.line <= gap) {
        groups.back().push_back(i);
        continue;
      }
    }
    groups.push_back({i});
  }
  return groups;
}

// ---------------------------------------------------------------------------------------------
// The causes. Each returns its candidates (findings before the estimate is allocated); a cause
// whose counters the profile lacks adds its reason to `not_evaluated`.

void fp64_leftovers(const KernelSourceProfile& k, std::vector<Candidate>& out,
                    std::map<std::string, std::string>& not_evaluated) {
  if ((!has(k, kDadd) || !has(k, kDmul) || !has(k, kDfma)) && !has(k, kListingFp64)) {
    not_evaluated["fp64-leftovers"] =
        "the profile lacks the fp64 counters (" + std::string(kDfma) + " and its add and mul, or " +
        kListingFp64 + " from the SASS listing: raylab advise --sass BINARY, with cuobjdump)";
    return;
  }
  uint64_t fp64 = 0, threads = 0, converted = 0;
  for (const LineProfile& l : k.lines) {
    fp64 += fp64_ops(l);
    threads += thread_inst(l);
    if (fp64_ops(l)) converted += conversions(l);
  }
  const double share = ratio(double(fp64), double(threads));
  if (fp64 == 0 || share >= kFp64LeftoverShare) return;
  Candidate c;
  c.finding.cause = "fp64-leftovers";
  c.finding.kernel = k.name;
  c.finding.evidence_amount = double(fp64);
  for (size_t i = 0; i < k.lines.size(); ++i) {
    const LineProfile& l = k.lines[i];
    const uint64_t d = fp64_ops(l);
    if (!d) continue;
    const double t = double(thread_inst(l));
    const double fd = std::min(1.0, ratio(double(d), t));
    const double fc = std::min(1.0, ratio(double(conversions(l)), t));
    // fp64 issues at half the fp32 rate on GH100 and waits about twice as long on a result:
    // fp32 halves the pipe's throttling and the dependency waits; the conversions go.
    c.claims.push_back({i, "math_pipe_throttle", std::min(1.0, fd + fc)});
    c.claims.push_back({i, "wait", std::min(1.0, 0.5 * fd + fc)});
    if (fc > 0) c.claims.push_back({i, "selected", fc});
    c.finding.lines.push_back(finding_line(
        l, {{"fp64_thread_inst", d}, {"conversions", conversions(l)}, {"fp64_share_of_line", fd}}));
  }
  add_lines_sorted(c.finding);
  c.finding.evidence = {{"fp64_thread_inst", fp64},
                        {"share_of_thread_inst", share},
                        {"conversions_on_fp64_lines", converted},
                        {"lines", c.finding.lines.size()}};
  c.finding.model =
      "per line: fp64 share of its thread instructions x (math_pipe_throttle + 1/2 wait) + "
      "conversion share x (math_pipe_throttle + wait + selected) samples; summed over " +
      std::to_string(c.finding.lines.size()) + " lines";
  out.push_back(std::move(c));
}

void rmw_loop(const KernelSourceProfile& k, const nlohmann::json& launch, uint64_t pixels,
              std::vector<Candidate>& out, std::map<std::string, std::string>& not_evaluated) {
  if (!has(k, kGlobalLd) || !has(k, kGlobalSt)) {
    not_evaluated["global-rmw-loop"] = "the profile lacks the global load and store counters";
    return;
  }
  const double warps = work_warps(launch, pixels);
  if (warps <= 0) {
    not_evaluated["global-rmw-loop"] = "the profile has no launch record (stores per warp)";
    return;
  }
  std::vector<size_t> rmw;
  for (size_t i = 0; i < k.lines.size(); ++i) {
    const LineProfile& l = k.lines[i];
    if (count(l.counters, kGlobalLd) && count(l.counters, kGlobalSt) &&
        double(count(l.counters, kGlobalSt)) / warps >= kRmwStoresPerWarp)
      rmw.push_back(i);
  }
  for (const std::vector<size_t>& group : adjacent_groups(k, rmw, 3)) {
    Candidate c;
    c.finding.cause = "global-rmw-loop";
    c.finding.kernel = k.name;
    double loads = 0, stores = 0;
    for (size_t i : group) {
      const LineProfile& l = k.lines[i];
      const double n = double(count(l.counters, kGlobalSt)) / warps;
      loads += double(count(l.counters, kGlobalLd));
      stores += double(count(l.counters, kGlobalSt));
      // One store at the end, from a register, instead of n loads and n stores.
      claim_all(c.claims, l, i, 1.0 - 1.0 / n);
      c.finding.lines.push_back(finding_line(l, {{"global_loads", count(l.counters, kGlobalLd)},
                                                 {"global_stores", count(l.counters, kGlobalSt)},
                                                 {"stores_per_warp", n}}));
    }
    add_lines_sorted(c.finding);
    c.finding.evidence_amount = loads;
    c.finding.evidence = {{"global_loads", loads},
                          {"global_stores", stores},
                          {"work_warps", warps},
                          {"stores_per_warp", stores / warps / double(group.size())}};
    c.finding.model = "per line: its samples x (1 - 1/n), n its stores per warp (" +
                      fmt("%.2f", stores / warps / double(group.size())) +
                      "): one store per thread remains";
    out.push_back(std::move(c));
  }
}

void local_memory(const KernelSourceProfile& k, const nlohmann::json& launch,
                  std::vector<Candidate>& out, std::map<std::string, std::string>& not_evaluated) {
  if (!has(k, kLocalLd) || !has(k, kLocalSt)) {
    not_evaluated["local-memory"] = "the profile lacks the local load and store counters";
    return;
  }
  Candidate c;
  c.finding.cause = "local-memory";
  c.finding.kernel = k.name;
  uint64_t local = 0, inst = 0;
  for (size_t i = 0; i < k.lines.size(); ++i) {
    const LineProfile& l = k.lines[i];
    inst += count(l.counters, kInst);
    const uint64_t n = count(l.counters, kLocalLd) + count(l.counters, kLocalSt);
    if (!n) continue;
    local += n;
    const double memory = double(n + count(l.counters, kGlobalLd) + count(l.counters, kGlobalSt));
    const double share_of_memory = ratio(double(n), memory);
    // The waits on the line's memory results and its queue throttling, in proportion to the
    // local share of its memory instructions; the local instructions' own issue slots.
    for (const char* r : {"long_scoreboard", "lg_throttle", "drain"})
      c.claims.push_back({i, r, share_of_memory});
    c.claims.push_back({i, "selected", ratio(double(n), double(count(l.counters, kInst)))});
    c.finding.lines.push_back(finding_line(l, {{"local_loads", count(l.counters, kLocalLd)},
                                               {"local_stores", count(l.counters, kLocalSt)},
                                               {"local_share_of_memory", share_of_memory}}));
  }
  if (!local) return;
  add_lines_sorted(c.finding);
  c.finding.evidence_amount = double(local);
  c.finding.evidence = {{"local_instructions", local},
                        {"share_of_instructions", ratio(double(local), double(inst))},
                        {"lines", c.finding.lines.size()}};
  if (launch.is_object()) {
    c.finding.evidence["local_bytes_per_thread"] =
        launch.value("local_bytes_per_thread", nlohmann::json());
    c.finding.evidence["registers_per_thread"] =
        launch.value("registers_per_thread", nlohmann::json());
  }
  c.finding.model =
      "per line: local share of its memory instructions x (long_scoreboard + lg_throttle + "
      "drain) + local share of its instructions x selected samples";
  out.push_back(std::move(c));
}

void uncoalesced(const KernelSourceProfile& k, std::vector<Candidate>& out) {
  const double total = double(count(k.totals, kSectors));
  for (size_t i = 0; i < k.lines.size(); ++i) {
    const LineProfile& l = k.lines[i];
    const double sectors = double(count(l.counters, kSectors)),
                 ideal = double(count(l.counters, kSectorsIdeal));
    if (ideal <= 0 || sectors < kMinShareOfKernel * total) continue;
    const double rho = sectors / ideal;
    if (rho < kUncoalescedRatio) continue;
    Candidate c;
    c.finding.cause = "uncoalesced-global";
    c.finding.kernel = k.name;
    for (const char* r : {"long_scoreboard", "lg_throttle"})
      c.claims.push_back({i, r, 1 - 1 / rho});
    c.finding.evidence_amount = sectors - ideal;
    c.finding.lines.push_back(finding_line(l, {{"sectors", sectors},
                                               {"ideal_sectors", ideal},
                                               {"requests", count(l.counters, kGlobalOps)}}));
    c.finding.evidence = {{"sectors_over_ideal", rho},
                          {"share_of_kernel_sectors", sectors / total}};
    c.finding.model = "its (long_scoreboard + lg_throttle) samples x (1 - ideal/actual sectors), " +
                      fmt("%.2f", rho) + " sectors for each ideal one";
    out.push_back(std::move(c));
  }
}

void bank_conflicts(const KernelSourceProfile& k, std::vector<Candidate>& out) {
  const double total = double(count(k.totals, kShared));
  for (size_t i = 0; i < k.lines.size(); ++i) {
    const LineProfile& l = k.lines[i];
    const double w = double(count(l.counters, kShared)),
                 ideal = double(count(l.counters, kSharedIdeal));
    if (ideal <= 0 || w < kMinShareOfKernel * total) continue;
    const double rho = w / ideal;
    if (rho < kUncoalescedRatio) continue;
    Candidate c;
    c.finding.cause = "shared-bank-conflicts";
    c.finding.kernel = k.name;
    for (const char* r : {"mio_throttle", "short_scoreboard"})
      c.claims.push_back({i, r, 1 - 1 / rho});
    c.finding.evidence_amount = w - ideal;
    c.finding.lines.push_back(finding_line(l, {{"wavefronts", w}, {"ideal_wavefronts", ideal}}));
    c.finding.evidence = {{"wavefronts_over_ideal", rho},
                          {"share_of_kernel_wavefronts", w / total}};
    c.finding.model =
        "its (mio_throttle + short_scoreboard) samples x (1 - ideal/actual "
        "wavefronts), " +
        fmt("%.2f", rho) + " wavefronts for each ideal one";
    out.push_back(std::move(c));
  }
}

void divergence(const KernelSourceProfile& k, std::vector<Candidate>& out) {
  const double div = double(count(k.totals, kDivergent)), uni = double(count(k.totals, kUniform));
  if (div <= 0 || div / (div + uni) < kDivergentShare) return;
  Candidate c;
  c.finding.cause = "divergent-branches";
  c.finding.kernel = k.name;
  c.finding.bound = true;
  std::vector<size_t> branches;
  double lost = 0, inst = 0;
  for (size_t i = 0; i < k.lines.size(); ++i) {
    const LineProfile& l = k.lines[i];
    const double tpi = threads_per_inst(l);
    if (tpi > 0 && tpi < 32) {
      claim_all(c.claims, l, i, 1 - tpi / 32);
      lost += double(count(l.counters, kInst)) * (1 - tpi / 32);
    }
    inst += double(count(l.counters, kInst));
    if (count(l.counters, kDivergent)) branches.push_back(i);
  }
  std::stable_sort(branches.begin(), branches.end(), [&](size_t a, size_t b) {
    return count(k.lines[a].counters, kDivergent) > count(k.lines[b].counters, kDivergent);
  });
  for (size_t j = 0; j < branches.size() && j < kLinesShown; ++j) {
    const LineProfile& l = k.lines[branches[j]];
    const double d = double(count(l.counters, kDivergent)), u = double(count(l.counters, kUniform));
    c.finding.lines.push_back(finding_line(l, {{"divergent_branch_targets", d},
                                               {"divergent_share", ratio(d, d + u)},
                                               {"threads_per_inst", threads_per_inst(l)}}));
  }
  c.finding.evidence_amount = lost;
  c.finding.evidence = {{"divergent_branch_targets", div},
                        {"divergent_share", div / (div + uni)},
                        {"threads_per_inst", ratio(double(count(k.totals, kThreadInst)),
                                                   double(count(k.totals, kInst)))},
                        {"idle_lane_share", ratio(lost, inst)}};
  c.finding.model =
      "bound: every line's samples x (1 - its threads per instruction / 32), as if every warp "
      "ran converged; the lines shown are the branches with the most divergent targets";
  out.push_back(std::move(c));
}

void dependent_loads(const KernelSourceProfile& k, std::vector<Candidate>& out) {
  if (k.samples == 0) return;
  for (size_t i = 0; i < k.lines.size(); ++i) {
    const LineProfile& l = k.lines[i];
    const uint64_t waits = stall(l, "long_scoreboard");
    if (double(waits) < kDependentLoadShare * double(k.samples)) continue;
    Candidate c;
    c.finding.cause = "dependent-load-latency";
    c.finding.kernel = k.name;
    c.finding.bound = true;
    c.claims.push_back({i, "long_scoreboard", 1.0});
    c.finding.evidence_amount = ratio(double(waits), double(k.samples));
    c.finding.lines.push_back(finding_line(l, {{"long_scoreboard_samples", waits},
                                               {"global_loads", count(l.counters, kGlobalLd)},
                                               {"local_loads", count(l.counters, kLocalLd)}}));
    c.finding.evidence = {
        {"long_scoreboard_share_of_kernel", ratio(double(waits), double(k.samples))},
        {"long_scoreboard_share_of_line", ratio(double(waits), double(l.samples))}};
    c.finding.model =
        "bound: its long_scoreboard samples, all of them, as if the load's latency were hidden";
    out.push_back(std::move(c));
  }
}

void occupancy_limit(const KernelSourceProfile& k, const nlohmann::json& launch,
                     std::vector<Candidate>& out,
                     std::map<std::string, std::string>& not_evaluated) {
  if (!launch.is_object() || !launch.contains("occupancy")) {
    not_evaluated["occupancy-limit"] = "the profile has no launch record (registers, occupancy)";
    return;
  }
  const nlohmann::json& o = launch["occupancy"];
  const std::string limiter = o.value("limiter", "");
  const double occ = o.value("occupancy", 0.0), relaxed = o.value("occupancy_without_limiter", 0.0);
  if ((limiter != "registers" && limiter != "shared memory") || occ <= 0 || relaxed <= occ) return;
  Candidate c;
  c.finding.cause = "occupancy-limit";
  c.finding.kernel = k.name;
  c.finding.bound = true;
  for (size_t i = 0; i < k.lines.size(); ++i)
    for (const std::string& r : latency_reasons())
      if (stall(k.lines[i], r)) c.claims.push_back({i, r, 1 - occ / relaxed});
  c.finding.evidence_amount = relaxed - occ;
  c.finding.evidence = {
      {"limiter", limiter},
      {"occupancy", occ},
      {"occupancy_without_limiter", relaxed},
      {"registers_per_thread", launch.value("registers_per_thread", nlohmann::json())},
      {"threads_per_block", launch.value("threads_per_block", nlohmann::json())},
      {"shared_bytes_per_block",
       launch.value("static_shared_bytes", 0) + launch.value("dynamic_shared_bytes", 0)}};
  c.finding.model = "bound: the latency samples (" +
                    std::string("long/short scoreboard, wait, ...") + ") x (1 - occupancy " +
                    pct(occ) + " / " + pct(relaxed) +
                    " without the limit), as if the extra warps hid them in proportion";
  out.push_back(std::move(c));
}

// The kernel compiled for the scene's features, named as `k`'s function with its feature set
// replaced: the same template otherwise (cuda-bvh's render_bvh<Features, ...>).
std::string specialised_function(const std::string& mangled, uint32_t from, uint32_t to) {
  const std::string a = "Lj" + std::to_string(from) + "E", b = "Lj" + std::to_string(to) + "E";
  std::string out = mangled;
  for (size_t at = out.find(a); at != std::string::npos; at = out.find(a, at + b.size()))
    out.replace(at, a.size(), b);
  return out;
}

void unneeded_features(const KernelSourceProfile& k, const AdviseContext& ctx,
                       std::vector<Candidate>& out,
                       std::map<std::string, std::string>& not_evaluated) {
  const std::optional<uint32_t> compiled = kernel_feature_set(k.function);
  if (!compiled) return;  // not templated on features: nothing to specialise
  if (!ctx.scene_features) {
    not_evaluated["unneeded-features"] =
        "the scene's features are unknown (the profile has no scene_features and its scene "
        "file could not be read)";
    return;
  }
  const uint32_t needed = specialised_feature_set(*ctx.scene_features);
  if (needed == *compiled || !covers(*compiled, needed)) return;  // already the scene's kernel
  const std::string target = specialised_function(k.function, *compiled, needed);
  if (!ctx.line_info) {
    not_evaluated["unneeded-features"] =
        "needs the binary's SASS with line information, for what the kernel compiled for " +
        describe_features(needed) + " has on each line (raylab advise --sass BINARY, nvdisasm)";
    return;
  }
  const FunctionLineCounts* specialised = function_line_counts(*ctx.line_info, target);
  if (!specialised) {
    not_evaluated["unneeded-features"] =
        "the SASS given lacks " + target + ", the kernel compiled for " + describe_features(needed);
    return;
  }
  Candidate c;
  c.finding.cause = "unneeded-features";
  c.finding.kernel = k.name;
  double extra_inst = 0;
  uint64_t executed_total = 0;
  for (size_t i = 0; i < k.lines.size(); ++i) {
    const LineProfile& l = k.lines[i];
    if (l.pc_inst.empty()) continue;
    uint32_t executed = 0;
    for (uint64_t n : l.pc_inst) executed += n > 0;
    const uint32_t kept = line_instructions(*specialised, l.file, l.line);
    executed_total += executed;
    if (executed <= kept) continue;
    // The specialised kernel has at most `kept` instructions here, so at least the rest of the
    // line's executed ones, and their share of its samples, go.
    const double gone = double(executed - kept) / executed;
    claim_all(c.claims, l, i, gone);
    extra_inst += gone * double(count(l.counters, kInst));
    c.finding.lines.push_back(finding_line(l, {{"executed_instructions", executed},
                                               {"specialised_instructions", kept},
                                               {"share_gone", gone}}));
  }
  if (c.finding.lines.empty()) {
    if (executed_total == 0)
      not_evaluated["unneeded-features"] = "the profile has no per-PC counts (pc_inst_executed)";
    return;
  }
  add_lines_sorted(c.finding);
  c.finding.evidence_amount = extra_inst;
  c.finding.evidence = {
      {"scene_features", describe_features(*ctx.scene_features)},
      {"compiled_for",
       *compiled == kAllFeatures ? std::string("all features") : describe_features(*compiled)},
      {"specialised_kernel", describe_features(needed)},
      {"instructions_gone", extra_inst},
      {"share_of_instructions", ratio(extra_inst, double(count(k.totals, kInst)))},
      {"lines", c.finding.lines.size()}};
  c.finding.model =
      "per line: its samples x (1 - S/E), E the line's instructions this kernel executed, S the "
      "instructions the kernel compiled for " +
      describe_features(needed) +
      " has there (nvdisasm -g): at least the extra executed code goes, with its stalls";
  out.push_back(std::move(c));
}

// Gives each candidate the samples it claims, greedily: the estimates that are not bounds
// first, each in the order of its stand-alone estimate, then the bounds; a line's samples of
// one reason are claimed at most once in all.
void allocate(const KernelSourceProfile& k, std::vector<Candidate>& cs) {
  auto standalone = [&](const Candidate& c) {
    double s = 0;
    for (const Claim& cl : c.claims) s += cl.fraction * double(stall(k.lines[cl.line], cl.reason));
    return s;
  };
  for (Candidate& c : cs) c.finding.standalone_gain = ratio(standalone(c), double(k.samples));
  std::stable_sort(cs.begin(), cs.end(), [](const Candidate& a, const Candidate& b) {
    if (a.finding.bound != b.finding.bound) return !a.finding.bound;
    return a.finding.standalone_gain > b.finding.standalone_gain;
  });
  std::map<std::pair<size_t, std::string>, double> left;
  for (Candidate& c : cs) {
    double removed = 0;
    for (const Claim& cl : c.claims) {
      const double whole = double(stall(k.lines[cl.line], cl.reason));
      auto [it, fresh] = left.try_emplace({cl.line, cl.reason}, whole);
      const double take = std::min(cl.fraction * whole, it->second);
      it->second -= take;
      removed += take;
    }
    c.finding.removed_samples = removed;
    if (k.samples > 0) c.finding.gain = removed / double(k.samples);
  }
}

}  // namespace

const std::vector<AdvisorCause>& advisor_catalogue() {
  static const std::vector<AdvisorCause> causes = {
      {"fp64-leftovers", "fp64 in an fp32 kernel",
       "Make these operations float: float literals (0.5f), float functions (sqrtf, fabsf) and no "
       "double casts; fp64 runs at half the fp32 rate on GH100 and 1/64 on consumer GPUs."},
      {"global-rmw-loop", "global read-modify-write repeated in a loop",
       "Accumulate in a register and write global memory once, after the loop."},
      {"local-memory", "local memory (register spills or a call stack)",
       "Keep these values in registers: turn the recursion into a loop with a small fixed "
       "stack, or cut live values (__launch_bounds__, fewer temporaries) so nothing spills."},
      {"uncoalesced-global", "uncoalesced global access",
       "Let neighbouring threads read neighbouring addresses: a structure of arrays, or data "
       "laid out in the order the warp reads it."},
      {"divergent-branches", "divergent branches",
       "Make the threads of a warp take the same path: sort or regroup work by the branch, or "
       "move the uncommon path out of the hot loop."},
      {"shared-bank-conflicts", "shared-memory bank conflicts",
       "Spread the warp's shared accesses over the 32 banks: pad the array's row by one word, or "
       "read it as a structure of arrays."},
      {"dependent-load-latency", "dependent-load latency",
       "Give the warp independent work while the load is in flight: fetch the next node early, "
       "shrink the data so more of it is cached, or raise occupancy."},
      {"unneeded-features", "code for features the scene does not use",
       "Run the kernel compiled for the scene's features only (if constexpr on a feature mask, "
       "as cuda-bvh picks its kernel), or keep the unused features' per-sample setup off the "
       "hot path."},
      {"occupancy-limit", "occupancy limited by registers or shared memory",
       "Let more warps fit on an SM: fewer registers (__launch_bounds__, -maxrregcount) or less "
       "shared memory per block, so latency is hidden by other warps."}};
  return causes;
}

namespace {

const AdvisorCause& cause_of(const std::string& id) {
  for (const AdvisorCause& c : advisor_catalogue())
    if (id == c.id) return c;
  throw std::logic_error("unknown advisor cause " + id);
}

nlohmann::json finding_json(const Finding& f, size_t rank) {
  const AdvisorCause& cause = cause_of(f.cause);
  nlohmann::json lines = nlohmann::json::array();
  for (const FindingLine& l : f.lines)
    lines.push_back({{"file", l.file},
                     {"line", l.line},
                     {"code", l.code ? nlohmann::json(*l.code) : nlohmann::json(nullptr)},
                     {"samples", l.samples},
                     {"evidence", l.evidence}});
  return {{"rank", rank},
          {"cause", f.cause},
          {"title", cause.title},
          {"kernel", f.kernel},
          {"lines", lines},
          {"evidence", f.evidence},
          {"estimate",
           {{"gain", f.gain ? nlohmann::json(*f.gain) : nlohmann::json(nullptr)},
            {"standalone_gain", f.standalone_gain},
            {"removed_samples", f.removed_samples},
            {"bound", f.bound},
            {"model", f.model}}},
          {"minor", f.minor},
          {"advice", cause.advice}};
}

}  // namespace

std::optional<uint32_t> kernel_feature_set(const std::string& mangled) {
  for (size_t at = mangled.find("ILj"); at != std::string::npos; at = mangled.find("ILj", at + 1)) {
    const size_t digits = at + 3, end = mangled.find('E', digits);
    if (end == std::string::npos || end == digits) continue;
    if (mangled.find_first_not_of("0123456789", digits) != end || end - digits > 10) continue;
    const unsigned long long v = std::stoull(mangled.substr(digits, end - digits));
    if (v == kAllFeatures) return kAllFeatures;
    for (uint32_t set : kSpecialisedFeatureSets)
      if (v == set) return set;
  }
  return std::nullopt;
}

KernelAdvice advise_kernel(const KernelSourceProfile& k, const nlohmann::json& launch,
                           const AdviseContext& context) {
  const uint64_t pixels = context.pixels;
  KernelAdvice out;
  out.name = k.name;
  out.function = k.function;
  out.samples = k.samples;
  out.launch = launch;
  std::vector<Candidate> cs;
  fp64_leftovers(k, cs, out.not_evaluated);
  rmw_loop(k, launch, pixels, cs, out.not_evaluated);
  local_memory(k, launch, cs, out.not_evaluated);
  uncoalesced(k, cs);
  bank_conflicts(k, cs);
  divergence(k, cs);
  dependent_loads(k, cs);
  occupancy_limit(k, launch, cs, out.not_evaluated);
  unneeded_features(k, context, cs, out.not_evaluated);
  if (k.samples == 0)
    out.not_evaluated["estimates"] = "the profile has no PC samples: findings are unranked";
  allocate(k, cs);
  std::stable_sort(cs.begin(), cs.end(), [](const Candidate& a, const Candidate& b) {
    return a.finding.gain.value_or(0) > b.finding.gain.value_or(0);
  });
  for (Candidate& c : cs) {
    // Evidence without the time to match (an uncoalesced line its warps seldom wait on), or
    // whose samples a higher-ranked finding already claimed, is ranked last and marked minor,
    // so it never buries the findings worth fixing but still says what the tool saw (on an
    // H100 the paper's fp64 leftovers are such a finding: 0.04% of the thread instructions).
    if (c.finding.gain && *c.finding.gain < kMinorGain) {
      c.finding.minor = true;
      ++out.minor_findings;
    }
    out.findings.push_back(std::move(c.finding));
  }
  return out;
}

namespace {

// The profiled scene's features: the profile's own record, else its scene file read again.
std::optional<uint32_t> scene_features_of(const nlohmann::json& profile) {
  if (const nlohmann::json& f = profile.value("scene_features", nlohmann::json());
      f.is_object() && f.value("mask", nlohmann::json()).is_number_unsigned())
    return f["mask"].get<uint32_t>();
  const std::string scene = profile.value("scene", "");
  if (scene.empty()) return std::nullopt;
  namespace fs = std::filesystem;
  for (const fs::path& p : {fs::path(scene), fs::path(profile.value("source_root", "")) / scene}) {
    std::error_code ec;
    if (!fs::is_regular_file(p, ec)) continue;
    try {
      return load_scene_file(p.string()).features();
    } catch (const std::exception&) {
      return std::nullopt;
    }
  }
  return std::nullopt;
}

}  // namespace

std::vector<KernelAdvice> advise_profile(const nlohmann::json& profile, const std::string& what,
                                         const SassLineCounts* line_info) {
  check_source_profile_doc(profile, what);
  AdviseContext context;
  context.line_info = line_info;
  context.scene_features = scene_features_of(profile);
  uint64_t& pixels = context.pixels;
  if (const nlohmann::json& s = profile.value("settings", nlohmann::json());
      s.is_object() && s.value("width", nlohmann::json()).is_number_unsigned() &&
      s.value("height", nlohmann::json()).is_number_unsigned())
    pixels = s["width"].get<uint64_t>() * s["height"].get<uint64_t>();
  std::vector<KernelAdvice> out;
  for (const nlohmann::json& kj : profile["kernels"]) {
    KernelSourceProfile k;
    try {
      k = kernel_source_profile_from_json(kj);
    } catch (const std::exception& e) {
      throw std::runtime_error(what + ": " + e.what());
    }
    out.push_back(advise_kernel(k, kj.value("launch", nlohmann::json()), context));
  }
  return out;
}

namespace {

nlohmann::json kernel_advice_json(const KernelAdvice& k, size_t top) {
  nlohmann::json findings = nlohmann::json::array();
  for (size_t i = 0; i < k.findings.size() && i < top; ++i)
    findings.push_back(finding_json(k.findings[i], i + 1));
  return {{"name", k.name},
          {"function", k.function},
          {"samples", k.samples},
          {"launch", k.launch},
          {"findings", findings},
          {"findings_total", k.findings.size()},
          {"minor_findings", k.minor_findings},
          {"not_evaluated", k.not_evaluated}};
}

}  // namespace

nlohmann::json advice_for_kernels(const nlohmann::json& kernels, size_t top,
                                  const AdviseContext& context) {
  nlohmann::json out = nlohmann::json::array();
  for (const nlohmann::json& kj : kernels) {
    nlohmann::json k =
        kernel_advice_json(advise_kernel(kernel_source_profile_from_json(kj),
                                         kj.value("launch", nlohmann::json()), context),
                           top);
    k.erase("launch");  // the kernel's own record has it
    out.push_back(std::move(k));
  }
  return out;
}

nlohmann::json advice_json(const nlohmann::json& profile, const std::vector<KernelAdvice>& advice,
                           size_t top, const std::string& profile_file) {
  nlohmann::json kernels = nlohmann::json::array();
  for (const KernelAdvice& k : advice) kernels.push_back(kernel_advice_json(k, top));
  return {{"schema", "raylab-advice"},
          {"schema_version", 1},
          {"profile", profile_file},
          {"variant", profile.value("variant", "")},
          {"scene", profile.value("scene", "")},
          {"settings_summary", profile.value("settings_summary", "")},
          {"gpu", profile.value("gpu", "")},
          {"git_commit", profile.value("git_commit", "")},
          {"kernels", kernels}};
}

std::string format_findings(const KernelAdvice& k, size_t top) {
  std::string out;
  char buf[512];
  std::snprintf(buf, sizeof buf, "  %-4s %-47s %9s  %-34s %s\n", "rank", "cause", "est. gain",
                "where", "evidence");
  out += buf;
  bool minor_heading = false;
  for (size_t i = 0; i < k.findings.size() && i < top; ++i) {
    const Finding& f = k.findings[i];
    if (f.minor && !minor_heading) {
      std::snprintf(buf, sizeof buf,
                    "  minor findings (each under %g%% of the kernel's samples once allocated):\n",
                    100 * kMinorGain);
      out += buf;
      minor_heading = true;
    }
    std::string where = f.lines.empty() ? std::string("(kernel)")
                                        : f.lines[0].file + ":" + std::to_string(f.lines[0].line);
    if (where.size() > 34) where = "..." + where.substr(where.size() - 31);
    if (f.lines.size() > 1) where += " +" + std::to_string(f.lines.size() - 1);
    const std::string gain = f.gain ? (f.bound ? "<=" : "") + pct(*f.gain) : std::string("-");
    std::string evidence;
    for (const auto& [key, v] : f.evidence.items()) {
      if (evidence.size() > 60) break;
      evidence += (evidence.empty() ? "" : ", ") + key + " " +
                  (v.is_number_float() ? fmt("%.3g", v.get<double>()) : v.dump());
    }
    std::snprintf(buf, sizeof buf, "  %-4zu %-47s %9s  %-34s %s\n", i + 1, cause_of(f.cause).title,
                  gain.c_str(), where.c_str(), evidence.c_str());
    out += buf;
  }
  if (k.findings.empty()) out += "  (no finding)\n";
  if (k.findings.size() > top)
    out += "  and " + std::to_string(k.findings.size() - top) + " more (--top)\n";
  for (const auto& [cause, why] : k.not_evaluated)
    out += "  not evaluated: " + cause + ": " + why + "\n";
  return out;
}

namespace {

bool shares_a_line(const Finding& a, const Finding& b) {
  for (const FindingLine& x : a.lines)
    for (const FindingLine& y : b.lines)
      if (x.file == y.file && x.line == y.line) return true;
  return false;
}

bool per_line_cause(const std::string& cause) {
  return cause == "uncoalesced-global" || cause == "shared-bank-conflicts" ||
         cause == "dependent-load-latency";
}

bool kernel_has_line(const KernelSourceProfile& k, const FindingLine& l) {
  for (const LineProfile& x : k.lines)
    if (x.file == l.file && x.line == l.line) return true;
  return false;
}

// What `f`'s cause still measures in `other` (a fix's profile, or the one before it).
double evidence_in(const Finding& f, const KernelAdvice& other, const KernelSourceProfile& k) {
  bool lines_there = false;
  if (per_line_cause(f.cause))
    for (const FindingLine& l : f.lines) lines_there = lines_there || kernel_has_line(k, l);
  double e = 0;
  for (const Finding& g : other.findings)
    if (g.cause == f.cause && (!lines_there || shares_a_line(f, g))) e += g.evidence_amount;
  return e;
}

}  // namespace

PairCheck check_pair(const KernelAdvice& before, const KernelSourceProfile& before_kernel,
                     const KernelAdvice& after, const KernelSourceProfile& after_kernel) {
  PairCheck p;
  p.kernel_before = before.name;
  p.kernel_after = after.name;
  // A change of occupancy is judged by the occupancy model itself, with the after kernel's
  // occupancy in place of the limit's: the latency samples scale with occupancy_before /
  // occupancy_after (as the bound assumes), the rest stay. It covers a limit partly lifted
  // (cuda-fixed -> cuda-iterative: 178 -> 127 registers, 12.5% -> 25%) and a limit made worse
  // (cuda-iterative -> cuda-shared: 25% -> 6.25%), which the fixed/introduced rule cannot.
  auto occupancy_of = [](const nlohmann::json& launch) {
    return launch.is_object() && launch.contains("occupancy")
               ? launch["occupancy"].value("occupancy", 0.0)
               : 0.0;
  };
  const double occ_b = occupancy_of(before.launch), occ_a = occupancy_of(after.launch);
  double occupancy_time = 1;  // the after kernel's time over the before's, from occupancy alone
  if (occ_b > 0 && occ_a > 0 && occ_a != occ_b && before_kernel.samples > 0) {
    double latency = 0;
    for (const LineProfile& l : before_kernel.lines)
      for (const std::string& r : latency_reasons()) latency += double(stall(l, r));
    const double share = latency / double(before_kernel.samples);
    occupancy_time = (1 - share) + share * occ_b / occ_a;
    p.occupancy = {{"before", occ_b},
                   {"after", occ_a},
                   {"latency_share", share},
                   {"gain", 1 - occupancy_time},
                   {"model", "(1 - latency share) + latency share x occupancy " + pct(occ_b) +
                                 " / " + pct(occ_a) + ": the latency samples (" + pct(share) +
                                 " of the kernel's) scale with the occupancy"}};
  }
  const bool occupancy_changed = occupancy_time != 1;
  for (const Finding& f : before.findings) {
    const bool fixed = evidence_in(f, after, after_kernel) < kFixedBelow * f.evidence_amount;
    if (occupancy_changed && f.cause == "occupancy-limit") {
      p.findings.emplace_back(f, fixed);
      continue;  // counted by the occupancy model
    }
    if (fixed && f.gain) {
      p.fixed_gain += *f.gain;
      p.includes_bounds = p.includes_bounds || f.bound;
    }
    p.findings.emplace_back(f, fixed);
  }
  for (const Finding& g : after.findings) {
    if (evidence_in(g, before, before_kernel) >= kFixedBelow * g.evidence_amount) continue;
    if (occupancy_changed && g.cause == "occupancy-limit") continue;
    if (g.gain) {
      p.introduced_cost += *g.gain;
      p.includes_bounds = p.includes_bounds || g.bound;
    }
    p.introduced.push_back(g);
  }
  p.predicted_gain =
      1 - (1 - p.fixed_gain) * occupancy_time / (1 - std::min(p.introduced_cost, 0.99));
  return p;
}

nlohmann::json to_json(const PairCheck& p) {
  nlohmann::json fixed = nlohmann::json::array(), kept = nlohmann::json::array(),
                 introduced = nlohmann::json::array();
  for (size_t i = 0; i < p.findings.size(); ++i)
    (p.findings[i].second ? fixed : kept).push_back(finding_json(p.findings[i].first, i + 1));
  for (size_t i = 0; i < p.introduced.size(); ++i)
    introduced.push_back(finding_json(p.introduced[i], i + 1));
  auto opt = [](const std::optional<double>& v) {
    return v ? nlohmann::json(*v) : nlohmann::json(nullptr);
  };
  nlohmann::json j = {{"before", {{"variant", p.before_variant}, {"kernel", p.kernel_before}}},
                      {"after", {{"variant", p.after_variant}, {"kernel", p.kernel_after}}},
                      {"fixed", fixed},
                      {"kept", kept},
                      {"introduced", introduced},
                      {"fixed_gain", p.fixed_gain},
                      {"introduced_cost", p.introduced_cost},
                      {"includes_bounds", p.includes_bounds},
                      {"occupancy_change", p.occupancy},
                      {"predicted_gain", p.predicted_gain},
                      {"before_ms", opt(p.before_ms)},
                      {"after_ms", opt(p.after_ms)},
                      {"measured_gain", opt(p.measured_gain)}};
  if (p.measured_gain && std::fabs(*p.measured_gain) > 0)
    j["estimate_over_measured"] = p.predicted_gain / *p.measured_gain;
  else
    j["estimate_over_measured"] = nullptr;
  return j;
}

std::string format_pair(const PairCheck& p) {
  std::string out = p.after_variant + " against " + p.before_variant + ": predicted gain " +
                    pct(p.predicted_gain) + (p.includes_bounds ? " (with bounds)" : "") +
                    " (fixed " + pct(p.fixed_gain) + ", introduced " + pct(p.introduced_cost) + ")";
  if (p.measured_gain)
    out += ", measured " + pct(*p.measured_gain) + " (" + fmt("%.3g", *p.before_ms) + " ms -> " +
           fmt("%.3g", *p.after_ms) + " ms)";
  out += "\n";
  if (!p.occupancy.is_null())
    out += "  occupancy  " + pct(p.occupancy["before"].get<double>()) + " -> " +
           pct(p.occupancy["after"].get<double>()) + ": " + pct(p.occupancy["gain"].get<double>()) +
           " (" + p.occupancy["model"].get<std::string>() + ")\n";
  for (const auto& [f, fixed] : p.findings)
    if (fixed)
      out += "  fixed      " + std::string(cause_of(f.cause).title) + ": " +
             (f.gain ? pct(*f.gain) : std::string("-")) + "\n";
  for (const Finding& g : p.introduced)
    out += "  introduced " + std::string(cause_of(g.cause).title) + ": " +
           (g.gain ? pct(*g.gain) : std::string("-")) + "\n";
  return out;
}

}  // namespace raylab
