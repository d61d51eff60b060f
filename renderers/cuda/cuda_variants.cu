// Registers the CUDA variants (one register_* per variant file).
#include "renderers/registry.h"

namespace raylab {

void register_cuda_baseline(Registry& registry);
void register_cuda_fixed(Registry& registry);
void register_cuda_iterative(Registry& registry);
void register_cuda_shared(Registry& registry);
void register_cuda_bvh(Registry& registry);
void register_cuda_reference(Registry& registry);

void register_cuda_variants(Registry& registry) {
  register_cuda_baseline(registry);
  register_cuda_fixed(registry);
  register_cuda_iterative(registry);
  register_cuda_shared(registry);
  register_cuda_bvh(registry);
  register_cuda_reference(registry);
}

}  // namespace raylab
