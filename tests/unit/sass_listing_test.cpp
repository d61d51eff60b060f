// The SASS listing's fp64 and conversion counters (profiling/sass_listing.h): cuobjdump's format
// as the CUDA 13 toolkit prints it, the opcode classes, and the per-line sums they give.
#include "profiling/sass_listing.h"

#include <gtest/gtest.h>

#include <sstream>

#include "profiling/sass_lines.h"
#include "profiling/source_profile.h"

namespace raylab {
namespace {

// Cut from `cuobjdump -sass` of the raylab binary built at 7e3839d (sm_90): two functions, the
// encodings' continuation lines and a predicated instruction included.
constexpr const char* kListing = R"SASS(
Fatbin elf code:
================
arch = sm_90
code version = [1,8]
host = linux
compile_size = 64bit

	code for sm_90
	.target	sm_90

		Function : _Z6kernelPf
	.headerflags	@"EF_CUDA_SM90 EF_CUDA_VIRTUAL_SM(EF_CUDA_SM90)"
        /*0000*/                   LDC R1, c[0x0][0x28] ;                         /* 0x00000a00ff017b82 */
                                                                                                      /* 0x000e220000000800 */
        /*0010*/                   F2F.F64.F32 R14, R4 ;                          /* 0x00000004000e7310 */
                                                                                                      /* 0x000e620000002500 */
        /*0020*/                   DFMA R10, -R24, R8, 1 ;                        /* 0x3ff00000180a742b */
                                                                                                      /* 0x000fe20000000800 */
        /*0030*/              @!P0 DADD R10, R10, R12 ;                       /* 0x0000000000808947 */
                                                                                                      /* 0x000fe20000000800 */
        /*0040*/                   I2FP.F32.U32 R3, R2 ;                          /* 0x0000000000808947 */
                                                                                                      /* 0x000fe20000000800 */
        /*0050*/                   FFMA R3, R3, R3, R4 ;                          /* 0x0000000000808947 */
                                                                                                      /* 0x000fe20000000800 */
        /*0060*/                   EXIT ;                                         /* 0x0000000000808947 */
                                                                                                      /* 0x000fe20000000800 */
		..........

		Function : _Z5otherv
	.headerflags	@"EF_CUDA_SM90 EF_CUDA_VIRTUAL_SM(EF_CUDA_SM90)"
        /*0000*/                   DMUL R2, R2, R4 ;                              /* 0x00000a00ff017b82 */
                                                                                                      /* 0x000e220000000800 */
        /*0010*/                   EXIT ;                                         /* 0x00000004000e7310 */
                                                                                                      /* 0x000e620000002500 */
)SASS";

SassListing parse(const std::string& text) {
  std::istringstream in(text);
  return parse_cuobjdump_sass(in);
}

TEST(SassListing, ParsesEachFunctionsInstructionsByOffset) {
  const SassListing l = parse(kListing);
  ASSERT_EQ(l.size(), 2u);
  const auto& k = l.at("_Z6kernelPf");
  ASSERT_EQ(k.size(), 7u);
  EXPECT_EQ(k.at(0x00), "LDC");
  EXPECT_EQ(k.at(0x10), "F2F.F64.F32");
  EXPECT_EQ(k.at(0x20), "DFMA");
  EXPECT_EQ(k.at(0x30), "DADD");  // the predicate is not the opcode
  EXPECT_EQ(k.at(0x60), "EXIT");
  EXPECT_EQ(l.at("_Z5otherv").at(0x00), "DMUL");
}

TEST(SassListing, AFunctionListedTwiceWithOtherCodeIsLeftOut) {
  const std::string twice = std::string(kListing) + R"SASS(
	code for sm_90
		Function : _Z5otherv
        /*0000*/                   FADD R2, R2, R4 ;
)SASS";
  const SassListing l = parse(twice);
  EXPECT_EQ(l.count("_Z5otherv"), 0u);
  EXPECT_EQ(l.count("_Z6kernelPf"), 1u);
  // The same code twice (one cubin in two fatbins) is kept.
  EXPECT_EQ(parse(std::string(kListing) + kListing).count("_Z5otherv"), 1u);
}

