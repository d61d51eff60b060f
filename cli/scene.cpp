// raylab scene validate FILE... | raylab scene generate --spheres N --seed S -o FILE
#include <chrono>
#include <cstdio>
#include <memory>
#include <string>
#include <vector>

#include "cli/command.h"
#include "renderers/scene/generator.h"
#include "renderers/scene/scene_json.h"

namespace raylab::cli {
namespace {

struct ValidateOptions {
  std::vector<std::string> files;
};

struct GenerateOptions {
  uint32_t spheres = 1000;
  uint64_t seed = 1;
  std::string output;
};

void run_validate(const ValidateOptions& options) {
  bool all_ok = true;
  for (const std::string& file : options.files) {
    try {
      const Scene scene = load_scene_file(file);
      std::printf("%s: OK (%zu spheres, %zu triangles, %zu materials, %zu lights; %s)\n",
                  file.c_str(), scene.spheres.size(), scene.triangles.size(),
                  scene.materials.size(), scene.lights.size(),
                  describe_features(scene.features()).c_str());
    } catch (const SceneError& e) {
      // One error per line, each already naming the file and the place.
      all_ok = false;
      std::printf("%s\n", e.what());
    }
  }
  std::fflush(stdout);
  // A bad scene is bad input: exit code 2, as for usage errors.
  if (!all_ok) throw ExitCode{2};
}

void run_generate(const GenerateOptions& options) {
  using Clock = std::chrono::steady_clock;
  const auto start = Clock::now();
  const Scene scene = generate_paper_scene(options.spheres, options.seed);
  const auto generated = Clock::now();
  try {
    save_scene_file(scene, options.output);
  } catch (const SceneError& e) {
    throw std::runtime_error(e.what());
  }
  const auto saved = Clock::now();
  auto seconds = [](Clock::duration d) { return std::chrono::duration<double>(d).count(); };
  std::fprintf(stderr,
               "wrote %s: %u random spheres + ground, seed %llu (generate %.2f s, write %.2f s)\n",
               options.output.c_str(), options.spheres, (unsigned long long)options.seed,
               seconds(generated - start), seconds(saved - generated));
}

const CommandRegistrar kScene{
    10, [](CLI::App& app) {
      auto* scene = app.add_subcommand(
          "scene", "Check scene files and generate the paper's random-sphere scenes");
      scene->require_subcommand(1);

      auto validate_options = std::make_shared<ValidateOptions>();
      auto* validate = scene->add_subcommand(
          "validate", "Load and check scene files; print OK or every error, exit 2 if any is bad");
      validate->add_option("files", validate_options->files, "Scene files (JSON)")->required();
      validate->callback([validate_options] { run_validate(*validate_options); });

      auto generate_options = std::make_shared<GenerateOptions>();
      auto* generate = scene->add_subcommand(
          "generate",
          "Write the paper's benchmark scene with N random spheres (deterministic per seed)");
      generate
          ->add_option("--spheres", generate_options->spheres,
                       "Number of random spheres (the ground sphere is added)")
          ->capture_default_str();
      generate->add_option("--seed", generate_options->seed, "Random seed")->capture_default_str();
      generate->add_option("-o,--output", generate_options->output, "Scene file to write")
          ->required();
      generate->callback([generate_options] { run_generate(*generate_options); });
    }};

}  // namespace
}  // namespace raylab::cli
