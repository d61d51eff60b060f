#include "experiments/point_runner.h"

#include <chrono>
#include <cmath>
#include <cstdlib>
#include <filesystem>
#include <fstream>
#include <memory>
#include <thread>

#include "experiments/references.h"
#include "experiments/runner.h"
#include "experiments/stopping_rule.h"
#include "profiling/metrics_collector.h"
#include "profiling/nvtx.h"
#include "profiling/source_collector.h"
#include "renderers/core/image_compare.h"
#include "renderers/core/image_io.h"
#include "renderers/core/stopwatch.h"
#include "renderers/registry.h"
#include "renderers/scene/generator.h"
#include "renderers/scene/scene_json.h"

namespace raylab {

using nlohmann::json;

namespace {

using Clock = std::chrono::steady_clock;

// Records keep the error on one line.
std::string one_line(std::string text) {
  for (char& c : text)
    if (c == '\n' || c == '\r') c = ' ';
  return text;
}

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

// Holds the scene of the current group of points; points come grouped by scene.
class SceneCache {
 public:
  explicit SceneCache(const ExperimentSpec& spec) : spec_(spec) {}

  // Throws std::runtime_error naming the scene. A scene that failed once fails again at once.
  // build_ms: the generation or load time when this point built the scene, else negative.
  const Scene& get(const Point& p, bool& changed, double& build_ms) {
    std::string key = scene_key(spec_, p);
    changed = key != key_;
    build_ms = -1;
    if (changed) {
      key_ = key;
      scene_.reset();
      error_.clear();
      const SceneSpec& s = spec_.scenes.at(p.scene_index);
      const auto start = Clock::now();
      try {
        if (s.generated())
          scene_ = std::make_unique<Scene>(generate_paper_scene(*p.spheres, s.scene_seed));
        else
          scene_ = std::make_unique<Scene>(load_scene_file(resolve_scene_path(s.file, spec_.path)));
      } catch (const std::exception& e) {
        error_ = "scene " + s.name + ": " + e.what();
      }
      build_ms = ms_since(start);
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
  std::string source_dir;
  std::string gpu_name;
  const volatile std::sig_atomic_t* stop_requested;
  const std::function<void(const std::string&)>& note;
};

bool stop_requested(const PointContext& ctx) {
  return ctx.stop_requested && *ctx.stop_requested;
}

// The point's source-level profile, written beside the results; its path (or why there is
// none) goes into the record. A failure here fails neither the point nor the sweep.
void record_source_profile(const Point& p, const PointContext& ctx, bool cuda, Renderer& renderer,
                           json& rec) {
  if (!cuda) {
    rec["source_profile"] = nullptr;
    rec["source_profile_error"] = "CPU variant: source-level profiling reads CUDA kernels";
    return;
  }
  try {
    Image scratch;
    SourceCollectOptions options;
    options.pixels = uint64_t(p.settings.width) * p.settings.height;  // 0 when the camera's
    json doc =
        collect_source_profile([&] { renderer.render(scratch); }, options, build_source_root());
    const bool usable = doc["sass"]["status"] == "ok" || doc["sampling"]["status"] == "ok";
    json header = {{"schema", "raylab-source-profile"},
                   {"schema_version", 1},
                   {"variant", p.variant},
                   {"scene", ctx.spec.scenes.at(p.scene_index).name},
                   {"point", p.id},
                   {"settings",
                    {{"width", scratch.width},
                     {"height", scratch.height},
                     {"spp", p.settings.spp},
                     {"depth", p.settings.max_depth},
                     {"seed", p.settings.seed}}},
                   {"gpu", ctx.gpu_name},
                   {"source_root", build_source_root()},
                   {"kernel_choice", renderer.prepare_stats().kernel}};
    header.update(doc);
    namespace fs = std::filesystem;
    fs::create_directories(ctx.source_dir);
    const fs::path file = fs::path(ctx.source_dir) / (file_name_from_id(p.id) + ".json");
    {
      std::ofstream out(file);
      out << header.dump(1) << "\n";
      if (!out) throw std::runtime_error("cannot write " + file.string());
    }
    rec["source_profile"] = fs::relative(file, ctx.results_dir).string();
    if (!usable)
      rec["source_profile_error"] = one_line("unavailable: " + doc["sass"].value("reason", ""));
    else if (doc["check"]["status"] == "failed")
      rec["source_profile_error"] = "the per-line sums differ from the kernel-level counters";
  } catch (const std::exception& e) {
    rec["source_profile"] = nullptr;
    rec["source_profile_error"] = one_line(e.what());
  }
}

// kPointStallTestHook: waits for a stop on a matching point, then drops it as a stop does.
void stall_if_asked(const Point& p, const PointContext& ctx) {
  const char* pattern = std::getenv(kPointStallTestHook);
  if (!pattern || !*pattern || !id_matches_pattern(p.id, pattern)) return;
  if (ctx.note) ctx.note(std::string(kPointStallTestHook) + ": stalling on " + p.id);
  while (!stop_requested(ctx)) std::this_thread::sleep_for(std::chrono::milliseconds(50));
  throw PointInterrupted{};
}

json run_point(const Point& p, PointContext& ctx) {
  NvtxRange range("point " + p.label(ctx.spec));
  stall_if_asked(p, ctx);
  json rec = empty_record(ctx.spec, p);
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
    double scene_ms = -1;
    const Scene& scene = ctx.scenes.get(p, scene_changed, scene_ms);
    if (scene_ms >= 0) rec["scene_ms"] = scene_ms;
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
      if (stop_requested(ctx)) throw PointInterrupted{};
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
          rec["metrics"] = to_json(collect_gpu_metrics(
              ctx.spec.metrics, work, {parse_cache_control(ctx.spec.metrics_cache_control)}));
        } else {
          rec["metrics"] = {{"status", "unavailable"},
                            {"reason", "CPU variant: the GPU metrics do not apply"},
                            {"cpu", to_json(measure_cpu(work))}};
        }
      } catch (const std::exception& e) {
        rec["metrics"] = {{"status", "unavailable"}, {"reason", one_line(e.what())}};
      }
    }

