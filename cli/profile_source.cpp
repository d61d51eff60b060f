#include "cli/profile_source.h"

#include <unistd.h>

#include <cstdio>
#include <filesystem>
#include <fstream>
#include <memory>
#include <stdexcept>

#include "cli/child_process.h"
#include "cli/command.h"
#include "experiments/environment.h"
#include "experiments/worker_process.h"
#include "profiling/advisor.h"
#include "profiling/gpu_devices.h"
#include "profiling/nvtx.h"
#include "profiling/source_calibration.h"
#include "profiling/source_collector.h"
#include "profiling/source_profile.h"
#include "renderers/registry.h"
#include "renderers/scene/scene_json.h"

namespace raylab::cli {
namespace {

void write_json_file(const std::string& path, const nlohmann::json& j) {
  std::ofstream out(path);
  if (!out) throw std::runtime_error("cannot write " + path);
  out << j.dump(1) << "\n";
  if (!out) throw std::runtime_error("error writing " + path);
}

nlohmann::json read_json_file(const std::string& path) {
  std::ifstream in(path);
  if (!in) throw UsageError("cannot read " + path);
  try {
    return nlohmann::json::parse(in);
  } catch (const nlohmann::json::exception& e) {  // parse_error; out_of_range for 1e999
    throw UsageError(path + ": not valid JSON (" + e.what() + ")");
  }
}

const VariantInfo& cuda_variant(const std::string& name, const char* option) {
  const VariantInfo* info = Registry::instance().find(name);
  if (!info) {
    try {
      Registry::instance().get(name);  // throws naming the known variants
    } catch (const std::exception& e) {
      throw UsageError(e.what());
    }
    throw UsageError("unknown variant " + name);
  }
  if (info->device != Device::Cuda)
    throw UsageError(std::string(option) + " " + name +
                     " runs on the CPU: source-level profiling reads CUDA kernels' instructions "
                     "(pick a cuda-* variant; raylab profile without --source gives a CPU "
                     "variant's counters)");
  return *info;
}

// "render_fixed" or "render_bvh<...>": the kernel to show, as the profile names it.
KernelSourceProfile kernel_of(const nlohmann::json& doc, const std::string& name,
                              const std::string& what) {
  try {
    return kernel_source_profile_from_json(pick_kernel(doc, name));
  } catch (const std::exception& e) {
    throw std::runtime_error(what + ": " + e.what());
  }
}

std::string settings_summary(const RenderSettings& s, const Image& image) {
  return std::to_string(image.width) + "x" + std::to_string(image.height) + ", " +
         std::to_string(s.spp) + " spp, depth " + std::to_string(s.max_depth);
}

void print_profile(const nlohmann::json& doc, const std::string& kernel_name, size_t top) {
  const nlohmann::json& sass = doc["sass"];
  const nlohmann::json& sampling = doc["sampling"];
  const nlohmann::json& costs = doc["costs"];
  std::printf("%s on %s, %s: %zu kernels\n", doc["variant"].get<std::string>().c_str(),
              doc["scene"].get<std::string>().c_str(),
              doc["settings_summary"].get<std::string>().c_str(), doc["kernels"].size());
  if (sass["status"] == "ok")
    std::printf(
        "  SASS counters: %zu instructions, pass %.1f ms (the patched frame %.1fx a %.3f ms "
        "frame)\n",
        sass.value("instructions", size_t(0)), sass.value("pass_ms", 0.0),
        costs.value("sass_pass_x_frame", 0.0), costs.value("frame_ms", 0.0));
  else
    std::printf("  SASS counters unavailable: %s\n", sass.value("reason", "").c_str());
  if (sampling["status"] == "ok")
    std::printf(
        "  PC sampling: %llu samples, %llu dropped, every 2^%u cycles; pass %.1f ms (%.1fx)\n",
        static_cast<unsigned long long>(sampling.value("samples", uint64_t(0))),
        static_cast<unsigned long long>(sampling.value("dropped", uint64_t(0))),
        sampling.value("period_log2", 0u), sampling.value("pass_ms", 0.0),
        costs.value("sampling_pass_x_frame", 0.0));
  else
    std::printf("  PC sampling unavailable: %s\n", sampling.value("reason", "").c_str());
  const nlohmann::json& check = doc["check"];
  if (check["status"] == "ok")
    std::printf("  check: the per-line sums equal the kernel-level counters (%zu of %zu)\n",
                check["rows"].size(), check["rows"].size());
  else if (check["status"] == "failed") {
    for (const nlohmann::json& row : check["rows"])
      if (!row["ok"].get<bool>())
        std::printf("  check FAILED: %s %s: per-line sum %s, kernel level %s\n",
                    row["kernel"].get<std::string>().c_str(),
                    row["counter"].get<std::string>().c_str(), row["per_line_sum"].dump().c_str(),
                    row["kernel_level"].dump().c_str());
  } else
    std::printf("  check %s: %s\n", check.value("status", "").c_str(),
                check.value("reason", "").c_str());
  if (doc["kernels"].empty()) return;
  const KernelSourceProfile k = kernel_of(doc, kernel_name, doc["variant"].get<std::string>());
  std::printf("\nkernel %s: top %zu lines by %s\n", k.name.c_str(), top,
              k.samples ? "PC samples" : "instructions");
  std::fputs(format_top_lines(k, top).c_str(), stdout);
  std::printf("\nkernel %s: findings by estimated gain (raylab advise, docs/advisor.md)\n",
              k.name.c_str());
  const nlohmann::json& launch = pick_kernel(doc, kernel_name).value("launch", nlohmann::json());
  const nlohmann::json& s = doc["settings"];
  const uint64_t pixels = s.contains("width") && s.contains("height")
                              ? s["width"].get<uint64_t>() * s["height"].get<uint64_t>()
                              : 0;
  std::fputs(format_findings(advise_kernel(k, launch, pixels), 5).c_str(), stdout);
}

// One variant's source profile in this process (the cubins were captured at its start).
nlohmann::json profile_variant(const VariantInfo& info, const Scene& scene,
                               const SourceProfileOptions& o, const GpuInventory& gpus) {
  std::unique_ptr<Renderer> renderer = info.create();
  Image image;
  NvtxRange range(point_range_name(info.name, {{"spp", std::to_string(o.settings.spp)},
                                               {"depth", std::to_string(o.settings.max_depth)},
                                               {"seed", std::to_string(o.settings.seed)}}));
  renderer->prepare(scene, o.settings);
  renderer->render(image);  // warm-up: first-touch costs stay out of the passes
  SourceCollectOptions options;
  options.sampling = o.sampling;
  options.sampling_period_log2 = o.sampling_period_log2;
  options.pixels = uint64_t(image.width) * image.height;
  options.scene_features = scene.features();
  nlohmann::json parts =
      collect_source_profile([&] { renderer->render(image); }, options, build_source_root());
  nlohmann::json doc = source_profile_header(
      {info.name, o.scene_file, scene.features(), image.width, image.height, o.settings.spp,
       o.settings.max_depth, o.settings.seed, gpus.devices.empty() ? "" : gpus.devices.front().name,
       build_source_root(), renderer->prepare_stats().kernel});
  doc["settings_summary"] = settings_summary(o.settings, image);
  doc["git_commit"] = build_info().git_commit;
  doc.update(parts);
  return doc;
}

// The size the document will have on disk, recorded in it (a few bytes off at most).
void record_size(nlohmann::json& doc) {
  doc["costs"]["json_bytes"] = doc.dump(1).size() + 1;
  doc["costs"]["json_bytes"] = doc.dump(1).size() + 1;
}

// Throws, after the caller wrote the document, when nothing could be measured or the kernel
// asked for has no line information.
void check_usable(const nlohmann::json& doc, const std::string& kernel_name) {
  if (doc["sass"]["status"] != "ok" && doc["sampling"]["status"] != "ok")
    throw std::runtime_error("source profile of " + doc["variant"].get<std::string>() +
                             " unavailable: " + doc["sass"].value("reason", "") +
                             (doc["sampling"].value("reason", "") != doc["sass"].value("reason", "")
                                  ? "; PC sampling: " + doc["sampling"].value("reason", "")
                                  : ""));
  const KernelSourceProfile k = kernel_of(doc, kernel_name, doc["variant"].get<std::string>());
  if (!k.has_line_info)
    throw std::runtime_error("kernel " + k.name + " of " + doc["variant"].get<std::string>() +
                             " has no line information: build its CUDA code with -lineinfo");
}

std::string sibling(const std::string& json_file, const std::string& suffix) {
  std::filesystem::path p(json_file);
  return (p.parent_path() / (p.stem().string() + suffix)).string();
}

// The other variant's profile, taken by a raylab process of its own: in one process CUPTI's
// SASS metrics API refused a second configuration (cuptiSassMetricsSetConfig:
// CUPTI_ERROR_OUT_OF_MEMORY on an H100, 73a4e0a), and a fresh process starts every pass as
// the first variant's did. Its table is printed by it; its profile is read back from
// `json_file`. Exit 1 (its check failed) still leaves the profile; anything else is an error.
nlohmann::json profile_in_own_process(const std::string& variant, const SourceProfileOptions& o,
                                      const std::string& json_file) {
  std::vector<std::string> words = {current_executable(),
                                    "profile",
                                    "--source",
                                    "--scene",
                                    o.scene_file,
                                    "--variant",
                                    variant,
                                    "--spp",
                                    std::to_string(o.settings.spp),
                                    "--depth",
                                    std::to_string(o.settings.max_depth),
                                    "--seed",
                                    std::to_string(o.settings.seed),
                                    "--top",
                                    std::to_string(o.top),
                                    "--json",
                                    json_file};
  if (o.settings.width) words.insert(words.end(), {"--width", std::to_string(o.settings.width)});
  if (o.settings.height) words.insert(words.end(), {"--height", std::to_string(o.settings.height)});
  if (o.sampling_period_log2)
    words.insert(words.end(), {"--sampling-period", std::to_string(o.sampling_period_log2)});
  if (!o.sampling) words.push_back("--no-sampling");
  std::error_code ec;
  std::filesystem::remove(json_file, ec);
  const int code = run_child(std::move(words)).status();
  if ((code != 0 && code != 1) || !std::filesystem::exists(json_file))
    throw std::runtime_error("the source profile of --against " + variant + " failed (exit " +
                             std::to_string(code) + ", output above)");
  return read_json_file(json_file);
}

}  // namespace

// --source --calibration: the kernel of known divergence, profiled and checked.
void run_source_calibration(const SourceProfileOptions& o) {
  const GpuInventory gpus = query_gpus();
  if (gpus.devices.empty())
    throw std::runtime_error("--source --calibration needs a GPU: " + gpus.reason_none);
  if (std::string e = start_cubin_capture(); !e.empty())
    throw std::runtime_error("source profiling unavailable: " + e);
  auto work = [] {
    if (std::string e = run_source_calibration_kernel(); !e.empty()) throw std::runtime_error(e);
  };
  work();  // warm-up
  SourceCollectOptions options;
  options.sampling = o.sampling;
  options.sampling_period_log2 = o.sampling_period_log2;
  nlohmann::json doc = {{"schema", "raylab-source-profile"},
                        {"schema_version", 1},
                        {"variant", "source-calibration"},
                        {"scene", "(none: a kernel whose warps split in half on one line)"},
                        {"settings", nlohmann::json::object()},
                        {"settings_summary", "264 blocks of 256 threads"},
                        {"gpu", gpus.devices.front().name},
                        {"git_commit", build_info().git_commit},
                        {"source_root", build_source_root()}};
  doc.update(collect_source_profile(work, options, build_source_root()));
  const std::vector<SourceCalibrationCheck> checks = check_source_calibration(doc);
  nlohmann::json rows = nlohmann::json::array();
  int failed = 0;
  for (const SourceCalibrationCheck& c : checks) {
    failed += !c.ok;
    rows.push_back({{"quantity", c.quantity},
                    {"measured", c.measured},
                    {"expected", c.expected},
                    {"ok", c.ok}});
  }
  doc["calibration"] = {{"checks", rows}, {"failed", failed}};
  record_size(doc);
  if (!o.json_file.empty()) write_json_file(o.json_file, doc);
  print_profile(doc, source_calibration_kernel_name(), o.top);
  std::printf("\nsource calibration: the profile against the kernel's code\n");
  for (const SourceCalibrationCheck& c : checks)
    std::printf("  %-52s %12s  expected %-8s %s\n", c.quantity.c_str(), c.measured.c_str(),
                c.expected.c_str(), c.ok ? "ok" : "FAILED");
  std::fflush(stdout);
  if (failed)
    throw std::runtime_error("source calibration: " + std::to_string(failed) + " of " +
                             std::to_string(checks.size()) + " checks failed (table above)");
}

void run_source_profile(const SourceProfileOptions& o) {
  if (o.calibration) {
    if (!o.scene_file.empty() || !o.variant.empty() || !o.against.empty())
      throw UsageError(
          "--source --calibration runs its own kernel: it takes no --scene, "
          "--variant or --against");
    run_source_calibration(o);
    return;
  }
  if (o.scene_file.empty()) throw UsageError("--source needs --scene FILE");
  if (o.variant.empty()) throw UsageError("--source needs --variant NAME (a cuda-* variant)");
  if (o.sampling_period_log2 != 0 && (o.sampling_period_log2 < 5 || o.sampling_period_log2 > 31))
    throw UsageError("--sampling-period takes log2 of the period in cycles, 5 to 31 (got " +
                     std::to_string(o.sampling_period_log2) + ")");
  const VariantInfo& info = cuda_variant(o.variant, "--variant");
  const VariantInfo* other = o.against.empty() ? nullptr : &cuda_variant(o.against, "--against");
  const GpuInventory gpus = query_gpus();
  if (gpus.devices.empty()) throw std::runtime_error("--source needs a GPU: " + gpus.reason_none);
  if (std::string e = start_cubin_capture(); !e.empty())
    throw std::runtime_error("source profiling unavailable: " + e);
  Scene scene;
  try {
    NvtxRange range(nvtx_names::kSceneBuild);
    scene = load_scene_file(o.scene_file);
  } catch (const SceneError& e) {
    throw UsageError(e.what());
  }
  for (const VariantInfo* v : {&info, other}) {
    if (!v) continue;
    try {
      check_supported(*v, scene, o.settings);
    } catch (const UnsupportedScene& e) {
      throw UsageError(e.what());
    }
  }

  nlohmann::json a = profile_variant(info, scene, o, gpus);
  record_size(a);
  if (!o.json_file.empty()) write_json_file(o.json_file, a);
  print_profile(a, o.kernel, o.top);
  check_usable(a, o.kernel);

  bool check_failed = a["check"]["status"] == "failed";
  if (other) {
    std::printf("\n");
    const bool keep_b = !o.json_file.empty();
    const std::string b_file =
        keep_b ? sibling(o.json_file, "." + other->name + ".json")
               : (std::filesystem::temp_directory_path() /
                  ("raylab-source-" + std::to_string(getpid()) + "-" + other->name + ".json"))
                     .string();
    nlohmann::json b = profile_in_own_process(other->name, o, b_file);
    if (!keep_b) std::filesystem::remove(b_file);
    check_usable(b, "");
    check_failed = check_failed || b["check"]["status"] == "failed";
    const KernelSourceProfile ka = kernel_of(a, o.kernel, info.name);
    const KernelSourceProfile kb = kernel_of(b, "", other->name);
    nlohmann::json diff = diff_source_kernels(ka, {info.name, ka.name, o.json_file}, kb,
                                              {other->name, kb.name, keep_b ? b_file : ""});
    std::printf(
        "\n%s (%s) against %s (%s): lines by the difference in instructions, divergence "
        "and samples\n",
        info.name.c_str(), ka.name.c_str(), other->name.c_str(), kb.name.c_str());
    std::fputs(format_diff_lines(diff, o.top).c_str(), stdout);
    const std::string diff_file = !o.diff_json.empty()  ? o.diff_json
                                  : o.json_file.empty() ? ""
                                                        : sibling(o.json_file, ".diff.json");
    if (!diff_file.empty()) write_json_file(diff_file, diff);
  }
  std::fflush(stdout);
  if (check_failed) {
    std::fprintf(stderr,
                 "raylab: error: the per-line sums differ from the kernel-level counters "
                 "(rows marked FAILED above)\n");
    throw ExitCode{1};
  }
}

void run_source_diff(const SourceProfileOptions& o) {
  if (o.diff_files.size() != 2)
    throw UsageError("--source-diff takes two profile files: A.json B.json");
  nlohmann::json docs[2];
  KernelSourceProfile kernels[2];
  for (int i = 0; i < 2; ++i) {
    docs[i] = read_json_file(o.diff_files[i]);
    try {
      check_source_profile_doc(docs[i], o.diff_files[i]);
      kernels[i] = kernel_of(docs[i], i == 0 ? o.kernel : "", o.diff_files[i]);
    } catch (const std::runtime_error& e) {
      throw UsageError(e.what());
    }
  }
  nlohmann::json diff = diff_source_kernels(
      kernels[0], {docs[0].value("variant", ""), kernels[0].name, o.diff_files[0]}, kernels[1],
      {docs[1].value("variant", ""), kernels[1].name, o.diff_files[1]});
  std::printf(
      "%s (%s) against %s (%s): lines by the difference in instructions, divergence and "
      "samples\n",
      docs[0].value("variant", "").c_str(), kernels[0].name.c_str(),
      docs[1].value("variant", "").c_str(), kernels[1].name.c_str());
  std::fputs(format_diff_lines(diff, o.top).c_str(), stdout);
  if (!o.diff_json.empty()) write_json_file(o.diff_json, diff);
  std::fflush(stdout);
}

}  // namespace raylab::cli
