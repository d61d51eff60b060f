// Source profiles without a GPU: per-PC records summed per line, the derived figures, the JSON
// round trip, the diff ranking, the kernel-level check and the calibration's checks.
#include "profiling/source_profile.h"

#include <gtest/gtest.h>

#include <map>

#include "profiling/source_calibration.h"

namespace raylab {
namespace {

constexpr const char* kInst = "smsp__sass_inst_executed";
constexpr const char* kThreads = "smsp__sass_thread_inst_executed";
constexpr const char* kDivergent = "smsp__sass_branch_targets_threads_divergent";
constexpr const char* kUniform = "smsp__sass_branch_targets_threads_uniform";
constexpr const char* kRequests = "smsp__sass_inst_executed_op_global";
constexpr const char* kSectors = "smsp__sass_sectors_mem_global";

PcRecord sass(const std::string& fn, uint64_t pc, uint64_t inst, uint64_t threads,
              uint64_t divergent = 0, uint64_t uniform = 0) {
  PcRecord r;
  r.function = fn;
  r.cubin_crc = 7;
  r.pc_offset = pc;
  r.counters = {{kInst, inst}, {kThreads, threads}, {kDivergent, divergent}, {kUniform, uniform}};
  return r;
}

PcRecord sampled(const std::string& fn, uint64_t pc, std::map<std::string, uint64_t> stalls) {
  PcRecord r;
  r.function = fn;
  r.cubin_crc = 7;
  r.pc_offset = pc;
  for (const auto& [k, v] : stalls) r.samples += v;
  r.stalls = std::move(stalls);
  return r;
}

// pc -> line in /src/renderers/core/a.h; pc 0x900 has no line.
SourceLocation resolve(const PcRecord& r) {
  static const std::map<uint64_t, uint32_t> lines = {
      {0x10, 3}, {0x20, 3}, {0x30, 5}, {0x40, 8}, {0x50, 8}};
  auto it = lines.find(r.pc_offset);
  if (it == lines.end()) return {};
  return {"/src/renderers/core/a.h", it->second};
}

std::vector<KernelSourceProfile> two_kernels() {
  std::vector<PcRecord> records = {
      sass("_Z5smallv", 0x10, 10, 320),
      sass("_Z3bigv", 0x10, 100, 3200),
      sass("_Z3bigv", 0x20, 50, 800, /*divergent=*/4, /*uniform=*/12),
      sass("_Z3bigv", 0x30, 200, 6400),
      sass("_Z3bigv", 0x900, 5, 160),
      sampled("_Z3bigv", 0x20, {{"long_scoreboard", 30}, {"selected", 10}}),
      sampled("_Z3bigv", 0x30, {{"selected", 60}}),
  };
  return aggregate_by_line(
      records, resolve, "/src",
      [](const std::string& file, uint32_t line) -> std::optional<std::string> {
        return file + " line " + std::to_string(line);
      });
}

const LineProfile& line(const KernelSourceProfile& k, uint32_t n) {
  for (const LineProfile& l : k.lines)
    if (l.line == n) return l;
  throw std::runtime_error("no line " + std::to_string(n));
}

TEST(SourceProfile, SumsEachLinesPcsAndKeepsUnattributedApart) {
  const auto kernels = two_kernels();
  ASSERT_EQ(kernels.size(), 2u);
  const KernelSourceProfile& big = kernels[0];  // heaviest first
  EXPECT_EQ(big.name, "big");
  EXPECT_EQ(big.instructions, 4u);
  EXPECT_TRUE(big.has_line_info);
  ASSERT_EQ(big.lines.size(), 2u);
  const LineProfile& l3 = line(big, 3);
  EXPECT_EQ(l3.file, "renderers/core/a.h");
  EXPECT_EQ(l3.pcs, 2u);
  EXPECT_EQ(l3.counters.at(kInst), 150u);
  EXPECT_EQ(l3.counters.at(kThreads), 4000u);
  EXPECT_EQ(l3.counters.at(kDivergent), 4u);
  EXPECT_EQ(l3.samples, 40u);
  EXPECT_EQ(l3.stalls.at("long_scoreboard"), 30u);
  EXPECT_EQ(*l3.code, "renderers/core/a.h line 3");
  EXPECT_EQ(big.unattributed.pcs, 1u);
  EXPECT_EQ(big.unattributed.counters.at(kInst), 5u);
  EXPECT_EQ(big.totals.at(kInst), 355u);
  EXPECT_EQ(big.samples, 100u);
  EXPECT_EQ(kernels[1].name, "small");
}

TEST(SourceProfile, EachLineListsItsPcsWithTheirInstructions) {
  // Line 3 holds PCs 0x10 (100 warp, 3200 thread instructions) and 0x20 (50, 800); a sampled
  // record of 0x20 adds samples, not instructions.
  const KernelSourceProfile big = two_kernels()[0];
  const LineProfile& l3 = line(big, 3);
  EXPECT_EQ(l3.pc_offsets, (std::vector<uint64_t>{0x10, 0x20}));
  EXPECT_EQ(l3.pc_inst, (std::vector<uint64_t>{100, 50}));
  EXPECT_EQ(l3.pc_thread_inst, (std::vector<uint64_t>{3200, 800}));
  const LineProfile back = kernel_source_profile_from_json(to_json(big)).lines[0];
  EXPECT_EQ(back.pc_offsets, l3.pc_offsets);
  EXPECT_EQ(back.pc_inst, l3.pc_inst);
  EXPECT_EQ(back.pc_thread_inst, l3.pc_thread_inst);
}

TEST(SourceProfile, DerivesSharesThreadsPerInstructionAndDivergence) {
  const KernelSourceProfile big = two_kernels()[0];
  const LineFigures f3 = line_figures(line(big, 3), big);
  EXPECT_DOUBLE_EQ(*f3.inst_share, 150.0 / 355.0);
  EXPECT_DOUBLE_EQ(*f3.threads_per_inst, 4000.0 / 150.0);
  EXPECT_EQ(*f3.divergent_branch_targets, 4u);
  EXPECT_DOUBLE_EQ(*f3.divergent_share, 4.0 / 16.0);
  EXPECT_DOUBLE_EQ(*f3.sample_share, 0.4);
  EXPECT_FALSE(f3.sectors_per_request);  // no global memory counters recorded
  const LineFigures f5 = line_figures(line(big, 5), big);
  EXPECT_DOUBLE_EQ(*f5.threads_per_inst, 32.0);
  EXPECT_FALSE(f5.divergent_share);  // no branch on the line: 0 / 0

  LineProfile mem;
  mem.counters = {{kInst, 4}, {kRequests, 2}, {kSectors, 8}};
  EXPECT_DOUBLE_EQ(*line_figures(mem, big).sectors_per_request, 4.0);
}

TEST(SourceProfile, JsonRoundTripsAndNamesWhatIsMissing) {
  const KernelSourceProfile big = two_kernels()[0];
  const nlohmann::json j = to_json(big);
  const KernelSourceProfile back = kernel_source_profile_from_json(j);
  EXPECT_EQ(back.name, big.name);
  EXPECT_EQ(back.samples, big.samples);
  EXPECT_EQ(back.totals, big.totals);
  ASSERT_EQ(back.lines.size(), big.lines.size());
  EXPECT_EQ(back.lines[0].counters, big.lines[0].counters);
  EXPECT_EQ(back.lines[0].stalls, big.lines[0].stalls);
  EXPECT_EQ(j["lines"][0]["derived"]["divergent_share"], 0.25);
  EXPECT_TRUE(j["lines"][1]["derived"]["divergent_share"].is_null());

  nlohmann::json broken = j;
  broken["lines"][1].erase("counters");
  try {
    kernel_source_profile_from_json(broken);
    FAIL() << "a line without counters was accepted";
  } catch (const std::runtime_error& e) {
    EXPECT_NE(std::string(e.what()).find("lines[1]: missing field 'counters'"), std::string::npos)
        << e.what();
  }
}

TEST(SourceProfile, PicksKernelsByNameOrPrefixAndListsThemWhenNoneMatches) {
  nlohmann::json doc = {{"kernels", nlohmann::json::array()}};
  for (const auto& k : two_kernels()) doc["kernels"].push_back(to_json(k));
  EXPECT_EQ(pick_kernel(doc, "")["name"], "big");
  EXPECT_EQ(pick_kernel(doc, "sm")["name"], "small");
  try {
    pick_kernel(doc, "render");
    FAIL();
  } catch (const std::runtime_error& e) {
    EXPECT_NE(std::string(e.what()).find("kernels: big, small"), std::string::npos) << e.what();
  }
}

TEST(SourceProfile, DiffRanksLinesByTheirDifference) {
  KernelSourceProfile a = two_kernels()[0], b = a;
  // b: line 5 runs half the instructions and has no samples; line 3 is the same.
  for (LineProfile& l : b.lines)
    if (l.line == 5) {
      l.counters[kInst] = 100;
      b.totals[kInst] -= 100;
      b.samples -= l.samples;
      l.samples = 0;
      l.stalls.clear();
    }
  LineProfile only_b;
  only_b.file = "renderers/core/b.h";
  only_b.line = 1;
  only_b.counters = {{kInst, 1}};
  b.lines.push_back(only_b);
  const nlohmann::json diff =
      diff_source_kernels(a, {"va", "big", "a.json"}, b, {"vb", "big", "b.json"});
  EXPECT_EQ(diff["schema"], "raylab-source-diff");
  ASSERT_EQ(diff["lines"].size(), 3u);
  EXPECT_EQ(diff["lines"][0]["line"], 5);
  EXPECT_DOUBLE_EQ(diff["lines"][0]["delta"]["inst_executed"].get<double>(), 100);
  EXPECT_DOUBLE_EQ(diff["lines"][0]["score"].get<double>(), 100.0 / 355.0 + 60.0 / 100.0);
  EXPECT_EQ(diff["lines"][1]["file"], "renderers/core/b.h");
  EXPECT_TRUE(diff["lines"][1]["a"].is_null());
  EXPECT_EQ(diff["lines"][2]["line"], 3);
  EXPECT_DOUBLE_EQ(diff["lines"][2]["score"].get<double>(), 0);
  EXPECT_NE(format_diff_lines(diff, 2).find("renderers/core/a.h:5"), std::string::npos);
}

TEST(SourceProfile, KernelLevelCheckIsExactAndFailsOnAnyDifference) {
  const auto kernels = two_kernels();
  std::map<std::string, std::map<std::string, double>> level = {
      {"big",
       {{std::string(kInst) + ".sum", 355},
        {std::string(kThreads) + ".sum", 10560},
        {std::string(kDivergent) + ".sum", 4},
        {std::string(kUniform) + ".sum", 12}}},
      {"small",
       {{std::string(kInst) + ".sum", 10},
        {std::string(kThreads) + ".sum", 320},
        {std::string(kDivergent) + ".sum", 0},
        {std::string(kUniform) + ".sum", 0}}}};
  bool ok = false;
  nlohmann::json rows = check_against_kernel_level(kernels, level, ok);
  EXPECT_TRUE(ok) << rows.dump(1);
  EXPECT_EQ(rows.size(), 8u);

  level["big"][std::string(kInst) + ".sum"] = 356;
  check_against_kernel_level(kernels, level, ok);
  EXPECT_FALSE(ok);

  level["big"][std::string(kInst) + ".sum"] = 355;
  level["small"].erase(std::string(kUniform) + ".sum");
  rows = check_against_kernel_level(kernels, level, ok);
  EXPECT_FALSE(ok);
  bool named = false;
  for (const auto& r : rows)
    if (!r["ok"].get<bool>()) named = r["kernel"] == "small" && r["counter"] == kUniform;
  EXPECT_TRUE(named) << rows.dump(1);
}

TEST(SourceProfile, TopLinesTableLeadsWithTheHottestLine) {
  const KernelSourceProfile big = two_kernels()[0];
  const std::string table = format_top_lines(big, 1);
  EXPECT_NE(table.find("renderers/core/a.h:5"), std::string::npos) << table;
  EXPECT_EQ(table.find("renderers/core/a.h:3"), std::string::npos) << table;
  EXPECT_NE(table.find("selected (100%)"), std::string::npos) << table;
}

TEST(SourceProfile, PathsUnderTheRootBecomeRelative) {
  EXPECT_EQ(normalise_source_path("/src/build/gpu", "../../renderers/x.h", "/src"),
            "renderers/x.h");
  EXPECT_EQ(normalise_source_path("", "/usr/local/cuda/include/a.h", "/src"),
            "/usr/local/cuda/include/a.h");
  EXPECT_EQ(normalise_source_path("", "/srcx/a.h", "/src"), "/srcx/a.h");
}

// A source profile of the calibration kernel as the device gives it, built by hand.
nlohmann::json calibration_profile(uint64_t divergent_on_split, uint64_t divergent_elsewhere,
                                   uint64_t half_threads) {
  auto l = [](uint32_t n, const char* code, uint64_t inst, uint64_t threads, uint64_t divergent) {
    LineProfile p;
    p.file = "profiling/source_calibration.cu";
    p.line = n;
    p.code = code;
    p.counters = {{kInst, inst}, {kThreads, threads}, {kDivergent, divergent}, {kUniform, 0}};
    return p;
  };
  KernelSourceProfile k;
  k.name = source_calibration_kernel_name();
  k.function = "_Z24source_calibration_splitPfi";
  k.lines = {l(10, "  float acc = 0;  // calibration: full warp", 10, 320, 0),
             l(11, "  if (lane < 16) {  // calibration: split", 10, 320, divergent_on_split),
             l(12, "    ...  // calibration: half a", 100, 100 * half_threads, 0),
             l(14, "    ...  // calibration: half b", 100, 1600, divergent_elsewhere)};
  for (const LineProfile& p : k.lines)
    for (const auto& [c, v] : p.counters) k.totals[c] += v;
  return {{"kernels", nlohmann::json::array({to_json(k)})}, {"check", {{"status", "ok"}}}};
}

TEST(SourceCalibration, PassesWhenTheSplitLineHoldsAllDivergence) {
  for (const SourceCalibrationCheck& c : check_source_calibration(calibration_profile(8, 0, 16)))
    EXPECT_TRUE(c.ok) << c.quantity << ": " << c.measured;
}

TEST(SourceCalibration, FailsWhenDivergenceLandsElsewhereOrAHalfRunsMoreThreads) {
  auto failed = [](const nlohmann::json& doc) {
    int n = 0;
    for (const SourceCalibrationCheck& c : check_source_calibration(doc)) n += !c.ok;
    return n;
  };
  EXPECT_EQ(failed(calibration_profile(8, 1, 16)), 1);
  EXPECT_EQ(failed(calibration_profile(8, 0, 17)), 1);
  EXPECT_GE(failed(calibration_profile(0, 0, 16)), 2);
  EXPECT_EQ(failed({{"kernels", nlohmann::json::array()}}), 1);
}

}  // namespace
}  // namespace raylab
