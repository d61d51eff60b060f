// raylab render: one frame of one scene with one variant, written to disk.
#include <unistd.h>

#include <chrono>
#include <cstdio>
#include <memory>

#include "cli/command.h"
#include "cli/progress_bar.h"
#include "profiling/nvtx.h"
#include "renderers/core/image_io.h"
#include "renderers/registry.h"
#include "renderers/scene/scene_json.h"

namespace raylab::cli {
namespace {

struct RenderOptions {
  std::string scene, variant = "cpu-omp", output, pfm;
  uint32_t width = 0, height = 0, spp = 1, depth = 5;
  uint64_t seed = 1;
  int threads = 0;
};

void run_render(const RenderOptions& o) {
  const VariantInfo* info = Registry::instance().find(o.variant);
  if (!info) Registry::instance().get(o.variant);  // throws, naming the known variants
  Scene scene;
  {
    NvtxRange range("scene build");
    try {
      scene = load_scene_file(o.scene);
    } catch (const SceneError& e) {
      throw UsageError(e.what());
    }
  }
  RenderSettings settings;
  settings.width = o.width ? o.width : scene.camera.width;
  settings.height = o.height ? o.height : scene.camera.height;
  settings.spp = o.spp;
  settings.max_depth = o.depth;
  settings.seed = o.seed;
  settings.threads = o.threads;
  check_supported(*info, scene, settings);

  ProgressBar bar("render " + o.variant, isatty(STDERR_FILENO) != 0);
  settings.progress = [&bar](double fraction) { bar.update(fraction); };

  std::unique_ptr<Renderer> renderer = info->create();
  const auto t0 = std::chrono::steady_clock::now();
  renderer->prepare(scene, settings);
  const double prepare_ms =
      std::chrono::duration<double, std::milli>(std::chrono::steady_clock::now() - t0).count();
  Image image;
  const RenderStats stats = renderer->render(image);
  bar.finish();

  if (!o.output.empty()) write_image(image, o.output);
  if (!o.pfm.empty()) write_pfm(image, o.pfm);
  const double seconds = (stats.kernel_ms >= 0 ? stats.kernel_ms : stats.render_ms) / 1000.0;
  std::printf("%s: %ux%u, %u spp, depth %u, seed %llu, scene %s (%s)\n", o.variant.c_str(),
              settings.width, settings.height, settings.spp, settings.max_depth,
              static_cast<unsigned long long>(settings.seed), o.scene.c_str(),
              describe_features(scene.features()).c_str());
  std::printf("prepare: %.3f ms", prepare_ms);
  const PrepareStats prepared = renderer->prepare_stats();
  if (!prepared.accel.empty())
    std::printf(" (%s build %.3f ms, %llu nodes, %.1f MiB)", prepared.accel.c_str(),
                prepared.accel_build_ms, static_cast<unsigned long long>(prepared.accel_nodes),
                double(prepared.accel_bytes) / (1 << 20));
  if (!prepared.kernel.empty()) std::printf("\nkernel:  %s", prepared.kernel.c_str());
  std::printf("\nrender:  %.3f ms wall", stats.render_ms);
  if (stats.kernel_ms >= 0) std::printf(", %.3f ms in kernels", stats.kernel_ms);
  std::printf("\nrays:    %llu (%.3f Mrays/s)\n", static_cast<unsigned long long>(stats.rays),
              seconds > 0 ? double(stats.rays) / seconds / 1e6 : 0.0);
  if (!o.output.empty()) std::printf("image:   %s\n", o.output.c_str());
  if (!o.pfm.empty()) std::printf("pfm:     %s\n", o.pfm.c_str());
}

const CommandRegistrar kRender{
    20, [](CLI::App& app) {
      auto o = std::make_shared<RenderOptions>();
      auto* cmd = app.add_subcommand("render", "Render one frame of a scene with one variant");
      cmd->add_option("--scene", o->scene, "Scene file (JSON)")
          ->required()
          ->check(CLI::ExistingFile);
      cmd->add_option("--variant", o->variant, "Renderer variant (see raylab info)")
          ->capture_default_str();
      cmd->add_option("--width", o->width, "Image width in pixels (default: the scene camera's)");
      cmd->add_option("--height", o->height,
                      "Image height in pixels (default: the scene camera's)");
      cmd->add_option("--spp", o->spp, "Samples per pixel")
          ->capture_default_str()
          ->check(CLI::Range(1u, 1u << 20));
      cmd->add_option("--depth", o->depth, "Maximum ray depth (1 = camera rays only)")
          ->capture_default_str()
          ->check(CLI::Range(1u, 64u));
      cmd->add_option("--seed", o->seed, "Random seed")->capture_default_str();
      cmd->add_option("--threads", o->threads, "CPU threads (default: OMP_NUM_THREADS or all)");
      cmd->add_option("-o,--output", o->output, "Output image (.png, .ppm or .pfm)");
      cmd->add_option("--pfm", o->pfm, "Also write the linear float image as PFM");
      cmd->callback([o] { run_render(*o); });
    }};

}  // namespace
}  // namespace raylab::cli
