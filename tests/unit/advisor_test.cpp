// raylab advise without a GPU: each cause fires on a kernel made to show it and not on one that
// does not, the estimates' arithmetic (docs/advisor.md), the overlap rule, the ranking, the
// pair check and the JSON.
#include "profiling/advisor.h"

#include <gtest/gtest.h>

#include <algorithm>
#include <sstream>

#include "renderers/core/features.h"

namespace raylab {
namespace {

constexpr const char* kInst = "smsp__sass_inst_executed";
constexpr const char* kThreads = "smsp__sass_thread_inst_executed";
constexpr const char* kPredOn = "smsp__sass_thread_inst_executed_pred_on";
constexpr const char* kDivergent = "smsp__sass_branch_targets_threads_divergent";
constexpr const char* kUniform = "smsp__sass_branch_targets_threads_uniform";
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

const std::vector<const char*>& all_counters() {
  static const std::vector<const char*> c = {
      kInst,         kThreads, kPredOn,      kDivergent, kUniform, kSectors,
      kSectorsIdeal, kShared,  kSharedIdeal, kDadd,      kDmul,    kDfma,
      kConversion,   kLocalLd, kLocalSt,     kGlobalLd,  kGlobalSt};
  return c;
}

// A line of 1000 warp instructions at 32 threads, no memory, no branch: adjust from there.
LineProfile plain_line(uint32_t line, std::map<std::string, uint64_t> stalls = {}) {
  LineProfile l;
  l.file = "renderers/core/a.h";
  l.line = line;
  l.code = "code of line " + std::to_string(line);
  for (const char* c : all_counters()) l.counters[c] = 0;
  l.counters[kInst] = 1000;
  l.counters[kThreads] = l.counters[kPredOn] = 32000;
  for (const auto& [r, n] : stalls) l.samples += n;
  l.stalls = std::move(stalls);
  return l;
}

// A kernel of `lines`, its totals summed, with a filler line so the kernel has 1000 samples.
KernelSourceProfile kernel_of(std::vector<LineProfile> lines, uint64_t total_samples = 1000) {
  KernelSourceProfile k;
  k.name = "render_test";
  k.function = "_Z11render_testv";
  k.has_line_info = true;
  uint64_t samples = 0;
  for (const LineProfile& l : lines) samples += l.samples;
  if (samples < total_samples)
    lines.push_back(plain_line(999, {{"selected", total_samples - samples}}));
  for (const LineProfile& l : lines) {
    for (const auto& [c, v] : l.counters) k.totals[c] += v;
    for (const auto& [r, v] : l.stalls) k.stalls[r] += v;
    k.samples += l.samples;
  }
  k.lines = std::move(lines);
  return k;
}

// 10 blocks of 64 threads: 20 warps.
nlohmann::json launch(double occupancy = 1.0, double relaxed = 1.0, const char* limiter = "warps") {
  return {
      {"grid", {10, 1, 1}},
      {"block", {64, 1, 1}},
      {"threads_per_block", 64},
      {"registers_per_thread", 64},
      {"local_bytes_per_thread", 0},
      {"static_shared_bytes", 0},
      {"dynamic_shared_bytes", 0},
      {"occupancy",
       {{"occupancy", occupancy}, {"occupancy_without_limiter", relaxed}, {"limiter", limiter}}}};
}

const Finding* find(const KernelAdvice& a, const std::string& cause) {
  for (const Finding& f : a.findings)
    if (f.cause == cause) return &f;
  return nullptr;
}

TEST(Advisor, Fp64LeftoversFireOnTheLinesWithFp64AndTheEstimateIsTheDocumentedSum) {
  LineProfile l = plain_line(10, {{"math_pipe_throttle", 40}, {"wait", 20}, {"selected", 30}});
  l.counters[kDfma] = 3200;        // a tenth of the line's 32000 thread instructions
  l.counters[kConversion] = 1600;  // a twentieth
  const KernelAdvice a = advise_kernel(kernel_of({l, plain_line(11, {{"wait", 50}})}), launch());
  const Finding* f = find(a, "fp64-leftovers");
  ASSERT_NE(f, nullptr);
  ASSERT_EQ(f->lines.size(), 1u);
  EXPECT_EQ(f->lines[0].line, 10u);
  // (0.1 + 0.05) x 40 + (0.05 + 0.05) x 20 + 0.05 x 30 = 6 + 2 + 1.5 of 1000 samples.
  ASSERT_TRUE(f->gain);
  EXPECT_NEAR(*f->gain, 0.0095, 1e-12);
  EXPECT_DOUBLE_EQ(f->evidence["fp64_thread_inst"].get<double>(), 3200);
  EXPECT_FALSE(f->bound);
}

TEST(Advisor, Fp64DoesNotFireWithoutFp64OrWhenFp64IsTheKernelsWork) {
  EXPECT_EQ(
      find(advise_kernel(kernel_of({plain_line(10, {{"wait", 5}})}), launch()), "fp64-leftovers"),
      nullptr);
  LineProfile all_fp64 = plain_line(10, {{"wait", 5}});
  all_fp64.counters[kDfma] = 32000;  // cuda-reference: fp64 by design
  EXPECT_EQ(find(advise_kernel(kernel_of({all_fp64}), launch()), "fp64-leftovers"), nullptr);
}

TEST(Advisor, ARepeatedGlobalReadModifyWriteFiresWithOneStoreLeft) {
  LineProfile rmw = plain_line(20, {{"long_scoreboard", 100}, {"selected", 100}});
  rmw.counters[kGlobalLd] = rmw.counters[kGlobalSt] = 100;  // 5 a warp for the 20 warps
  LineProfile once = plain_line(30, {{"long_scoreboard", 100}});
  once.counters[kGlobalLd] = once.counters[kGlobalSt] = 20;  // one a warp: no loop
  const KernelAdvice a = advise_kernel(kernel_of({rmw, once}), launch());
  const Finding* f = find(a, "global-rmw-loop");
  ASSERT_NE(f, nullptr);
  ASSERT_EQ(f->lines.size(), 1u);
  EXPECT_EQ(f->lines[0].line, 20u);
  EXPECT_DOUBLE_EQ(f->lines[0].evidence["stores_per_warp"].get<double>(), 5);
  EXPECT_NEAR(*f->gain, 0.8 * 200 / 1000, 1e-12);  // (1 - 1/5) of the line's 200 samples
}

TEST(Advisor, APersistentKernelsStoresAreCountedPerWarpOfPixels) {
  // 20 warps launched, each rendering 5 warps of pixels: 100 stores are one a pixel.
  LineProfile l = plain_line(20, {{"selected", 100}});
  l.counters[kGlobalLd] = l.counters[kGlobalSt] = 100;
  const KernelSourceProfile k = kernel_of({l});
  EXPECT_NE(find(advise_kernel(k, launch()), "global-rmw-loop"), nullptr);
  EXPECT_EQ(find(advise_kernel(k, launch(), /*pixels=*/3200), "global-rmw-loop"), nullptr);
}

TEST(Advisor, AdjacentReadModifyWriteLinesAreOneFinding) {
  std::vector<LineProfile> lines;
  for (uint32_t n : {40u, 41u, 42u, 60u}) {
    LineProfile l = plain_line(n, {{"selected", 10}});
    l.counters[kGlobalLd] = l.counters[kGlobalSt] = 40;
    lines.push_back(l);
  }
  const KernelAdvice a = advise_kernel(kernel_of(lines), launch());
  size_t rmw = 0;
  for (const Finding& f : a.findings) rmw += f.cause == "global-rmw-loop";
  EXPECT_EQ(rmw, 2u);  // 40-42, and 60
}

TEST(Advisor, LocalMemoryClaimsTheLocalShareOfTheMemoryWaits) {
  LineProfile l = plain_line(50, {{"long_scoreboard", 80}, {"lg_throttle", 20}, {"selected", 40}});
  l.counters[kLocalLd] = 300;
  l.counters[kLocalSt] = 100;  // 400 local of 500 memory instructions, 400 of 1000 instructions
  l.counters[kGlobalLd] = 100;
  const KernelAdvice a = advise_kernel(kernel_of({l}), launch());
  const Finding* f = find(a, "local-memory");
  ASSERT_NE(f, nullptr);
  EXPECT_NEAR(*f->gain, (0.8 * 100 + 0.4 * 40) / 1000, 1e-12);
  EXPECT_EQ(find(advise_kernel(kernel_of({plain_line(50, {{"long_scoreboard", 9}})}), launch()),
                 "local-memory"),
            nullptr);
}

TEST(Advisor, UncoalescedAccessFiresOnTheLineWithFourSectorsForEachIdealOne) {
  LineProfile bad = plain_line(60, {{"long_scoreboard", 100}, {"lg_throttle", 20}});
  bad.counters[kSectors] = 4000;
  bad.counters[kSectorsIdeal] = 1000;
  LineProfile good = plain_line(61, {{"long_scoreboard", 100}});
  good.counters[kSectors] = good.counters[kSectorsIdeal] = 4000;
  const KernelAdvice a = advise_kernel(kernel_of({bad, good}), launch());
  const Finding* f = find(a, "uncoalesced-global");
  ASSERT_NE(f, nullptr);
  EXPECT_EQ(f->lines[0].line, 60u);
  EXPECT_NEAR(*f->gain, 0.75 * 120 / 1000, 1e-12);
  size_t n = 0;
  for (const Finding& g : a.findings) n += g.cause == "uncoalesced-global";
  EXPECT_EQ(n, 1u);
}

TEST(Advisor, BankConflictsFireOnExcessWavefronts) {
  LineProfile l = plain_line(70, {{"mio_throttle", 50}, {"short_scoreboard", 50}});
  l.counters[kShared] = 2000;
  l.counters[kSharedIdeal] = 1000;
  const Finding* f = find(advise_kernel(kernel_of({l}), launch()), "shared-bank-conflicts");
  ASSERT_NE(f, nullptr);
  EXPECT_NEAR(*f->gain, 0.5 * 100 / 1000, 1e-12);
  LineProfile clean = l;
  clean.counters[kShared] = 1000;
  EXPECT_EQ(find(advise_kernel(kernel_of({clean}), launch()), "shared-bank-conflicts"), nullptr);
}

TEST(Advisor, DivergenceIsABoundOnTheIdleLanes) {
  LineProfile branch = plain_line(80, {{"branch_resolving", 10}});
  branch.counters[kDivergent] = 50;
  branch.counters[kUniform] = 50;
  LineProfile half = plain_line(81, {{"selected", 200}});
  half.counters[kThreads] = half.counters[kPredOn] = 16000;  // 16 of 32 lanes
  const Finding* f = find(advise_kernel(kernel_of({branch, half}), launch()), "divergent-branches");
  ASSERT_NE(f, nullptr);
  EXPECT_TRUE(f->bound);
  EXPECT_EQ(f->lines[0].line, 80u);                // the branch is shown
  EXPECT_NEAR(*f->gain, 0.5 * 200 / 1000, 1e-12);  // the idle half of the line's samples
}

TEST(Advisor, OccupancyLimitedByRegistersIsABoundOnTheLatencySamples) {
  // Latency samples on a line that is not a load's: only occupancy claims them.
  LineProfile l = plain_line(90, {{"short_scoreboard", 300}, {"selected", 100}});
  const KernelAdvice a = advise_kernel(kernel_of({l}), launch(0.25, 1.0, "registers"));
  const Finding* f = find(a, "occupancy-limit");
  ASSERT_NE(f, nullptr);
  EXPECT_TRUE(f->bound);
  EXPECT_NEAR(*f->gain, 0.75 * 300 / 1000, 1e-12);
  EXPECT_EQ(find(advise_kernel(kernel_of({l}), launch(0.5, 0.5, "warps")), "occupancy-limit"),
            nullptr);
}

TEST(Advisor, ABoundWhoseSamplesAnotherClaimedIsRankedLastAsMinor) {
  // 300 long_scoreboard samples: the load-latency bound (all of them, 0.3) comes before the
  // occupancy bound (3/4 of them, 0.225), so occupancy is left nothing: listed, but last and
  // marked minor.
  LineProfile l = plain_line(90, {{"long_scoreboard", 300}, {"selected", 100}});
  const KernelAdvice a = advise_kernel(kernel_of({l}), launch(0.25, 1.0, "registers"));
  const Finding* load = find(a, "dependent-load-latency");
  ASSERT_NE(load, nullptr);
  EXPECT_NEAR(*load->gain, 0.3, 1e-12);
  EXPECT_FALSE(load->minor);
  const Finding* occupancy = find(a, "occupancy-limit");
  ASSERT_NE(occupancy, nullptr);
  EXPECT_TRUE(occupancy->minor);
  EXPECT_NEAR(*occupancy->gain, 0.0, 1e-12);
  EXPECT_EQ(a.minor_findings, 1u);
  EXPECT_EQ(a.findings.back().cause, "occupancy-limit");
  EXPECT_NE(format_findings(a, 10).find("minor findings"), std::string::npos);
}

TEST(Advisor, APairWhoseOccupancyChangedIsPredictedByTheOccupancyModel) {
  // 600 of 1000 samples are latency (wait, long_scoreboard): doubling the occupancy halves them
  // (gain 0.3); quartering it makes them four times as many (time 0.4 + 2.4 = 2.8, gain -1.8).
  LineProfile l = plain_line(90, {{"wait", 400}, {"long_scoreboard", 200}, {"selected", 400}});
  const KernelSourceProfile k = kernel_of({l});
  const KernelAdvice before = advise_kernel(k, launch(0.125, 1.0, "registers"));
  PairCheck up = check_pair(before, k, advise_kernel(k, launch(0.25, 1.0, "registers")), k);
  EXPECT_NEAR(up.predicted_gain, 0.3, 1e-12);
  EXPECT_NEAR(up.occupancy["latency_share"].get<double>(), 0.6, 1e-12);
  PairCheck down = check_pair(before, k, advise_kernel(k, launch(0.03125, 1.0, "registers")), k);
  EXPECT_NEAR(down.predicted_gain, -1.8, 1e-12);
  // The same occupancy: no occupancy term.
  PairCheck same = check_pair(before, k, before, k);
  EXPECT_TRUE(same.occupancy.is_null());
  EXPECT_NEAR(same.predicted_gain, 0.0, 1e-12);
  EXPECT_NE(format_pair(up).find("occupancy  12.5% -> 25.0%"), std::string::npos);
}

// An all-features kernel (cuda-bvh-general's template) with per-PC counts: `executed` of the
// line's `pcs` PCs ran.
LineProfile line_with_pcs(uint32_t line, uint32_t pcs, uint32_t executed,
                          std::map<std::string, uint64_t> stalls) {
  LineProfile l = plain_line(line, std::move(stalls));
  for (uint32_t i = 0; i < pcs; ++i) {
    l.pc_offsets.push_back(16 * (uint64_t(line) * 64 + i));
    l.pc_inst.push_back(i < executed ? 100 : 0);
    l.pc_thread_inst.push_back(i < executed ? 3200 : 0);
  }
  l.pcs = pcs;
  return l;
}

constexpr const char* kGeneralKernel =
    "_ZN6raylab44_GLOBAL__N__d32385f6_11_cuda_bvh_cu_f77b205210render_bvhILj4294967295ELi4ENS_"
    "9BvhAccelTILj4294967295ELj32EEEEEvPKNS_9SceneViewENS_8PixelJobENS0_9TileQueueE";
// The same template for the paper scene's features (kSpheresMirrors = 357), from another build
// (another anonymous-namespace hash), as nvdisasm -g lists it.
constexpr const char* kSpecialisedListing = R"SASS(
.text._ZN6raylab44_GLOBAL__N__72866393_11_cuda_bvh_cu_f77b205210render_bvhILj357ELi4ENS_9BvhAccelTILj357ELj32EEEEEvPKNS_9SceneViewENS_8PixelJobENS0_9TileQueueE:
	//## File "/build/raylab/renderers/core/a.h", line 10
        /*0000*/                   LDC R1, c[0x0][0x28] ;
        /*0010*/                   IADD3 R1, R1, -0x200, RZ ;
	//## File "/build/raylab/renderers/core/a.h", line 20
        /*0020*/                   FFMA R3, R3, R3, R4 ;
	//## File "/build/raylab/renderers/core/b.h", line 30
        /*0030*/                   EXIT ;
)SASS";

TEST(Advisor, UnneededFeaturesClaimTheExecutedCodeTheSpecialisedKernelLacks) {
  // Line 10: 8 PCs executed, the specialised kernel has 2 there: 3/4 of its samples go. Line 20:
  // 4 of 6 executed, 1 kept: 3/4. Line 30 is in a.h here but b.h in the listing, so the
  // specialised kernel has nothing on it: all of it goes. Line 50 executes nothing.
  std::vector<LineProfile> lines = {line_with_pcs(10, 8, 8, {{"wait", 200}}),
                                    line_with_pcs(20, 6, 4, {{"wait", 40}, {"selected", 40}}),
                                    line_with_pcs(30, 3, 3, {{"selected", 100}}),
                                    line_with_pcs(50, 2, 0, {{"wait", 50}})};
  KernelSourceProfile k = kernel_of(lines);
  k.function = kGeneralKernel;
  std::istringstream in(kSpecialisedListing);
  const SassLineCounts listing = parse_sass_line_info(in);
  AdviseContext c;
  c.scene_features = kSpheresMirrors & ~kFeatureDirectionalLight;  // covered by kSpheresMirrors
  c.line_info = &listing;
  const KernelAdvice a = advise_kernel(k, launch(), c);
  const Finding* f = find(a, "unneeded-features");
  ASSERT_NE(f, nullptr);
  EXPECT_FALSE(f->bound);
  // 200 x 3/4 + 80 x 3/4 + 100 = 310 of 1000 samples.
  EXPECT_NEAR(*f->gain, 0.31, 1e-12);
  ASSERT_EQ(f->lines.size(), 3u);
  EXPECT_EQ(f->lines[0].line, 10u);
  EXPECT_EQ(f->lines[0].evidence["specialised_instructions"], 2);
  EXPECT_EQ(f->evidence["compiled_for"], "all features");
  // 1000 warp instructions a line: 750 + 750 + 1000.
  EXPECT_NEAR(f->evidence_amount, 2500, 1e-9);

  // The kernel already compiled for the scene's set: nothing to say.
  KernelSourceProfile specialised = k;
  specialised.function = std::string(kGeneralKernel);
  for (const char* from = "Lj4294967295E"; specialised.function.find(from) != std::string::npos;)
    specialised.function.replace(specialised.function.find(from), 13, "Lj357E");
  EXPECT_EQ(find(advise_kernel(specialised, launch(), c), "unneeded-features"), nullptr);
  // A scene that needs every feature: no smaller kernel.
  AdviseContext all = c;
  all.scene_features = kAllFeatures;
  EXPECT_EQ(find(advise_kernel(k, launch(), all), "unneeded-features"), nullptr);
  // Without the listing, or without the scene's features, it is named as not evaluated.
  AdviseContext no_listing = c;
  no_listing.line_info = nullptr;
  const KernelAdvice n = advise_kernel(k, launch(), no_listing);
  EXPECT_EQ(find(n, "unneeded-features"), nullptr);
  EXPECT_NE(n.not_evaluated.at("unneeded-features").find("nvdisasm"), std::string::npos);
  AdviseContext no_scene = c;
  no_scene.scene_features.reset();
  EXPECT_EQ(advise_kernel(k, launch(), no_scene).not_evaluated.count("unneeded-features"), 1u);
  // A kernel not templated on features is not concerned.
  EXPECT_EQ(advise_kernel(kernel_of(lines), launch(), c).not_evaluated.count("unneeded-features"),
            0u);
}

TEST(Advisor, AKernelsFeatureSetIsReadOffItsMangledName) {
  EXPECT_EQ(kernel_feature_set(kGeneralKernel), kAllFeatures);
  EXPECT_EQ(kernel_feature_set("_Z10render_bvhILj357ELi4EEvv"), kSpheresMirrors);
  EXPECT_EQ(kernel_feature_set("_Z10render_bvhILj358ELi4EEvv"), std::nullopt);  // not a set
  EXPECT_EQ(kernel_feature_set("_Z15render_baselinev"), std::nullopt);
  EXPECT_EQ(kernel_feature_set("_Z1fILj123456789012345678901EEvv"), std::nullopt);  // too long
}

TEST(Advisor, APairThatSpecialisesTheKernelFixesTheUnneededFeatures) {
  std::vector<LineProfile> lines = {line_with_pcs(10, 8, 8, {{"wait", 200}})};
  KernelSourceProfile general = kernel_of(lines);
  general.function = kGeneralKernel;
  KernelSourceProfile specialised = kernel_of({line_with_pcs(10, 2, 2, {{"wait", 50}})}, 850);
  specialised.function = general.function;
  specialised.function.replace(specialised.function.find("Lj4294967295E"), 13, "Lj357E");
  specialised.function.replace(specialised.function.find("Lj4294967295E"), 13, "Lj357E");
  std::istringstream in(kSpecialisedListing);
  const SassLineCounts listing = parse_sass_line_info(in);
  AdviseContext c;
  c.scene_features = kSpheresMirrors;
  c.line_info = &listing;
  const PairCheck p = check_pair(advise_kernel(general, launch(), c), general,
                                 advise_kernel(specialised, launch(), c), specialised);
  EXPECT_NEAR(p.fixed_gain, 0.15, 1e-12);  // 200 x 3/4 of 1000
  EXPECT_NEAR(p.predicted_gain, 0.15, 1e-12);
}

TEST(Advisor, ASampleIsClaimedOnceAndEstimatesComeBeforeBounds) {
  // One line that is both an RMW in a loop (claims 4/5 of everything) and fp64 (claims its
  // math_pipe_throttle): the RMW, an estimate with the larger stand-alone gain, takes its share
  // first; the divergence bound gets only what is left of the line.
  LineProfile l = plain_line(100, {{"math_pipe_throttle", 500}});
  l.counters[kGlobalLd] = l.counters[kGlobalSt] = 100;
  l.counters[kDfma] = 4000;                            // a quarter of the line's
  l.counters[kThreads] = l.counters[kPredOn] = 16000;  // and half the lanes idle
  l.counters[kDivergent] = 10;
  const KernelAdvice a = advise_kernel(kernel_of({l}), launch());
  const Finding* rmw = find(a, "global-rmw-loop");
  const Finding* fp64 = find(a, "fp64-leftovers");
  ASSERT_TRUE(rmw && fp64);
  EXPECT_NEAR(*rmw->gain, 0.4, 1e-12);   // 400 of the 500
  EXPECT_NEAR(*fp64->gain, 0.1, 1e-12);  // the 100 left (alone it would claim 125)
  EXPECT_NEAR(fp64->standalone_gain, 0.125, 1e-12);
  double claimed = 0;
  for (const Finding& f : a.findings) claimed += f.gain.value_or(0);
  EXPECT_LE(claimed, 0.5 + 1e-12);
  // Ranked by the allocated estimate.
  EXPECT_EQ(a.findings.front().cause, "global-rmw-loop");
}

TEST(Advisor, ACauseWhoseCountersAreMissingIsNamedNotSilentlySkipped) {
  KernelSourceProfile k = kernel_of({plain_line(10, {{"wait", 5}})});
  for (LineProfile& l : k.lines) l.counters.erase(kDfma);
  k.totals.erase(kDfma);
  const KernelAdvice a = advise_kernel(k, nlohmann::json());
  EXPECT_TRUE(a.not_evaluated.count("fp64-leftovers"));
  EXPECT_TRUE(a.not_evaluated.count("occupancy-limit"));  // no launch record
  EXPECT_TRUE(a.not_evaluated.count("global-rmw-loop"));
}

TEST(Advisor, WithoutSamplesFindingsHaveNoEstimate) {
  LineProfile l = plain_line(10);
  l.counters[kDfma] = 3200;
  const KernelAdvice a = advise_kernel(kernel_of({l}, 0), launch());
  const Finding* f = find(a, "fp64-leftovers");
  ASSERT_NE(f, nullptr);
  EXPECT_FALSE(f->gain);
  EXPECT_TRUE(a.not_evaluated.count("estimates"));
}

TEST(Advisor, APairCheckNamesWhatTheFixRemovedAndWhatItBrought) {
  LineProfile fp64 = plain_line(10, {{"math_pipe_throttle", 200}});
  fp64.counters[kDfma] = 3200;
  LineProfile rmw = plain_line(20, {{"selected", 100}});
  rmw.counters[kGlobalLd] = rmw.counters[kGlobalSt] = 100;
  const KernelSourceProfile before = kernel_of({fp64, rmw});
  // The fix: no fp64, the RMW kept, and a bank conflict that was not there.
  LineProfile conflict = plain_line(30, {{"mio_throttle", 100}});
  conflict.counters[kShared] = 2000;
  conflict.counters[kSharedIdeal] = 1000;
  const KernelSourceProfile after = kernel_of({plain_line(10, {{"wait", 10}}), rmw, conflict});
  const PairCheck p =
      check_pair(advise_kernel(before, launch()), before, advise_kernel(after, launch()), after);
  size_t fixed = 0;
  for (const auto& [f, is_fixed] : p.findings) {
    if (f.cause == "fp64-leftovers") {
      EXPECT_TRUE(is_fixed);
    }
    if (f.cause == "global-rmw-loop") {
      EXPECT_FALSE(is_fixed);
    }
    fixed += is_fixed;
  }
  EXPECT_EQ(fixed, 1u);
  EXPECT_NEAR(p.fixed_gain, 0.1 * 200 / 1000, 1e-12);
  ASSERT_EQ(p.introduced.size(), 1u);
  EXPECT_EQ(p.introduced[0].cause, "shared-bank-conflicts");
  EXPECT_NEAR(p.introduced_cost, 0.05, 1e-12);
  EXPECT_NEAR(p.predicted_gain, 1 - (1 - 0.02) / (1 - 0.05), 1e-12);
}

TEST(Advisor, TheJsonRanksFindingsAndCarriesTheModelAndTheAdvice) {
  LineProfile l = plain_line(10, {{"math_pipe_throttle", 100}});
  l.counters[kDfma] = 3200;
  nlohmann::json profile = {{"schema", "raylab-source-profile"},
                            {"schema_version", 1},
                            {"variant", "cuda-baseline"},
                            {"kernels", {to_json(kernel_of({l}))}}};
  profile["kernels"][0]["launch"] = launch();
  const std::vector<KernelAdvice> advice = advise_profile(profile, "p.json");
  const nlohmann::json j = advice_json(profile, advice, 5, "p.json");
  EXPECT_EQ(j["schema"], "raylab-advice");
  EXPECT_EQ(j["variant"], "cuda-baseline");
  const nlohmann::json& f = j["kernels"][0]["findings"][0];
  EXPECT_EQ(f["rank"], 1);
  EXPECT_EQ(f["cause"], "fp64-leftovers");
  EXPECT_EQ(f["lines"][0]["file"], "renderers/core/a.h");
  EXPECT_FALSE(f["estimate"]["model"].get<std::string>().empty());
  EXPECT_FALSE(f["advice"].get<std::string>().empty());
  EXPECT_NE(format_findings(advice[0], 5).find("fp64 in an fp32 kernel"), std::string::npos);
}

TEST(Advisor, AProfileOfAnotherSchemaIsRefusedNamingTheFile) {
  try {
    advise_profile({{"schema", "raylab-results"}}, "results.json");
    FAIL();
  } catch (const std::runtime_error& e) {
    EXPECT_NE(std::string(e.what()).find("results.json"), std::string::npos);
  }
}

}  // namespace
}  // namespace raylab
