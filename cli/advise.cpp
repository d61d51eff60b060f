// raylab advise: ranked findings from a source profile (profiling/advisor.h, docs/advisor.md).
//   raylab advise --scene FILE --variant V [...]       profiles V (raylab profile --source), then
//   advises raylab advise PROFILE.json                         advises on a recorded profile (no
//   GPU) raylab advise PROFILE.json --fixed-by AFTER.json [--times RESULTS.json]
//                                                      which findings AFTER's variant fixed, the
//                                                      estimate beside the measured gain
#include <cstdio>
#include <filesystem>
#include <fstream>
#include <iterator>
#include <memory>
#include <sstream>
#include <stdexcept>
#include <vector>

#include "cli/command.h"
#include "cli/profile_source.h"
#include "experiments/worker_process.h"
#include "profiling/advisor.h"
#include "profiling/sass_lines.h"
#include "profiling/sass_listing.h"
#include "profiling/source_profile.h"

namespace raylab::cli {
namespace {

struct AdviseOptions {
  std::string profile_file;  // positional: a recorded profile
  SourceProfileOptions source;
  std::string json_file;
  std::string fixed_by;
  std::string times_file;
  std::string times_after_file;         // the after variant's times from a run of its own (a knob)
  std::vector<std::string> sass_files;  // cuobjdump -sass or nvdisasm -g listings, or binaries
  std::string annotated_file;           // the profile with the listing's counters, written back
  size_t top = 10;
};

nlohmann::json read_json(const std::string& path) {
  std::ifstream in(path);
  if (!in) throw UsageError("cannot read " + path);
  try {
    return nlohmann::json::parse(in);
  } catch (const nlohmann::json::exception& e) {
    throw UsageError(path + ": not valid JSON (" + e.what() + ")");
  }
}

void write_json(const std::string& path, const nlohmann::json& j) {
  std::ofstream out(path);
  if (!out) throw std::runtime_error("cannot write " + path);
  out << j.dump(1) << "\n";
  if (!out) throw std::runtime_error("error writing " + path);
}

// The profile's kernels as the advisor sees them; bad input is a usage error naming the file.
std::vector<KernelAdvice> advise_file(const nlohmann::json& doc, const std::string& file,
                                      const SassLineCounts* line_info) {
  try {
    return advise_profile(doc, file, line_info);
  } catch (const std::runtime_error& e) {
    throw UsageError(e.what());
  }
}

const nlohmann::json& kernel_json(const nlohmann::json& doc, const std::string& name,
                                  const std::string& file) {
  try {
    const nlohmann::json& k = pick_kernel(doc, name);
    if (!k.value("has_line_info", false))
      throw std::runtime_error("kernel " + k.value("name", "?") +
                               " has no line information: build its CUDA code with -lineinfo");
    return k;
  } catch (const std::exception& e) {
    throw UsageError(file + ": " + e.what());
  }
}

// The median kernel time of `variant`'s record in a results file; nullopt when it has none.
std::optional<double> kernel_ms(const nlohmann::json& results, const std::string& variant,
                                const std::string& file) {
  if (!results.is_object() || !results.contains("records") || !results["records"].is_array())
    throw UsageError(file + ": not a raylab results file (no 'records')");
  for (const nlohmann::json& r : results["records"]) {
    if (r.value("status", "") != "ok") continue;
    if (!r.contains("params") || r["params"].value("variant", "") != variant) continue;
    const nlohmann::json& t = r.value("timing", nlohmann::json::object());
    if (t.contains("kernel_ms_stats")) return t["kernel_ms_stats"].value("median", 0.0);
  }
  return std::nullopt;
}

// What --sass gives: each instruction's opcode (the fp64 counters) and, from an nvdisasm -g
// listing, each function's instructions per line (the unneeded-features cause).
struct SassInput {
  SassListing listing;
  SassLineCounts line_info;
  std::vector<std::string> notes;  // what could not be read, said once
};

// One --sass file: a text listing as cuobjdump -sass or nvdisasm -g prints it, or a binary,
// object or cubin, disassembled once (disassemble_sass: nvdisasm -g for the opcodes and the
// lines where it is installed, else cuobjdump -sass for the opcodes).
void read_sass(const std::string& file, SassInput& into) {
  std::ifstream in(file, std::ios::binary);
  if (!in) throw UsageError("--sass: cannot read " + file);
  std::string head(4096, '\0');
  in.read(head.data(), head.size());
  head.resize(static_cast<size_t>(in.gcount()));
  const bool text =
      head.find('\0') == std::string::npos &&
      (head.find("Function :") != std::string::npos ||
       head.find("code for sm_") != std::string::npos || head.find(".text.") != std::string::npos);
  SassListing functions;
  SassLineCounts counts;
  if (text) {
    in.clear();
    in.seekg(0);
    const std::string listing(std::istreambuf_iterator<char>(in), {});
    std::istringstream opcodes(listing), lines(listing);
    functions = parse_cuobjdump_sass(opcodes);
    counts = parse_sass_line_info(lines);
  } else {
    std::string no_lines;
    if (std::string e = disassemble_sass(file, functions, counts, &no_lines); !e.empty())
      throw std::runtime_error("--sass: " + e);
    if (!no_lines.empty())
      into.notes.push_back("--sass " + file + ": no line information (" + no_lines + ")");
  }
  if (functions.empty()) throw UsageError("--sass: " + file + " lists no function's SASS");
  into.listing.merge(functions);
  for (auto& [function, per_line] : counts)
    if (!per_line.empty()) into.line_info.emplace(function, std::move(per_line));
}

// Adds the listing's fp64 and conversion counters to a profile's kernels, and says so.
void annotate(nlohmann::json& doc, const SassListing& listing, const std::string& source,
              const std::string& file) {
  const ListingAnnotation a = annotate_with_listing(doc["kernels"], listing);
  doc["sass_listing"] = listing_part(a, source);
  std::printf("%s: fp64 and conversion counters of %zu kernel(s) from the SASS of %s%s\n",
              file.c_str(), a.kernels, source.c_str(),
              a.not_listed.empty() ? "" : " (some kernels are not in it)");
}

std::string advice_of(const std::string& cause) {
  for (const AdvisorCause& c : advisor_catalogue())
    if (cause == c.id) return c.advice;
  return "";
}

void print_advice(const nlohmann::json& doc, const std::vector<KernelAdvice>& advice,
                  const std::string& kernel, size_t top) {
  std::printf("%s on %s, %s: findings, ranked by estimated kernel-time gain\n",
              doc.value("variant", "?").c_str(), doc.value("scene", "?").c_str(),
              doc.value("settings_summary", "?").c_str());
  for (const KernelAdvice& k : advice) {
    if (!kernel.empty() && !k.name.starts_with(kernel)) continue;
    std::printf("\nkernel %s (%llu samples)\n", k.name.c_str(),
                static_cast<unsigned long long>(k.samples));
    std::fputs(format_findings(k, top).c_str(), stdout);
    if (!k.findings.empty()) std::printf("  1: %s\n", advice_of(k.findings.front().cause).c_str());
  }
}

void run_advise(const AdviseOptions& o) {
  std::string profile_file = o.profile_file;
  if (profile_file.empty()) {
    if (o.source.scene_file.empty() || o.source.variant.empty())
      throw UsageError(
          "advise takes a recorded profile (PROFILE.json) or --scene FILE --variant NAME to "
          "profile one");
    // Profile first, into the file the advice will name (beside --json, or a temporary one).
    SourceProfileOptions s = o.source;
    s.json_file =
        o.json_file.empty()
            ? (std::filesystem::temp_directory_path() / "raylab-advise-profile.json").string()
            : (std::filesystem::path(o.json_file).parent_path() /
               (std::filesystem::path(o.json_file).stem().string() + ".profile.json"))
                  .string();
    s.top = 5;
    run_source_profile(s);
    profile_file = s.json_file;
    std::printf("\n");
  } else if (!o.source.scene_file.empty() || !o.source.variant.empty()) {
    throw UsageError(
        "advise PROFILE.json reads a recorded profile: it takes no --scene or --variant");
  }
  nlohmann::json doc = read_json(profile_file);
  SassInput sass;
  std::string sass_source;
  for (const std::string& f : o.sass_files) {
    read_sass(f, sass);
    sass_source += (sass_source.empty() ? "" : ", ") + f;
  }
  if (o.sass_files.empty() && !o.source.variant.empty()) {
    // Profiled just now by this binary: its own SASS gives the lines, where nvdisasm is found.
    std::string text;
    if (run_nvdisasm_line_info(current_executable(), text).empty()) {
      std::istringstream lines(text);
      sass.line_info = parse_sass_line_info(lines);
    }
  }
  for (const std::string& note : sass.notes) std::printf("%s\n", note.c_str());
  if (!sass.listing.empty()) annotate(doc, sass.listing, sass_source, profile_file);
  if (!o.annotated_file.empty()) write_json(o.annotated_file, doc);
  const SassLineCounts* line_info = sass.line_info.empty() ? nullptr : &sass.line_info;
  const std::vector<KernelAdvice> advice = advise_file(doc, profile_file, line_info);
  kernel_json(doc, o.source.kernel, profile_file);  // the kernel asked for exists, with lines
  nlohmann::json out = advice_json(doc, advice, o.top, profile_file);
  print_advice(doc, advice, o.source.kernel, o.top);

  if (!o.fixed_by.empty()) {
    nlohmann::json after_doc = read_json(o.fixed_by);
    if (!sass.listing.empty()) annotate(after_doc, sass.listing, sass_source, o.fixed_by);
    const std::vector<KernelAdvice> after = advise_file(after_doc, o.fixed_by, line_info);
    const KernelSourceProfile kb =
        kernel_source_profile_from_json(kernel_json(doc, o.source.kernel, profile_file));
    const KernelSourceProfile ka =
        kernel_source_profile_from_json(kernel_json(after_doc, "", o.fixed_by));
    auto find = [](const std::vector<KernelAdvice>& v, const std::string& name) {
      for (const KernelAdvice& k : v)
        if (k.name == name) return k;
      return v.front();
    };
    PairCheck p = check_pair(find(advice, kb.name), kb, find(after, ka.name), ka);
    p.before_variant = doc.value("variant", "");
    p.after_variant = after_doc.value("variant", "");
    if (!o.times_file.empty()) {
      const nlohmann::json results = read_json(o.times_file);
      const std::string& after_file =
          o.times_after_file.empty() ? o.times_file : o.times_after_file;
      const nlohmann::json after_results =
          o.times_after_file.empty() ? results : read_json(after_file);
      p.before_ms = kernel_ms(results, p.before_variant, o.times_file);
      if (!p.before_ms)
        throw UsageError(o.times_file + ": no ok record with a kernel time for " +
                         p.before_variant);
      p.after_ms = kernel_ms(after_results, p.after_variant, after_file);
      if (!p.after_ms)
        throw UsageError(after_file + ": no ok record with a kernel time for " + p.after_variant);
      p.measured_gain = 1 - *p.after_ms / *p.before_ms;
    }
    std::printf("\n%s", format_pair(p).c_str());
    out["pair"] = to_json(p);
  }
  if (!o.json_file.empty()) write_json(o.json_file, out);
  std::fflush(stdout);
}

const CommandRegistrar kAdvise{
    55, [](CLI::App& app) {
      auto* cmd = app.add_subcommand(
          "advise",
          "Findings from a source profile, ranked by estimated kernel-time gain: the cause from "
          "a catalogue (fp64 leftovers, repeated global read-modify-writes, local memory, "
          "uncoalesced access, divergence, bank conflicts, load latency, occupancy, code for "
          "features the scene does not use), its lines, "
          "the evidence, the estimate and its model, and what to change (docs/advisor.md)");
      auto o = std::make_shared<AdviseOptions>();
      cmd->add_option("profile", o->profile_file,
                      "A recorded source profile (raylab profile --source --json FILE)");
      cmd->add_option("--scene", o->source.scene_file, "Scene file: profile --variant on it first");
      cmd->add_option("--variant", o->source.variant, "A cuda-* variant to profile");
      cmd->add_option("--width", o->source.settings.width, "Image width (default: the camera's)");
      cmd->add_option("--height", o->source.settings.height,
                      "Image height (default: the camera's)");
      cmd->add_option("--spp", o->source.settings.spp, "Samples per pixel")->capture_default_str();
      cmd->add_option("--depth", o->source.settings.max_depth, "Maximum rays in a path")
          ->capture_default_str();
      cmd->add_option("--seed", o->source.settings.seed, "Random seed")->capture_default_str();
      cmd->add_option("--sampling-period", o->source.sampling_period_log2,
                      "PC sampling every 2^N cycles, N in 5..31");
      cmd->add_option("--kernel", o->source.kernel, "Only this kernel (a name or its start)");
      cmd->add_option("--top", o->top, "Findings a kernel")->capture_default_str();
      cmd->add_option("--json", o->json_file, "Write the advice as JSON to FILE");
      cmd->add_option("--fixed-by", o->fixed_by,
                      "The profile of a variant that fixes some findings: which it fixed, and "
                      "the estimate beside the measured gain");
      cmd->add_option("--sass", o->sass_files,
                      "The kernels' SASS, repeatable: a cuobjdump -sass or nvdisasm -g listing, "
                      "or the raylab binary or a cubin to list with cuobjdump and nvdisasm. It "
                      "gives fp64 and conversion counters per line where the chip's SASS metrics "
                      "have none (GH100), and, with line information, what the kernel compiled "
                      "for the scene's features has on each line (unneeded-features)");
      cmd->add_option("--annotated-profile", o->annotated_file,
                      "--sass: also write the profile with the listing's counters to FILE");
      cmd->add_option("--times", o->times_file,
                      "--fixed-by: a results file (raylab run) with both variants' kernel times");
      cmd->add_option("--times-after", o->times_after_file,
                      "--times: the after variant's kernel time from this results file instead "
                      "(the same variant run with a knob, e.g. RAYLAB_BVH_MIN_BLOCKS=6)");
      cmd->callback([o] {
        if (!o->times_file.empty() && o->fixed_by.empty())
          throw UsageError("--times needs --fixed-by AFTER.json");
        if (!o->times_after_file.empty() && o->times_file.empty())
          throw UsageError("--times-after needs --times BEFORE.json");
        run_advise(*o);
      });
    }};

}  // namespace
}  // namespace raylab::cli