TEST(SassListing, ClassifiesFp64AndConversionsByTheirBaseOpcode) {
  for (const char* op : {"DADD", "DMUL", "DFMA", "DSETP.GT.AND", "DMNMX", "DSET.LT.AND"})
    EXPECT_EQ(classify_sass_opcode(op), SassClass::kFp64) << op;
  for (const char* op : {"F2F.F64.F32", "F2F.F32.F64", "I2F.F64.U32", "F2I.NTZ", "I2FP.F32.S32",
                         "F2IP.U8.F32", "I2I.U16.U32", "FRND.FLOOR"})
    EXPECT_EQ(classify_sass_opcode(op), SassClass::kConversion) << op;
  for (const char* op : {"FFMA", "FADD", "LDG.E.128", "DEPBAR", "EXIT", "BRA", "IMAD"})
    EXPECT_EQ(classify_sass_opcode(op), SassClass::kOther) << op;
}

nlohmann::json profile_kernels() {
  // Two lines of _Z6kernelPf: one with the conversion and the DFMA, one with the predicated DADD,
  // the I2FP and an offset the listing lacks; a kernel the listing does not have.
  return nlohmann::json::array({{{"name", "kernel"},
                                 {"function", "_Z6kernelPf"},
                                 {"totals", {{"smsp__sass_thread_inst_executed", 1000}}},
                                 {"lines",
                                  {{{"file", "a.cu"},
                                    {"line", 1},
                                    {"pc_offsets", {0x10, 0x20}},
                                    {"pc_inst_executed", {2, 3}},
                                    {"pc_thread_inst_executed", {64, 90}},
                                    {"counters", nlohmann::json::object()}},
                                   {{"file", "a.cu"},
                                    {"line", 2},
                                    {"pc_offsets", {0x30, 0x40, 0x500}},
                                    {"pc_inst_executed", {1, 1, 1}},
                                    {"pc_thread_inst_executed", {16, 32, 32}},
                                    {"counters", nlohmann::json::object()}}}}},
                                {{"name", "missing"},
                                 {"function", "_Z7missingv"},
                                 {"totals", nlohmann::json::object()},
                                 {"lines", nlohmann::json::array()}}});
}

TEST(SassListing, AnnotatesEachLineWithItsPcsThreadInstructions) {
  nlohmann::json kernels = profile_kernels();
  const ListingAnnotation a = annotate_with_listing(kernels, parse(kListing));
  EXPECT_EQ(a.kernels, 1u);
  ASSERT_EQ(a.not_listed.size(), 1u);
  EXPECT_EQ(a.not_listed[0], "missing");
  EXPECT_EQ(a.offsets_not_listed, 1u);
  const nlohmann::json& l1 = kernels[0]["lines"][0]["counters"];
  EXPECT_EQ(l1[kListingFp64], 90);
  EXPECT_EQ(l1[kListingConversion], 64);
  const nlohmann::json& l2 = kernels[0]["lines"][1]["counters"];
  EXPECT_EQ(l2[kListingFp64], 16);
  EXPECT_EQ(l2[kListingConversion], 32);
  EXPECT_EQ(kernels[0]["totals"][kListingFp64], 106);
  EXPECT_EQ(kernels[0]["totals"][kListingConversion], 96);
  EXPECT_FALSE(kernels[1]["totals"].contains(kListingFp64));
  // Derived counters have no kernel-level counterpart: the check leaves them out.
  EXPECT_TRUE(std::string(kListingFp64).starts_with(kDerivedCounterPrefix));
  const nlohmann::json part = listing_part(a, "test");
  EXPECT_EQ(part["status"], "ok");
  EXPECT_EQ(part["kernels"], 1);
}

TEST(SassListing, TheKernelLevelCheckSkipsDerivedCounters) {
  KernelSourceProfile k;
  k.name = "kernel";
  k.totals = {{"smsp__sass_inst_executed", 7}, {kListingFp64, 3}};
  LineProfile l;
  l.file = "a.cu";
  l.line = 1;
  l.counters = {{"smsp__sass_inst_executed", 7}, {kListingFp64, 3}};
  k.lines.push_back(l);
  bool ok = false;
  const nlohmann::json rows =
      check_against_kernel_level({k}, {{"kernel", {{"smsp__sass_inst_executed.sum", 7.0}}}}, ok);
  EXPECT_TRUE(ok);
  ASSERT_EQ(rows.size(), 1u);
  EXPECT_EQ(rows[0]["counter"], "smsp__sass_inst_executed");
}

