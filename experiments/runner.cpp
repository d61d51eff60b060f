#include "experiments/runner.h"

#include <unistd.h>

#include <chrono>
#include <cmath>
#include <ctime>
#include <filesystem>
#include <map>
#include <memory>
#include <optional>
#include <set>

#include "experiments/environment.h"
#include "experiments/estimate.h"
#include "experiments/gpu_clocks.h"
#include "experiments/references.h"
#include "experiments/stopping_rule.h"
#include "profiling/metrics_collector.h"
#include "profiling/nvtx.h"
#include "renderers/core/image_compare.h"
#include "renderers/core/image_io.h"
#include "renderers/registry.h"
#include "renderers/scene/generator.h"
#include "renderers/scene/scene_json.h"

namespace raylab {

using nlohmann::json;

namespace {

using Clock = std::chrono::steady_clock;

double ms_since(Clock::time_point start) {
  return std::chrono::duration<double, std::milli>(Clock::now() - start).count();
}

std::string utc_now_iso() {
  std::time_t now = std::time(nullptr);
  std::tm tm{};
  gmtime_r(&now, &tm);
  char text[32];
  std::strftime(text, sizeof(text), "%Y-%m-%dT%H:%M:%SZ", &tm);
  return text;
}

// Records keep the error on one line.
std::string one_line(std::string text) {
  for (char& c : text)
    if (c == '\n' || c == '\r') c = ' ';
  return text;
}

// Raised inside a point when a signal asked the run to stop.
struct Interrupted {};

json stats_json(const std::vector<double>& samples) {
  if (samples.empty()) return nullptr;
  SampleStats s = compute_stats(samples);
  return {{"median", s.median}, {"mean", s.mean},     {"min", s.min},
          {"max", s.max},       {"stddev", s.stddev}, {"rel_noise", s.rel_noise}};
}

constexpr double kPsnrCapDb = 200;

json error_json(const ImageError& e) {
  // JSON has no infinity: identical images get 200 dB, above any real difference (float
  // rounding alone gives about 140 dB), so the order of values is kept.
  double psnr = std::isfinite(e.psnr_db) ? std::min(e.psnr_db, kPsnrCapDb) : kPsnrCapDb;
  return {{"rmse", e.rmse},
          {"psnr_db", psnr},
          {"relative_mse", e.relative_mse},
          {"max_abs", e.max_abs},
          {"mean_abs", e.mean_abs},
          {"nan_or_inf", e.nan_or_inf},
          {"differing_fraction", e.differing_fraction}};
}

std::string scene_key(const ExperimentSpec& spec, const Point& p) {
  return "scene=" + spec.scenes.at(p.scene_index).name +
         (p.spheres ? ";spheres=" + std::to_string(*p.spheres) : "");
}

// Holds the scene of the current group of points; points come grouped by scene.
class SceneCache {
 public:
  explicit SceneCache(const ExperimentSpec& spec) : spec_(spec) {}

  // Throws std::runtime_error naming the scene. A scene that failed once fails again at once.
  const Scene& get(const Point& p, bool& changed) {
    std::string key = scene_key(spec_, p);
    changed = key != key_;
    if (changed) {
      key_ = key;
      scene_.reset();
      error_.clear();
      const SceneSpec& s = spec_.scenes.at(p.scene_index);
      try {
        if (s.generated())
          scene_ = std::make_unique<Scene>(generate_paper_scene(*p.spheres, s.scene_seed));
        else
          scene_ = std::make_unique<Scene>(load_scene_file(resolve_scene_path(s.file, spec_.path)));
      } catch (const std::exception& e) {
        error_ = "scene " + s.name + ": " + e.what();
      }
    }
    if (!scene_) throw std::runtime_error(error_);
    return *scene_;
  }

