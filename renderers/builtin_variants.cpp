// The list of built-in variants. Each register_* function lives in its variant's own file.
#include "renderers/registry.h"

namespace raylab {

void register_cpu_variants(Registry& registry);
void register_cpu_bvh(Registry& registry);
#ifdef RAYLAB_HAVE_EMBREE
void register_cpu_embree(Registry& registry);
void register_cpu_embree_packet(Registry& registry);
#endif
#ifdef RAYLAB_HAVE_CUDA
void register_cuda_variants(Registry& registry);
#endif

void register_builtin_variants(Registry& registry) {
  register_cpu_variants(registry);
  register_cpu_bvh(registry);
#ifdef RAYLAB_HAVE_EMBREE
  register_cpu_embree(registry);
  register_cpu_embree_packet(registry);
#endif
#ifdef RAYLAB_HAVE_CUDA
  register_cuda_variants(registry);
#endif
}

}  // namespace raylab