    if (ctx.spec.source_profile) record_source_profile(p, ctx, cuda, *renderer, rec);

    std::vector<std::string> reference_errors;
    auto measure_error = [&](const char* field, const ReferenceImage& ref) {
      if (ref.rendered_now && ctx.note)
        ctx.note("rendered a reference in " + std::to_string(int(ref.render_ms)) + " ms");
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
      if (stop_requested(ctx)) throw PointInterrupted{};
      measure_error("error_vs_same_seed", ctx.references.same_seed(key, scene, p.settings));
    }
    if (ctx.spec.references.converged) {
      if (stop_requested(ctx)) throw PointInterrupted{};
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
  } catch (const PointInterrupted&) {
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

}  // namespace

json empty_record(const ExperimentSpec& spec, const Point& p) {
  return {{"id", p.id},
          {"status", "ok"},
          {"error", nullptr},
          {"params", p.params(spec)},
          {"device", nullptr},
          {"gpu", nullptr},
          {"scene_features", nullptr},
          {"scene_ms", nullptr},
          {"prepare_ms", nullptr},
          {"timing", nullptr},
          {"rays", nullptr},
          {"rays_per_second", nullptr},
          {"metrics", spec.metrics.empty()
                          ? json{{"status", "not requested"}}
                          : json{{"status", "unavailable"},
                                 {"reason", "the point failed before its metrics pass"}}},
          {"error_vs_same_seed", nullptr},
          {"error_vs_converged", nullptr},
          {"image", nullptr}};
}

std::string scene_key(const ExperimentSpec& spec, const Point& p) {
  return "scene=" + spec.scenes.at(p.scene_index).name +
         (p.spheres ? ";spheres=" + std::to_string(*p.spheres) : "");
}

struct PointRunner::State {
  State(const ExperimentSpec& spec, const std::string& results_path, std::string gpu_name,
        const volatile std::sig_atomic_t* stop_requested,
        std::function<void(const std::string&)> note_fn)
      : scenes(spec),
        references(references_folder_for(results_path), spec.references),
        note(std::move(note_fn)),
        ctx{spec,
            scenes,
            references,
            folder_of(results_path),
            images_folder_for(results_path),
            source_folder_for(results_path),
            std::move(gpu_name),
            stop_requested,
            note} {}
  static std::string folder_of(const std::string& path) {
    std::string dir = std::filesystem::path(path).parent_path().string();
    return dir.empty() ? "." : dir;
  }
  SceneCache scenes;
  ReferenceCache references;
  std::function<void(const std::string&)> note;
  PointContext ctx;
};

PointRunner::PointRunner(const ExperimentSpec& spec, const std::string& results_path,
                         std::string gpu_name, const volatile std::sig_atomic_t* stop_requested,
                         std::function<void(const std::string&)> note)
    : state_(std::make_unique<State>(spec, results_path, std::move(gpu_name), stop_requested,
                                     std::move(note))) {
  // Before the points' first CUDA call: the cubins are captured as the context loads them.
  if (spec.source_profile && !state_->ctx.gpu_name.empty())
    if (std::string e = start_cubin_capture(); !e.empty() && state_->note)
      state_->note("source profiles unavailable: " + e);
}

PointRunner::~PointRunner() = default;

json PointRunner::run(const Point& point) {
  return run_point(point, state_->ctx);
}

}  // namespace raylab
