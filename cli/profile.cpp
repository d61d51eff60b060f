// raylab profile: one variant on one scene, with the paper's metrics (CUPTI range profiler,
// kernel replay) per kernel in the form of the paper's Table 1, kernel times from a separate
// traced run, or, for a CPU variant, wall/CPU time, peak memory and hardware counters.
#include <algorithm>
#include <cmath>
#include <cstdio>
#include <cstdlib>
#include <fstream>
#include <functional>
#include <iostream>
#include <limits>
#include <map>
#include <memory>
#include <string>
#include <vector>

#include "cli/command.h"
#include "cli/profile_source.h"
#include "profiling/activity_trace.h"
#include "profiling/calibration.h"
#include "profiling/gpu_devices.h"
#include "profiling/metric_catalog.h"
#include "profiling/metrics_collector.h"
#include "profiling/nvtx.h"
#include "profiling/roofline.h"
#include "renderers/registry.h"
#include "renderers/scene/scene_json.h"

namespace raylab::cli {
namespace {

struct ProfileOptions {
  std::string scene_file;
  std::string variant;
  RenderSettings settings;
  std::string metrics = "paper,roofline";
  std::string cache_control = "none";
  std::string json_file;
  bool list_metrics = false;
  bool calibration = false;  // the calibration kernels instead of a variant's frame
  int timing_runs = 0;  // pairs of runs without and with the Activity API, to show its overhead
};

double median(std::vector<double> v) {
  if (v.empty()) return 0;
  std::sort(v.begin(), v.end());
  size_t n = v.size();
  return n % 2 ? v[n / 2] : (v[n / 2 - 1] + v[n / 2]) / 2;
}

void list_metrics() {
  std::printf("%-34s %-18s %s\n", "metric", "unit", "description");
  for (const CatalogMetric& m : metric_catalog()) {
    std::printf("%-34s %-18s %s\n", m.name.c_str(), m.unit.c_str(), m.description.c_str());
    std::printf("%-34s %-18s = %s\n", "", "", m.formula.c_str());
  }
  std::printf(
      "\n--metrics paper = %s\n--metrics all = the catalog above; raw hardware metric names "
      "(e.g. smsp__inst_executed.sum) are accepted too.\n",
      [] {
        std::string s;
        for (const std::string& n : expand_metric_list("paper")) s += (s.empty() ? "" : ",") + n;
        return s;
      }()
          .c_str());
}

// "2.6201 GB/s", "18.19 %", "1234567": as the paper's table prints them.
std::string format_value(double v, const std::string& unit) {
  char buf[64];
  if (!std::isfinite(v)) return "n/a";
  if (unit == "%") {
    std::snprintf(buf, sizeof buf, "%.2f%%", v);
    return buf;
  }
  const bool per_second = unit.size() > 2 && unit.ends_with("/s");
  const bool bytes = unit.starts_with("bytes") || unit.starts_with("byte");
  if (per_second || bytes) {
    static const char* prefixes[] = {"", "K", "M", "G", "T", "P"};
    int p = 0;
    double x = v;
    while (std::fabs(x) >= 1000 && p < 5) {
      x /= 1000;
      ++p;
    }
    std::string base = bytes ? "B" : unit.substr(0, unit.size() - 2);
    std::snprintf(buf, sizeof buf, "%.4g %s%s%s", x, prefixes[p], base.c_str(),
                  per_second ? "/s" : "");
    return buf;
  }
  if (std::fabs(v) >= 1e4 && std::floor(v) == v) {
    std::snprintf(buf, sizeof buf, "%.0f", v);
    return buf;
  }
  std::snprintf(buf, sizeof buf, "%.4g", v);
  return buf;
}

void print_table(const std::string& title, const std::map<std::string, MetricValue>& values,
                 const std::vector<std::string>& order) {
  std::printf("\n%s\n", title.c_str());
  std::printf("  %-34s %-58s %16s  %s\n", "Metric Name", "Description", "Value", "Unit");
  for (const std::string& name : order) {
    auto it = values.find(name);
    if (it == values.end()) continue;
    const CatalogMetric* m = find_metric(name);
    std::printf("  %-34s %-58s %16s  %s\n", name.c_str(),
                m ? m->description.c_str() : "hardware metric",
                format_value(it->second.value, it->second.unit).c_str(), it->second.unit.c_str());
  }
}

void write_json(const std::string& path, const nlohmann::json& j) {
  std::ofstream out(path);
  if (!out) throw std::runtime_error("cannot write " + path);
  out << j.dump(2) << "\n";
  if (!out) throw std::runtime_error("error writing " + path);
}

nlohmann::json settings_json(const RenderSettings& s) {
  return {{"width", s.width},
          {"height", s.height},
          {"spp", s.spp},
          {"depth", s.max_depth},
          {"seed", s.seed}};
}

void run_cpu(const ProfileOptions& o, const VariantInfo& info, Renderer& renderer,
             nlohmann::json& doc) {
  Image image;
  // The variant's own NVTX ranges (prepare, render) mark the work.
  CpuCounters c = measure_cpu([&] { renderer.render(image); });
  std::printf("%s on %s, %ux%u, %u spp, depth %u (CPU)\n", info.name.c_str(), o.scene_file.c_str(),
              image.width, image.height, o.settings.spp, o.settings.max_depth);
  std::printf("  wall time        %.3f ms\n", c.wall_ms);
  std::printf("  CPU time         %.3f ms (%.2f cores busy)\n", c.cpu_time_ms,
              c.wall_ms > 0 ? c.cpu_time_ms / c.wall_ms : 0.0);
  std::printf("  peak memory      %.1f MiB\n", c.peak_rss_bytes / (1024.0 * 1024.0));
  if (c.hw_available) {
    std::printf("  instructions     %llu\n", static_cast<unsigned long long>(c.instructions));
    std::printf("  cycles           %llu (IPC %.2f)\n", static_cast<unsigned long long>(c.cycles),
                c.cycles ? double(c.instructions) / double(c.cycles) : 0.0);
    std::printf("  branch misses    %llu\n", static_cast<unsigned long long>(c.branch_misses));
  } else {
    std::printf("  hardware counters unavailable: %s\n", c.hw_reason.c_str());
  }
  doc["device"] = "cpu";
  doc["cpu"] = to_json(c);
}

// What a GPU profile runs: one frame of a variant, or the calibration kernels.
struct GpuWork {
  std::string name;  // the variant, or "calibration"
  // "on scenes/a.json, 1280x720, 5 spp, depth 5": asked once the work has run (a frame's size
  // is the scene camera's unless given).
  std::function<std::string()> summary;
  std::function<RenderStats()> run;
  std::vector<std::string> extra_metrics;  // collected besides --metrics (the calibration's)
};

void run_gpu(const ProfileOptions& o, const GpuWork& work, nlohmann::json& doc,
             MetricsResult& result) {
  // "none": just run (warm-up + one frame), e.g. under ncu, which must not meet our CUPTI.
  const bool no_metrics = o.metrics == "none";
  std::vector<std::string> metrics =
      no_metrics ? std::vector<std::string>{} : expand_metric_list(o.metrics);
  if (!no_metrics)
    for (const std::string& m : work.extra_metrics)
      if (std::find(metrics.begin(), metrics.end(), m) == metrics.end()) metrics.push_back(m);
  // Warm-up: module load and first-touch costs stay out of the traced run.
  work.run();
  if (o.timing_runs > 0) {
    // Blocks of runs without and with the Activity API, alternating so that drift in clocks or
    // temperature falls on both. Each traced block enables the trace, renders once untimed
    // (CUPTI's set-up at the first launch after enabling, which an experiment pays once per
    // point, not per frame), then times its runs; records are drained after the block.
    constexpr int kBlock = 5;
    std::vector<double> plain_ms, traced_ms, plain_kernel_ms, traced_kernel_ms;
    std::string reason;
    for (int done = 0; done < o.timing_runs;) {
      const int runs = std::min(kBlock, o.timing_runs - done);
      for (int i = 0; i < runs; ++i) {
        RenderStats plain = work.run();
        plain_ms.push_back(plain.render_ms);
        if (plain.kernel_ms >= 0) plain_kernel_ms.push_back(plain.kernel_ms);
      }
      ActivityTrace trace;
      if (!trace.available()) reason = trace.reason();
      work.run();
      for (int i = 0; i < runs; ++i) {
        RenderStats traced = work.run();
        traced_ms.push_back(traced.render_ms);
        if (traced.kernel_ms >= 0) traced_kernel_ms.push_back(traced.kernel_ms);
      }
      trace.kernels();
      trace.memcpys();
      done += runs;
    }
    const double p = median(plain_ms), t = median(traced_ms);
    doc["timing"] = {{"runs", o.timing_runs},
                     {"wall_ms_without_trace", plain_ms},
                     {"wall_ms_with_trace", traced_ms},
                     {"median_ms_without_trace", p},
                     {"median_ms_with_trace", t},
                     {"trace_overhead_pct", p > 0 ? (t - p) / p * 100 : 0.0},
                     {"median_kernel_ms_without_trace", median(plain_kernel_ms)},
                     {"median_kernel_ms_with_trace", median(traced_kernel_ms)}};
    if (!reason.empty()) doc["timing"]["trace_reason"] = reason;
    std::printf("timed runs: median %.3f ms without the Activity API, %.3f ms with it (%+.2f%%)\n",
                p, t, p > 0 ? (t - p) / p * 100 : 0.0);
  }
  if (no_metrics) {
    RenderStats stats = work.run();
    doc["render_ms"] = stats.render_ms;
    if (stats.kernel_ms >= 0) doc["kernel_ms"] = stats.kernel_ms;
    std::printf("%s %s: ran in %.3f ms (no metrics asked for)\n", work.name.c_str(),
                work.summary().c_str(), stats.render_ms);
    return;
  }
  // Timed run under the Activity API only; the metrics pass below replays kernels, so its
  // durations would mean nothing.
  nlohmann::json timed = nlohmann::json::array();
  std::string trace_reason;
  uint64_t frame_rays = 0;  // the traced run's, for the roofline lines
  // RAYLAB_PROBE_NO_TRACE: the metrics pass follows the warm-up directly, as under ncu, for the
  // L2 probes (scripts/probes/probe-l1-carveout.sh) to see whether the trace before it moves its
  // counts.
  if (std::getenv("RAYLAB_PROBE_NO_TRACE")) {
    trace_reason = "skipped (RAYLAB_PROBE_NO_TRACE)";
  } else {
    ActivityTrace trace;
    RenderStats stats = work.run();
    frame_rays = stats.rays;
    doc["render_ms"] = stats.render_ms;
    if (stats.kernel_ms >= 0) doc["kernel_ms"] = stats.kernel_ms;
    if (trace.available()) {
      for (const KernelRecord& k : trace.kernels())
        timed.push_back({{"name", k.name},
                         {"range", k.range},
                         {"duration_ms", (k.end_ns - k.start_ns) / 1e6},
                         {"shared_memory_config_bytes", k.shared_memory_config_bytes},
                         {"registers_per_thread", k.registers_per_thread}});
      nlohmann::json copies = nlohmann::json::array();
      for (const MemcpyRecord& m : trace.memcpys())
        copies.push_back({{"kind", m.kind},
                          {"bytes", m.bytes},
                          {"range", m.range},
                          {"duration_ms", (m.end_ns - m.start_ns) / 1e6}});
      doc["memcpys"] = copies;
    } else {
      trace_reason = trace.reason();
    }
  }
  doc["kernels_timed"] = timed;
  if (!trace_reason.empty()) doc["trace_reason"] = trace_reason;

  {
    NvtxRange range(nvtx_names::kMetricsPass);
    result =
        collect_gpu_metrics(metrics, [&] { work.run(); }, {parse_cache_control(o.cache_control)});
  }
  doc["metrics"] = to_json(result);
  if (result.status != "ok") {
    if (!o.json_file.empty()) write_json(o.json_file, doc);
    throw std::runtime_error("GPU metrics unavailable: " + result.reason);
  }

  std::printf(
      "%s %s: %zu kernel launches, %d passes (%s replay, cache control %s), metrics pass %.1f "
      "ms\n",
      work.name.c_str(), work.summary().c_str(), result.kernels.size(), result.passes,
      replay_name(result.cache_control), to_string(result.cache_control), result.collection_ms);
  if (!result.reason.empty()) std::printf("note: %s\n", result.reason.c_str());
  // One table per kernel (launches of the same kernel aggregated), then the whole frame.
  std::vector<std::string> kernel_order;
  std::map<std::string, std::vector<KernelMetrics>> by_name;
  for (const KernelMetrics& k : result.kernels) {
    if (!by_name.count(k.name)) kernel_order.push_back(k.name);
    by_name[k.name].push_back(k);
  }
  std::map<std::string, double> timed_ms;
  std::map<std::string, uint32_t> carveout_bytes;
  nlohmann::json roofline = nlohmann::json::array();
  for (const auto& t : timed) {
    timed_ms[t["name"].get<std::string>()] += t["duration_ms"].get<double>();
    carveout_bytes[t["name"].get<std::string>()] = t["shared_memory_config_bytes"].get<uint32_t>();
  }
  for (const std::string& name : kernel_order) {
    const auto& launches = by_name[name];
    std::string title = "kernel " + name + " (" + std::to_string(launches.size()) +
                        (launches.size() == 1 ? " launch" : " launches");
    if (timed_ms.count(name)) {
      char buf[96];
      std::snprintf(buf, sizeof buf, ", %.3f ms in the timed run, %u KiB shared-memory carve-out",
                    timed_ms[name], carveout_bytes[name] / 1024);
      title += buf;
    }
    const std::map<std::string, MetricValue> values = aggregate_metric_values(launches);
    print_table(title + ")", values, metrics);
    if (auto line = roofline_line(name, values, timed_ms[name], frame_rays)) {
      std::printf("  roofline: %s\n", format_roofline(*line).c_str());
      roofline.push_back(to_json(*line));
    }
  }
  if (kernel_order.size() > 1) {
    print_table("all kernels of the frame", result.values, metrics);
    double frame_ms = 0;
    for (const auto& [name, ms] : timed_ms) frame_ms += ms;
    if (auto line = roofline_line("all kernels", result.values, frame_ms, frame_rays)) {
      std::printf("  roofline: %s\n", format_roofline(*line).c_str());
      roofline.push_back(to_json(*line));
    }
  }
  if (!roofline.empty()) doc["roofline"] = roofline;
  if (!trace_reason.empty()) std::printf("\nkernel times unavailable: %s\n", trace_reason.c_str());
}

// --metrics as given: "none", or a list the catalog knows (else a usage error naming the entry).
void check_metric_list(const std::string& metrics) {
  if (metrics == "none") return;
  try {
    expand_metric_list(metrics);
  } catch (const std::invalid_argument& e) {
    throw UsageError(e.what());
  }
}

void run_calibration(const ProfileOptions& o) {
  if (GpuInventory gpus = query_gpus(); gpus.devices.empty())
    throw std::runtime_error("--calibration needs a GPU: " + gpus.reason_none);
  CalibrationWork calibration;
  if (std::string reason = calibration.prepare(); !reason.empty()) throw std::runtime_error(reason);
  nlohmann::json expected = nlohmann::json::array();
  for (const CalibrationExpectation& e : calibration.expectations())
    expected.push_back({{"kernel", e.kernel},
                        {"bytes_read", e.bytes_read},
                        {"l2_read_sectors", e.l2_read_sectors},
                        {"dram_bytes", e.dram_bytes},
                        {"min_l2_read_hit_pct", e.min_l2_read_hit_pct},
                        {"max_l2_read_hit_pct", e.max_l2_read_hit_pct}});
  nlohmann::json doc = {
      {"schema", "raylab-profile"},
      {"schema_version", 1},
      {"variant", "calibration"},
      {"device", "cuda"},
      {"calibration", {{"expected", expected}, {"counters", calibration_counters()}}}};
  const GpuWork work{"calibration", [&] { return calibration.summary(); },
                     [&] { return calibration.run(); }, calibration_counters()};
  MetricsResult result;
  {
    NvtxRange range(nvtx_names::kCalibration);
    run_gpu(o, work, doc, result);
  }
  if (o.metrics == "none") {
    if (!o.json_file.empty()) write_json(o.json_file, doc);
    return;
  }
  const std::vector<CalibrationCheck> checks =
      check_calibration(calibration.expectations(), result);
  nlohmann::json rows = nlohmann::json::array();
  int failed = 0;
  std::printf("\ncalibration: the collector's counters against the kernels' own arithmetic\n");
  for (const CalibrationCheck& c : checks) {
    failed += !c.ok;
    rows.push_back({{"kernel", c.kernel},
                    {"quantity", c.quantity},
                    {"measured", std::isfinite(c.measured) ? nlohmann::json(c.measured) : nullptr},
                    {"low", c.low},
                    {"high", c.high},
                    {"ok", c.ok}});
    std::printf("  %-22s %-20s %14.6g  in [%.6g, %.6g]  %s\n", c.kernel.c_str(), c.quantity.c_str(),
                c.measured, c.low, c.high, c.ok ? "ok" : "FAILED");
  }
  doc["calibration"]["checks"] = rows;
  if (!o.json_file.empty()) write_json(o.json_file, doc);
  if (failed)
    throw std::runtime_error("calibration: " + std::to_string(failed) + " of " +
                             std::to_string(checks.size()) + " checks failed (table above)");
}

void run_profile(const ProfileOptions& o, bool metrics_given) {
  if (o.list_metrics) {
    list_metrics();
    if (!o.json_file.empty()) {
      nlohmann::json catalog = nlohmann::json::array();
      for (const CatalogMetric& m : metric_catalog())
        catalog.push_back({{"name", m.name},
                           {"description", m.description},
                           {"unit", m.unit},
                           {"hw_metrics", m.hw_metrics},
                           {"formula", m.formula},
                           {"is_percentage", m.is_percentage},
                           {"min_value", m.min_value},
                           {"max_value", std::isfinite(m.max_value) ? nlohmann::json(m.max_value)
                                                                    : nlohmann::json("inf")}});
      write_json(o.json_file, {{"catalog", catalog}, {"paper", expand_metric_list("paper")}});
    }
    return;
  }
  if (o.calibration) {
    if (!o.scene_file.empty() || !o.variant.empty())
      throw UsageError("--calibration runs its own kernels: it takes no --scene or --variant");
    check_metric_list(o.metrics);
    run_calibration(o);
    std::fflush(stdout);
    return;
  }
  if (o.scene_file.empty())
    throw UsageError("--scene FILE is required (or --list-metrics, or --calibration)");
  if (o.variant.empty()) throw UsageError("--variant NAME is required (see raylab info)");
  const VariantInfo* info = Registry::instance().find(o.variant);
  if (!info) {
    try {
      Registry::instance().get(o.variant);  // throws naming the known variants
    } catch (const std::exception& e) {
      throw UsageError(e.what());
    }
    throw UsageError("unknown variant " + o.variant);
  }
  const bool cuda = info->device == Device::Cuda;
  if (!cuda && metrics_given)
    throw std::runtime_error("variant " + o.variant +
                             " runs on the CPU: GPU metrics do not apply (run without --metrics "
                             "for its CPU counters)");
  if (cuda) check_metric_list(o.metrics);
  Scene scene;
  try {
    NvtxRange range(nvtx_names::kSceneBuild);
    scene = load_scene_file(o.scene_file);
  } catch (const SceneError& e) {
    throw UsageError(e.what());
  }
  try {
    check_supported(*info, scene, o.settings);
  } catch (const UnsupportedScene& e) {
    throw UsageError(e.what());
  }
  std::unique_ptr<Renderer> renderer = info->create();
  {
    NvtxRange range(point_range_name(o.variant, {{"spp", std::to_string(o.settings.spp)},
                                                 {"depth", std::to_string(o.settings.max_depth)},
                                                 {"seed", std::to_string(o.settings.seed)}}));
    renderer->prepare(scene, o.settings);
    nlohmann::json doc = {{"schema", "raylab-profile"},
                          {"schema_version", 1},
                          {"variant", o.variant},
                          {"scene", o.scene_file},
                          {"settings", settings_json(o.settings)}};
    if (cuda) {
      doc["device"] = "cuda";
      Image image;
      const GpuWork work{o.variant,
                         [&] {
                           return "on " + o.scene_file + ", " + std::to_string(image.width) + "x" +
                                  std::to_string(image.height) + ", " +
                                  std::to_string(o.settings.spp) + " spp, depth " +
                                  std::to_string(o.settings.max_depth);
                         },
                         [&] { return renderer->render(image); },
                         {}};
      MetricsResult result;
      run_gpu(o, work, doc, result);
    } else {
      run_cpu(o, *info, *renderer, doc);
    }
    if (!o.json_file.empty()) write_json(o.json_file, doc);
  }
  std::fflush(stdout);
}

const CommandRegistrar kProfile{
    50, [](CLI::App& app) {
      auto* cmd = app.add_subcommand(
          "profile",
          "Profile one variant on one scene: the paper's GPU metrics per kernel (CUPTI), or CPU "
          "time, memory and hardware counters for a CPU variant");
      auto o = std::make_shared<ProfileOptions>();
      cmd->add_option("--scene", o->scene_file, "Scene file (JSON)");
      cmd->add_option("--variant", o->variant, "Variant name (see raylab info)");
      cmd->add_option("--width", o->settings.width, "Image width (default: the scene camera's)");
      cmd->add_option("--height", o->settings.height, "Image height (default: the scene camera's)");
      cmd->add_option("--spp", o->settings.spp, "Samples per pixel")->capture_default_str();
      cmd->add_option("--depth", o->settings.max_depth, "Maximum rays in a path")
          ->capture_default_str();
      cmd->add_option("--seed", o->settings.seed, "Random seed")->capture_default_str();
      auto* metrics_opt =
          cmd->add_option(
                 "--metrics", o->metrics,
                 "paper | roofline | all | none | comma-separated catalog or hardware metric names "
                 "(the default adds a roofline line per kernel to the paper's table)")
              ->capture_default_str();
      cmd->add_option("--cache-control", o->cache_control,
                      "none: kernel replay, caches as each pass finds them; all: user replay, "
                      "L2 evicted before each pass (reproducible DRAM reads and L2 hit rates)")
          ->check(CLI::IsMember({"none", "all"}))
          ->capture_default_str();
      cmd->add_option("--json", o->json_file, "Also write the results as JSON to FILE");
      cmd->add_flag("--list-metrics", o->list_metrics,
                    "Print the metric catalog and exit (with --json FILE: also as JSON)");
      cmd->add_flag("--calibration", o->calibration,
                    "GPU: profile two kernels of known L2 and DRAM traffic instead of a variant "
                    "and check the collector's counts against it (exit 1 when one is off)");
      cmd->add_option("--timing-runs", o->timing_runs,
                      "GPU: N renders without and N with the Activity API, to show its overhead");
      auto src = std::make_shared<SourceProfileOptions>();
      auto source_flag = std::make_shared<bool>(false), no_sampling = std::make_shared<bool>(false);
      cmd->add_flag(
          "--source", *source_flag,
          "GPU: per source line, the kernels' SASS counters (instructions, threads per "
          "instruction, divergent branches, sectors per request) and PC samples by stall reason");
      cmd->add_option("--kernel", src->kernel,
                      "--source: the kernel to show (a name or its start; default: the heaviest)");
      cmd->add_option("--top", src->top, "--source: how many lines to print")
          ->capture_default_str();
      cmd->add_option("--against", src->against,
                      "--source: a second CUDA variant, profiled too and diffed line by line");
      cmd->add_option("--diff-json", src->diff_json,
                      "--against/--source-diff: write the diff to FILE (default with --json: "
                      "beside it, *.diff.json)");
      cmd->add_option("--sampling-period", src->sampling_period_log2,
                      "--source: PC sampling every 2^N cycles, N in 5..31 (default: CUPTI's "
                      "choice for the device)");
      cmd->add_flag("--no-sampling", *no_sampling, "--source: SASS counters only");
      cmd->add_option("--source-diff", src->diff_files,
                      "Diff two recorded source profiles, A.json B.json (no GPU needed)")
          ->expected(2);
      cmd->callback([o, src, metrics_opt, source_flag, no_sampling] {
        if (!src->diff_files.empty()) {
          run_source_diff(*src);
          return;
        }
        if (*source_flag) {
          if (o->list_metrics || metrics_opt->count() > 0)
            throw UsageError(
                "--source collects its own counters: it takes no --metrics or "
                "--list-metrics");
          src->calibration = o->calibration;
          src->scene_file = o->scene_file;
          src->variant = o->variant;
          src->settings = o->settings;
          src->json_file = o->json_file;
          src->sampling = !*no_sampling;
          run_source_profile(*src);
          return;
        }
        run_profile(*o, metrics_opt->count() > 0);
      });
    }};

}  // namespace
}  // namespace raylab::cli
