#include "experiments/point_runner.h"

#include <chrono>
#include <cmath>
#include <cstdlib>
#include <filesystem>
#include <fstream>
#include <memory>
#include <optional>
#include <thread>

#include "experiments/references.h"
#include "experiments/runner.h"
#include "experiments/stopping_rule.h"
#include "profiling/metrics_collector.h"
#include "profiling/nvtx.h"
#include "profiling/source_collector.h"
#include "profiling/source_profile.h"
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
                           uint32_t scene_features, json& rec) {
  if (!cuda) {
    rec["source_profile"] = nullptr;
    rec["source_profile_error"] = "CPU variant: source-level profiling reads CUDA kernels";
    return;
  }
  try {
    Image scratch;
    SourceCollectOptions options;
    options.pixels = uint64_t(p.settings.width) * p.settings.height;  // 0 when the camera's
    options.scene_features = scene_features;
    json doc =
        collect_source_profile([&] { renderer.render(scratch); }, options, build_source_root());
    const bool usable = doc["sass"]["status"] == "ok" || doc["sampling"]["status"] == "ok";
    json header = source_profile_header(
        {p.variant, ctx.spec.scenes.at(p.scene_index).name, scene_features, scratch.width,
         scratch.height, p.settings.spp, p.settings.max_depth, p.settings.seed, ctx.gpu_name,
         build_source_root(), renderer.prepare_stats().kernel});
    header["point"] = p.id;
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

// One point from its scene to its record, in three phases so that the frames of several
// points can take turns (PointRunner::run_interleaved): begin (scene, renderer, prepare,
// warm-ups), measure_once (one timed frame, until the stopping rule says stop), finish (timing,
// metrics, source profile, error against the references, the kept image). A failure in any
// phase fails the point, not the run: its record says why and keeps the runs it has.
class PointExecution {
 public:
  // Alone, or, with `group_start`, in a group that takes turns with the variants
  // `interleaved_with`: then the stopping rule's time is this point's own frames (warm-ups and
  // measured), not the time since it began, which holds the other points' frames too, and
  // each measured frame's start is recorded from `group_start`.
  PointExecution(const Point& p, PointContext& ctx,
                 std::optional<Clock::time_point> group_start = std::nullopt,
                 std::vector<std::string> interleaved_with = {})
      : p_(p),
        ctx_(ctx),
        rule_(ctx.spec.repetitions),
        group_start_(group_start),
        interleaved_with_(std::move(interleaved_with)),
        rec_(empty_record(ctx.spec, p)) {}

  bool measuring() const { return measuring_; }

  void begin() {
    stall_if_asked(p_, ctx_);
    guarded([&] {
      const VariantInfo& info = Registry::instance().get(p_.variant);
      cuda_ = info.device == Device::Cuda;
      rec_["device"] = cuda_ ? "cuda" : "cpu";
      if (cuda_ && !ctx_.gpu_name.empty()) rec_["gpu"] = ctx_.gpu_name;
      bool scene_changed = false;
      double scene_ms = -1;
      scene_ = &ctx_.scenes.get(p_, scene_changed, scene_ms);
      if (scene_ms >= 0) rec_["scene_ms"] = scene_ms;
      if (scene_changed) ctx_.references.forget_in_memory();
      rec_["scene_features"] = describe_features(scene_->features());
      check_supported(info, *scene_, p_.settings);

      renderer_ = info.create();
      auto prepare_start = Clock::now();
      renderer_->prepare(*scene_, p_.settings);
      rec_["prepare_ms"] = ms_since(prepare_start);
      const PrepareStats prepared = renderer_->prepare_stats();
      if (!prepared.accel.empty())
        rec_["accel"] = {{"builder", prepared.accel},
                         {"build_ms", prepared.accel_build_ms},
                         {"nodes", prepared.accel_nodes},
                         {"bytes", prepared.accel_bytes}};
      if (!prepared.kernel.empty()) rec_["kernel"] = prepared.kernel;

      point_start_ = Clock::now();
      for (int i = 0; i < rule_.warmup_runs; ++i) {
        last_run_s_ = render_once(false) / 1000;
        ++warmups_done_;
        if (i + 1 < rule_.warmup_runs && elapsed_s() + last_run_s_ > rule_.max_time_s) break;
      }
      measuring_ = true;
      decide();
    });
  }

  void measure_once() {
    guarded([&] {
      render_once(true);
      decide();
    });
  }

  json finish() {
    fill_timing();
    if (rec_["status"] == "failed" || !renderer_) return rec_;
    guarded([&] { measure_after(); });
    return rec_;
  }

 private:
  // Runs a phase; a failure fails the point (its timing kept), a stop request propagates.
  template <class Phase>
  void guarded(Phase&& phase) {
    try {
      phase();
    } catch (const PointInterrupted&) {
      throw;
    } catch (const std::exception& e) {
      fail(e.what());
    } catch (...) {
      fail("unknown error (not a std::exception)");
    }
  }

  void fail(const std::string& why) {
    measuring_ = false;
    rec_["status"] = "failed";
    rec_["error"] = one_line(why);
  }

  double elapsed_s() const { return group_start_ ? own_ms_ / 1000 : ms_since(point_start_) / 1000; }

  double render_once(bool measured) {
    if (stop_requested(ctx_)) throw PointInterrupted{};
    auto start = Clock::now();
    RenderStats stats = renderer_->render(image_);
    double wall = ms_since(start);
    own_ms_ += wall;
    rays_ = stats.rays;
    if (!measured) return wall;
    if (group_start_)
      run_start_s_.push_back(std::chrono::duration<double>(start - *group_start_).count());
    wall_ms_.push_back(wall);
    if (stats.kernel_ms >= 0) kernel_ms_.push_back(stats.kernel_ms);
    return wall;
  }

  // The stopping rule after the last frame: stop measuring, fail on a timeout, or go on.
  void decide() {
    // Noise is judged on the kernel time where the variant reports one.
    const std::vector<double>& judged =
        cuda_ && !kernel_ms_.empty() && kernel_ms_.size() == wall_ms_.size() ? kernel_ms_
                                                                             : wall_ms_;
    double next_s = wall_ms_.empty() ? last_run_s_ : compute_stats(wall_ms_).mean / 1000;
    StopDecision decision = should_stop(rule_, judged, elapsed_s(), next_s);
    if (!decision.stop) return;
    measuring_ = false;
    stop_reason_ = decision.reason;
    if (decision.timed_out) throw std::runtime_error(decision.reason);
  }

  void fill_timing() {
    if (warmups_done_ == 0 && wall_ms_.empty()) return;
    json timing = {{"warmup_runs", warmups_done_},
                   {"runs", wall_ms_.size()},
                   {"wall_ms", wall_ms_},
                   {"wall_ms_stats", stats_json(wall_ms_)},
                   {"stop_reason", stop_reason_}};
    // Only where there are kernel times: readers take an empty list as a broken record.
    if (!kernel_ms_.empty()) {
      timing["kernel_ms"] = kernel_ms_;
      timing["kernel_ms_stats"] = stats_json(kernel_ms_);
    }
    if (group_start_) {
      timing["interleaved_with"] = interleaved_with_;
      timing["run_start_s"] = run_start_s_;
    }
    rec_["timing"] = timing;
    if (wall_ms_.empty()) return;
    rec_["rays"] = rays_;
    bool use_kernel = cuda_ && kernel_ms_.size() == wall_ms_.size();
    double median_ms = compute_stats(use_kernel ? kernel_ms_ : wall_ms_).median;
    rec_["rays_per_second"] = median_ms > 0 ? double(rays_) / (median_ms / 1000) : 0.0;
  }

  // What follows the timed frames: metrics, source profile, references, the kept image.
  void measure_after() {
    if (!ctx_.spec.metrics.empty()) {
      Image scratch;
      auto work = [&] { renderer_->render(scratch); };
      try {
        if (cuda_) {
          rec_["metrics"] = to_json(collect_gpu_metrics(
              ctx_.spec.metrics, work, {parse_cache_control(ctx_.spec.metrics_cache_control)}));
        } else {
          rec_["metrics"] = {{"status", "unavailable"},
                             {"reason", "CPU variant: the GPU metrics do not apply"},
                             {"cpu", to_json(measure_cpu(work))}};
        }
      } catch (const std::exception& e) {
        rec_["metrics"] = {{"status", "unavailable"}, {"reason", one_line(e.what())}};
      }
    }

    if (ctx_.spec.source_profile)
      record_source_profile(p_, ctx_, cuda_, *renderer_, scene_->features(), rec_);

    std::vector<std::string> reference_errors;
    auto measure_error = [&](const char* field, const ReferenceImage& ref) {
      if (ref.rendered_now && ctx_.note)
        ctx_.note("rendered a reference in " + std::to_string(int(ref.render_ms)) + " ms");
      if (!ref.image) {
        reference_errors.push_back(ref.error);
        return;
      }
      try {
        rec_[field] = error_json(compare_images(image_, *ref.image));
      } catch (const std::exception& e) {  // e.g. the variant drew another size
        reference_errors.push_back(std::string(field) + ": " + e.what());
      }
    };
    std::string key = scene_key(ctx_.spec, p_);
    if (ctx_.spec.references.same_seed) {
      if (stop_requested(ctx_)) throw PointInterrupted{};
      measure_error("error_vs_same_seed", ctx_.references.same_seed(key, *scene_, p_.settings));
    }
    if (ctx_.spec.references.converged) {
      if (stop_requested(ctx_)) throw PointInterrupted{};
      measure_error("error_vs_converged", ctx_.references.converged(key, *scene_, p_.settings));
    }
    if (!reference_errors.empty()) {
      std::string joined;
      for (const auto& e : reference_errors) joined += (joined.empty() ? "" : "; ") + e;
      rec_["reference_error"] = one_line(joined);
    }

    if (ctx_.spec.images.keep) {
      namespace fs = std::filesystem;
      fs::create_directories(ctx_.images_dir);
      fs::path file =
          fs::path(ctx_.images_dir) / (file_name_from_id(p_.id) + "." + ctx_.spec.images.format);
      write_image(image_, file.string());
      rec_["image"] = fs::relative(file, ctx_.results_dir).string();
    }
  }

 private:
  const Point& p_;
  PointContext& ctx_;
  const StoppingRule& rule_;
  const std::optional<Clock::time_point> group_start_;
  const std::vector<std::string> interleaved_with_;
  json rec_;
  bool cuda_ = false, measuring_ = false;
  const Scene* scene_ = nullptr;
  std::unique_ptr<Renderer> renderer_;
  Image image_;
  std::vector<double> wall_ms_, kernel_ms_, run_start_s_;
  int warmups_done_ = 0;
  std::string stop_reason_;
  uint64_t rays_ = 0;
  double last_run_s_ = 0, own_ms_ = 0;
  Clock::time_point point_start_ = Clock::now();
};

json run_point(const Point& p, PointContext& ctx) {
  NvtxRange range("point " + p.label(ctx.spec));
  PointExecution run(p, ctx);
  run.begin();
  while (run.measuring()) run.measure_once();
  return run.finish();
}

// The points' frames in turns: each begins (its warm-ups), then one measured frame of each
// point still measuring per round, until every point's stopping rule has stopped it; then each
// finishes in order. A drift of the machine (load, clocks, heat) falls on all of them alike.
std::vector<json> run_points_interleaved(const std::vector<const Point*>& points,
                                         PointContext& ctx) {
  std::vector<std::unique_ptr<PointExecution>> runs;
  const Clock::time_point group_start = Clock::now();
  for (const Point* p : points) {
    std::vector<std::string> others;
    for (const Point* other : points)
      if (other != p) others.push_back(other->variant);
    runs.push_back(std::make_unique<PointExecution>(*p, ctx, group_start, std::move(others)));
  }
  for (size_t i = 0; i < runs.size(); ++i) {
    NvtxRange range("point " + points[i]->label(ctx.spec) + " begin");
    runs[i]->begin();
  }
  for (bool any = true; any;) {
    any = false;
    for (size_t i = 0; i < runs.size(); ++i) {
      if (!runs[i]->measuring()) continue;
      NvtxRange range("point " + points[i]->label(ctx.spec));
      runs[i]->measure_once();
      any = true;
    }
  }
  std::vector<json> records;
  for (size_t i = 0; i < runs.size(); ++i) {
    NvtxRange range("point " + points[i]->label(ctx.spec) + " finish");
    records.push_back(runs[i]->finish());
  }
  return records;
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

std::vector<json> PointRunner::run_interleaved(const std::vector<const Point*>& points) {
  return run_points_interleaved(points, state_->ctx);
}

}  // namespace raylab
