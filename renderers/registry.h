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

// Throws UnsupportedScene saying which feature or depth the variant lacks.
void check_supported(const VariantInfo& info, const Scene& scene, const RenderSettings& settings);

}  // namespace raylab
