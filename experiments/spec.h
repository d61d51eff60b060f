// An experiment spec (experiments/README.md): the scenes, the axes swept over them as a
// cartesian product with exclude/only filters, the stopping rule for repetitions, the metrics
// and the references to measure error against. Parsing validates everything that can be
// checked without rendering; errors read "SPEC: field.path: message".
#pragma once

#include <cstdint>
#include <nlohmann/json.hpp>
#include <optional>
#include <stdexcept>
#include <string>
#include <vector>

#include "experiments/stopping_rule.h"

namespace raylab {

class SpecError : public std::runtime_error {
 public:
  using std::runtime_error::runtime_error;
};

struct SceneSpec {
  std::string name;               // what params.scene says; unique within the spec
  std::string file;               // a scene file (JSON), or empty for a generated scene
  std::string generator;          // "paper-random" for a generated scene, else empty
  std::vector<uint32_t> spheres;  // generator: its own sphere counts; empty = axes.spheres
  uint64_t scene_seed = 1;        // generator: the seed of the scene's random numbers
  bool generated() const { return !generator.empty(); }
};

struct Resolution {
  uint32_t width = 0, height = 0;
};

struct SweepAxes {
  std::vector<std::string> variants;
  std::vector<uint32_t> spheres;  // for generated scenes that do not fix their own
  std::vector<Resolution> resolutions;
  std::vector<uint32_t> spp;
  std::vector<uint32_t> depth;
  std::vector<uint64_t> seeds;
  std::vector<int> threads;  // empty: not an axis, variants use their default
};

struct ReferenceSpec {
  bool same_seed = false;  // `variant` at the point's own settings and seed
  bool converged = false;  // `variant` at converged_spp: total error, noise included
  std::string variant = "reference";
  // The converged image may come from a faster variant (a GPU one at 1024 spp takes seconds
  // where the double-precision CPU reference takes hours); empty = `variant`.
  std::string converged_variant;
  uint32_t converged_spp = 64;
  // Differs from any point's seed on purpose: a converged image drawn with the point's own
  // random numbers would share its first samples and understate its noise.
  uint64_t converged_seed = 987654321;
};

struct ImageSpec {
  bool keep = false;
  std::string format = "pfm";  // pfm (lossless, what error reads), png or ppm
};

struct ExperimentSpec {
  std::string name;
  std::string description;
  std::string path;         // the file it came from ("" when parsed from text)
  std::string sha256;       // of the file's text
  nlohmann::json document;  // the spec as parsed (comments dropped), for the results header
  std::vector<SceneSpec> scenes;
  SweepAxes axes;
  std::vector<nlohmann::json> exclude;  // filter objects: param -> value | [values] | {min,max}
  std::vector<nlohmann::json> only;
  StoppingRule repetitions;
  std::string metrics_spec = "none";  // as written: none, paper, all, or names
  std::vector<std::string> metrics;   // expanded; empty = none
  // "source" among the metrics: a source-level profile per CUDA point (raylab profile --source),
  // in RESULTS.source/, named by the record's source_profile.
  bool source_profile = false;
  // "none" (kernel replay) or "all" (user replay, L2 evicted before each pass): CacheControl.
  std::string metrics_cache_control = "none";
  ReferenceSpec references;
  ImageSpec images;
  // The variant the reports' speed-ups are against (empty: the paper's baseline there).
  std::string baseline;
};

// `origin` names the text in error messages (usually the file path).
ExperimentSpec parse_spec(const std::string& text, const std::string& origin = "spec");
// Reads and parses a file; a file that cannot be read is a SpecError too.
ExperimentSpec load_spec_file(const std::string& path);

// Every variant the spec names (axes.variant, references.variant, references.converged.variant)
// is one that some raylab build knows (renderers/registry.h: known_variants), built here or
// not. Throws SpecError naming the field, the name and the known names nearest it ("did you
// mean"): `raylab run` and `raylab slurm submit` refuse a typo before anything runs, while a
// known variant this build lacks stays a failed point.
void check_variant_names(const ExperimentSpec& spec);

// The parameters a filter or --only can name, in id order.
const std::vector<std::string>& point_param_names();

// Where a scene file named in a spec is: as given when it exists (absolute, or relative to the
// current directory), else next to the spec, else in the raylab source tree.
std::string resolve_scene_path(const std::string& file, const std::string& spec_path);

}  // namespace raylab