 private:
  const ExperimentSpec& spec_;
  std::string key_;
  std::unique_ptr<Scene> scene_;
  std::string error_;
};

struct PointContext {
  const ExperimentSpec& spec;
  SceneCache& scenes;
  ReferenceCache& references;
  std::string results_dir;
  std::string images_dir;
  std::string gpu_name;
  const volatile std::sig_atomic_t* stop_requested;
  const ProgressEvents& events;
};

bool stop_requested(const PointContext& ctx) {
  return ctx.stop_requested && *ctx.stop_requested;
}

json run_point(const Point& p, PointContext& ctx) {
  NvtxRange range("point " + p.label(ctx.spec));
  json rec = {{"id", p.id},
              {"status", "ok"},
              {"error", nullptr},
              {"params", p.params(ctx.spec)},
              {"device", nullptr},
              {"gpu", nullptr},
              {"scene_features", nullptr},
              {"prepare_ms", nullptr},
              {"timing", nullptr},
              {"rays", nullptr},
              {"rays_per_second", nullptr},
              {"metrics", ctx.spec.metrics.empty()
                              ? json{{"status", "not requested"}}
                              : json{{"status", "unavailable"},
                                     {"reason", "the point failed before its metrics pass"}}},
              {"error_vs_same_seed", nullptr},
              {"error_vs_converged", nullptr},
              {"image", nullptr}};
  const StoppingRule& rule = ctx.spec.repetitions;
  std::vector<double> wall_ms, kernel_ms;
  int warmups_done = 0;
  std::string stop_reason;
  bool cuda = false;
  uint64_t rays = 0;

  auto fill_timing = [&] {
    if (warmups_done == 0 && wall_ms.empty()) return;
    json timing = {{"warmup_runs", warmups_done},
                   {"runs", wall_ms.size()},
                   {"wall_ms", wall_ms},
                   {"wall_ms_stats", stats_json(wall_ms)},
                   {"stop_reason", stop_reason}};
    // Only where there are kernel times: readers take an empty list as a broken record.
    if (!kernel_ms.empty()) {
      timing["kernel_ms"] = kernel_ms;
      timing["kernel_ms_stats"] = stats_json(kernel_ms);
    }
    rec["timing"] = timing;
    if (wall_ms.empty()) return;
    rec["rays"] = rays;
    bool use_kernel = cuda && kernel_ms.size() == wall_ms.size();
    double median_ms = compute_stats(use_kernel ? kernel_ms : wall_ms).median;
    rec["rays_per_second"] = median_ms > 0 ? double(rays) / (median_ms / 1000) : 0.0;
  };

  try {
    const VariantInfo& info = Registry::instance().get(p.variant);
    cuda = info.device == Device::Cuda;
    rec["device"] = cuda ? "cuda" : "cpu";
    if (cuda && !ctx.gpu_name.empty()) rec["gpu"] = ctx.gpu_name;
    bool scene_changed = false;
    const Scene& scene = ctx.scenes.get(p, scene_changed);
    if (scene_changed) ctx.references.forget_in_memory();
    rec["scene_features"] = describe_features(scene.features());
    check_supported(info, scene, p.settings);

    std::unique_ptr<Renderer> renderer = info.create();
    auto prepare_start = Clock::now();
    renderer->prepare(scene, p.settings);
    rec["prepare_ms"] = ms_since(prepare_start);
    const PrepareStats prepared = renderer->prepare_stats();
    if (!prepared.accel.empty())
      rec["accel"] = {{"builder", prepared.accel},
                      {"build_ms", prepared.accel_build_ms},
                      {"nodes", prepared.accel_nodes},
                      {"bytes", prepared.accel_bytes}};
    if (!prepared.kernel.empty()) rec["kernel"] = prepared.kernel;

    Image image;
    auto point_start = Clock::now();
    auto elapsed_s = [&] { return ms_since(point_start) / 1000; };
    auto render_once = [&](bool measured) {
      if (stop_requested(ctx)) throw Interrupted{};
      auto start = Clock::now();
      RenderStats stats = renderer->render(image);
      double wall = ms_since(start);
      rays = stats.rays;
      if (!measured) return wall;
      wall_ms.push_back(wall);
      if (stats.kernel_ms >= 0) kernel_ms.push_back(stats.kernel_ms);
      return wall;
    };

    double last_run_s = 0;
    for (int i = 0; i < rule.warmup_runs; ++i) {
      last_run_s = render_once(false) / 1000;
      ++warmups_done;
      if (i + 1 < rule.warmup_runs && elapsed_s() + last_run_s > rule.max_time_s) break;
    }
    while (true) {
      // Noise is judged on the kernel time where the variant reports one.
      const std::vector<double>& judged =
          cuda && !kernel_ms.empty() && kernel_ms.size() == wall_ms.size() ? kernel_ms : wall_ms;
      double next_s = wall_ms.empty() ? last_run_s : compute_stats(wall_ms).mean / 1000;
      StopDecision decision = should_stop(rule, judged, elapsed_s(), next_s);
      if (decision.stop) {
        stop_reason = decision.reason;
        if (decision.timed_out) throw std::runtime_error(decision.reason);
        break;
      }
      render_once(true);
    }
    fill_timing();

    if (!ctx.spec.metrics.empty()) {
      Image scratch;
      auto work = [&] { renderer->render(scratch); };
      try {
        if (cuda) {
          rec["metrics"] = to_json(collect_gpu_metrics(ctx.spec.metrics, work));
        } else {
          rec["metrics"] = {{"status", "unavailable"},
                            {"reason", "CPU variant: the GPU metrics do not apply"},
                            {"cpu", to_json(measure_cpu(work))}};
        }
      } catch (const std::exception& e) {
        rec["metrics"] = {{"status", "unavailable"}, {"reason", one_line(e.what())}};
      }
    }

    std::vector<std::string> reference_errors;
    auto measure_error = [&](const char* field, const ReferenceImage& ref) {
      if (ref.rendered_now && ctx.events.note)
        ctx.events.note("rendered a reference in " + std::to_string(int(ref.render_ms)) + " ms");
      if (!ref.image) {
        reference_errors.push_back(ref.error);
        return;
      }
      try {
        rec[field] = error_json(compare_images(image, *ref.image));
      } catch (const std::exception& e) {  // e.g. the variant drew another size
        reference_errors.push_back(std::string(field) + ": " + e.what());
      }
    };
    std::string key = scene_key(ctx.spec, p);
    if (ctx.spec.references.same_seed) {
      if (stop_requested(ctx)) throw Interrupted{};
      measure_error("error_vs_same_seed", ctx.references.same_seed(key, scene, p.settings));
    }
    if (ctx.spec.references.converged) {
      if (stop_requested(ctx)) throw Interrupted{};
      measure_error("error_vs_converged", ctx.references.converged(key, scene, p.settings));
    }
    if (!reference_errors.empty()) {
      std::string joined;
      for (const auto& e : reference_errors) joined += (joined.empty() ? "" : "; ") + e;
      rec["reference_error"] = one_line(joined);
    }

    if (ctx.spec.images.keep) {
      namespace fs = std::filesystem;
      fs::create_directories(ctx.images_dir);
      fs::path file =
          fs::path(ctx.images_dir) / (file_name_from_id(p.id) + "." + ctx.spec.images.format);
      write_image(image, file.string());
      rec["image"] = fs::relative(file, ctx.results_dir).string();
    }
  } catch (const Interrupted&) {
    throw;
  } catch (const std::exception& e) {
    rec["status"] = "failed";
    rec["error"] = one_line(e.what());
    fill_timing();
  } catch (...) {
    rec["status"] = "failed";
    rec["error"] = "unknown error (not a std::exception)";
    fill_timing();
  }
  return rec;
}

std::optional<GpuClocks> clocks_from_json(const json& j) {
  if (!j.is_object()) return std::nullopt;
  return GpuClocks{j.value("sm_mhz", 0), j.value("memory_mhz", 0)};
}

std::string strip_json_extension(const std::string& path) {
  std::filesystem::path p(path);
  if (p.extension() == ".json") p.replace_extension();
  return p.string();
}

}  // namespace

std::string references_folder_for(const std::string& results_path) {
  return strip_json_extension(results_path) + ".refs";
}
std::string images_folder_for(const std::string& results_path) {
  return strip_json_extension(results_path) + ".images";
}

size_t Plan::remaining() const {
  size_t n = 0;
  for (bool d : done) n += d ? 0 : 1;
  return n;
}

double Plan::remaining_estimate_s() const {
  double total = 0;
  for (size_t i = 0; i < points.size(); ++i)
    if (!done[i]) total += estimate_s[i];
  return total;
}

Plan make_plan(const ExperimentSpec& spec, const RunOptions& options) {
  Plan plan;
  for (Point& p : expand_sweep(spec)) {
    bool wanted = options.only_patterns.empty();
    for (const std::string& pattern : options.only_patterns)
      wanted = wanted || id_matches_pattern(p.id, pattern);
    if (wanted) plan.points.push_back(std::move(p));
  }
  plan.done.assign(plan.points.size(), false);
  plan.estimate_s = estimate_plan_seconds(spec, plan.points);

  std::set<std::string> unknown;
  for (const Point& p : plan.points)
    if (!Registry::instance().find(p.variant)) unknown.insert(p.variant);
  for (const std::string& v : unknown)
    plan.warnings.push_back("variant '" + v +
                            "' is not in this build: its points will be recorded as failed");
  std::set<std::string> reference_variants;
  if (spec.references.same_seed) reference_variants.insert(spec.references.variant);
  if (spec.references.converged)
    reference_variants.insert(spec.references.converged_variant.empty()
                                  ? spec.references.variant
                                  : spec.references.converged_variant);
  for (const std::string& v : reference_variants)
    if (!Registry::instance().find(v))
      plan.warnings.push_back("reference variant '" + v +
                              "' is not in this build: its error will not be measured");

  if (options.resume && !options.results_path.empty() && results_exist(options.results_path)) {
    ResultsFile previous = read_results(options.results_path);
    plan.previous_header = previous.header;
    if (previous.skipped_lines)
      plan.warnings.push_back("skipped " + std::to_string(previous.skipped_lines) +
                              " unreadable line(s) of the results (cut short by a kill)");
    std::string old_sha =
        previous.header.value(json::json_pointer("/experiment/spec_sha256"), std::string());
    if (!old_sha.empty() && old_sha != spec.sha256)
      plan.warnings.push_back(
          "the spec changed since these results were started; points are "
          "matched by id");
    std::set<std::string> planned;
    for (const Point& p : plan.points) planned.insert(p.id);
    std::set<std::string> done_ids;
    for (json& r : previous.records) {
      std::string id = r.value("id", "");
      if (options.retry_failed && r.value("status", "") == "failed" && planned.count(id)) continue;
      done_ids.insert(id);
      plan.carried.push_back(std::move(r));
    }
    for (size_t i = 0; i < plan.points.size(); ++i)
      plan.done[i] = done_ids.count(plan.points[i].id);
  }
  return plan;
}

json make_results_header(const ExperimentSpec& spec) {
  json gpus = gpu_info_json();
  return {{"schema", "raylab-results"},
          {"schema_version", kResultsSchemaVersion},
          {"experiment",
           {{"name", spec.name},
            {"description", spec.description},
            {"spec_path", spec.path},
            {"spec_sha256", spec.sha256},
            {"spec", spec.document}}},
          {"environment",
           {{"date", utc_now_iso()},
            {"build", build_info_json()},
            {"host", host_info_json()},
            {"gpus", gpus},
            {"clocks", clocks_json(read_gpu_clocks(), std::nullopt)}}}};
}

RunSummary run_experiment(const ExperimentSpec& spec, const Plan& plan, const RunOptions& options,
                          const ProgressEvents& events) {
  auto run_start = Clock::now();
  json header;
  if (!plan.previous_header.is_null()) {
    header = plan.previous_header;
    json resumed = {{"date", utc_now_iso()},
                    {"git_commit", build_info().git_commit},
                    {"hostname", host_info_json().value("hostname", "")}};
    header["environment"]["resumed"].push_back(resumed);
  } else {
    header = make_results_header(spec);
  }
  std::string gpu_name;
  const json& devices = header["environment"]["gpus"]["devices"];
  if (devices.is_array() && !devices.empty()) gpu_name = devices[0].value("name", "");

  ResultsWriter writer(options.results_path, header, plan.carried);
  ReferenceCache references(references_folder_for(options.results_path), spec.references);
  SceneCache scenes(spec);
  std::string results_dir = std::filesystem::path(options.results_path).parent_path().string();
  if (results_dir.empty()) results_dir = ".";
  PointContext ctx{spec,
                   scenes,
                   references,
                   results_dir,
                   images_folder_for(options.results_path),
                   gpu_name,
                   options.stop_requested,
                   events};

  RunSummary summary;
  Progress progress;
  progress.total = plan.points.size();
  for (bool d : plan.done) progress.done += d ? 1 : 0;
  summary.skipped = progress.done;
  double estimate_done = 0, actual_done = 0;  // this session, for scaling the estimates
  double estimate_left = plan.remaining_estimate_s();
  auto eta = [&] {
    double scale = estimate_done > 0 ? std::clamp(actual_done / estimate_done, 1e-3, 1e3) : 1.0;
    return std::max(0.0, estimate_left * scale);
  };

  for (size_t i = 0; i < plan.points.size(); ++i) {
    if (plan.done[i]) continue;
    if (options.stop_requested && *options.stop_requested) {
      summary.interrupted = true;
      break;
    }
    const Point& p = plan.points[i];
    progress.point = &p;
    progress.label = p.label(spec);
    progress.elapsed_s = ms_since(run_start) / 1000;
    progress.eta_s = eta();
    if (events.point_started) events.point_started(progress);
    auto point_start = Clock::now();
    json record;
    try {
      record = run_point(p, ctx);
    } catch (const Interrupted&) {
      summary.interrupted = true;
      break;
    }
    writer.append(record);
    ++summary.ran;
    if (record["status"] == "failed") ++summary.failed;
    estimate_done += plan.estimate_s[i];
    estimate_left -= plan.estimate_s[i];
    actual_done += ms_since(point_start) / 1000;
    ++progress.done;
    progress.elapsed_s = ms_since(run_start) / 1000;
    progress.eta_s = eta();
    if (events.point_finished) events.point_finished(progress, record);
  }

  json clocks =
      clocks_json(clocks_from_json(header["environment"]["clocks"]["start"]), read_gpu_clocks());
  writer.finish({{"clocks", clocks}}, !summary.interrupted && progress.done == progress.total);
  summary.elapsed_s = ms_since(run_start) / 1000;
  return summary;
}

}  // namespace raylab
