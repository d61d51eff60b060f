// Variant name -> factory, with what each variant supports. Each variant file defines a
// register_<variant>(Registry&) function; registry.cpp calls them all, once, on first use.
#pragma once

#include <functional>
#include <memory>
#include <string>
#include <vector>

#include "renderers/renderer.h"

namespace raylab {

enum class Device { Cpu, Cuda };

struct VariantInfo {
  std::string name;         // as on the command line: cpu-baseline, cuda-fixed, ...
  std::string description;  // one line
  Device device = Device::Cpu;
  std::string precision = "fp32";
  uint32_t supported_features = ~0u;  // Feature bits it can draw
  uint32_t max_depth = 64;            // deepest ray tree it accepts
  std::function<std::unique_ptr<Renderer>()> create;
};

class Registry {
 public:
  static Registry& instance();
  void add(VariantInfo info);
  // nullptr when unknown.
  const VariantInfo* find(const std::string& name) const;
  // Throws std::invalid_argument naming the known variants.
  const VariantInfo& get(const std::string& name) const;
  const std::vector<VariantInfo>& variants() const { return variants_; }

 private:
  std::vector<VariantInfo> variants_;
};

// Every variant some raylab build has, whether this one was built with it or not (cuda-*
// need CUDA, cpu-embree needs Embree). A name outside this list is a typo, refused before a
// sweep starts (check_variant_names in experiments/spec.h); a name in it that this build lacks
// is a failed point, so that one spec serves every build. A new variant adds its name here
// (tests/unit/registry_test.cpp checks that every registered variant is listed).
struct KnownVariant {
  const char* name;
  Device device;
};
const std::vector<KnownVariant>& known_variants();
const KnownVariant* find_known_variant(const std::string& name);
// The known names nearest `name` by edit distance, when near enough to be a typo of it
// (3 edits, or a third of its length when longer); empty when none is.
std::vector<std::string> similar_variant_names(const std::string& name);

// Throws UnsupportedScene saying which feature or depth the variant lacks.
void check_supported(const VariantInfo& info, const Scene& scene, const RenderSettings& settings);

}  // namespace raylab