// nvdisasm -g as the CUDA 13 toolkit prints it: a function's code under its section's label, a
// line comment before each run of instructions, an inlined callee's line innermost.
constexpr const char* kNvdisasm = R"SASS(
	.target	sm_90

//--------------------- .text._ZN6raylab44_GLOBAL__N__72866393_11_cuda_bvh_cu_f77b205210kernelEv --------------------------
	.section	.text._ZN6raylab44_GLOBAL__N__72866393_11_cuda_bvh_cu_f77b205210kernelEv,"ax",@progbits
.text._ZN6raylab44_GLOBAL__N__72866393_11_cuda_bvh_cu_f77b205210kernelEv:
        .type           _ZN6raylab44_GLOBAL__N__72866393_11_cuda_bvh_cu_f77b205210kernelEv,@function
_ZN6raylab44_GLOBAL__N__72866393_11_cuda_bvh_cu_f77b205210kernelEv:
	//## File "/tmp/wt/renderers/cuda/cuda_bvh.cu", line 84
        /*0000*/                   LDC R1, c[0x0][0x28] ;
	//## File "/tmp/wt/renderers/core/bvh.h", line 269
        /*0010*/                   DADD R2, R2, R4 ;
        /*0020*/              @!P0 BRA `(.L_x_0) ;
.L_x_0:
        /*0030*/                   STL [R1+0x19c], R0                       (*"SpillRefill"*);
	//## File "/tmp/wt/renderers/cuda/cuda_bvh.cu", line 84
        /*0040*/                   EXIT ;
)SASS";

TEST(SassLines, CountsEachFunctionsInstructionsPerLineAsNvdisasmPlacesThem) {
  std::istringstream in(kNvdisasm);
  const SassLineCounts c = parse_sass_line_info(in);
  // Another build of the same source names the function with another hash.
  const std::string profiled = "_ZN6raylab44_GLOBAL__N__d32385f6_11_cuda_bvh_cu_f77b205210kernelEv";
  ASSERT_EQ(c.size(), 1u);
  EXPECT_EQ(c.begin()->first, canonical_function_name(profiled));
  EXPECT_EQ(line_instructions(c, profiled, "renderers/core/bvh.h", 269), 3u);
  EXPECT_EQ(line_instructions(c, profiled, "renderers/cuda/cuda_bvh.cu", 84), 2u);
  EXPECT_EQ(line_instructions(c, profiled, "renderers/core/bvh.h", 270), 0u);
  // A suffix only at a '/': "h/bvh.h" is not "renderers/core/bvh.h"'s file.
  EXPECT_EQ(line_instructions(c, profiled, "vh.h", 269), 0u);
  EXPECT_EQ(line_instructions(c, "_Z5otherv", "renderers/core/bvh.h", 269), std::nullopt);
}

TEST(SassLines, CanonicalNamesKeepTheirLengthAndLeaveOtherNamesAlone) {
  const std::string a = "_ZN6raylab44_GLOBAL__N__d32385f6_11_cuda_bvh_cu_f77b205210kernelEv";
  const std::string b = "_ZN6raylab44_GLOBAL__N__72866393_11_cuda_bvh_cu_f77b205210kernelEv";
  EXPECT_EQ(canonical_function_name(a), canonical_function_name(b));
  EXPECT_EQ(canonical_function_name(a).size(), a.size());
  EXPECT_EQ(canonical_function_name("_Z6kernelPf"), "_Z6kernelPf");
}

TEST(SassListing, ReadsNvdisasmsListingAsWellAsCuobjdumps) {
  const SassListing l = parse(kNvdisasm);
  ASSERT_EQ(l.size(), 1u);
  const auto& code = l.begin()->second;
  EXPECT_EQ(code.size(), 5u);
  EXPECT_EQ(code.at(0x10), "DADD");
  EXPECT_EQ(code.at(0x20), "BRA");
}

}  // namespace
}  // namespace raylab
