// cuda-iterative: the paper's section 5. The recursion rewritten as the paper did: arrays stand
// for the ray tree (node i has children 2i and 2i+1), sized at compile time from the maximum
// depth (1 << depth, the paper's static allocation), filled level by level (trace down), then
// folded from the deepest level up (combine up). Every slot is visited whether its ray exists
// or not, as in the paper: the cost of that is part of what this variant measures.
#include <cstdlib>
#include <string>

#include "renderers/cuda/carveout_override.h"
#include "renderers/cuda/paper_kernels.cuh"
#include "renderers/registry.h"

namespace raylab {
namespace {

constexpr uint32_t kIterativeMaxDepth = 10;

// One pixel: every sample's ray tree down, then up.
template <int Depth>
__device__ __forceinline__ void iterative_pixel(const SceneView& scene, const PixelJob& job) {
  constexpr int kNodes = 1 << Depth;  // nodes 1 .. kNodes-1; slot 0 unused, as in the paper
  const uint32_t x = blockIdx.x * blockDim.x + threadIdx.x;
  const uint32_t y = blockIdx.y * blockDim.y + threadIdx.y;
  if (x >= job.width || y >= job.height) return;

  Ray<float> rays[kNodes];
  Vec3f colour[kNodes];  // local shading on the way down, the combined colour on the way up
  float kr[kNodes], kt[kNodes];
  bool alive[kNodes], hit[kNodes];

  uint64_t ray_count = 0;
  Vec3f sum{};
  for (uint32_t s = 0; s < job.spp; ++s) {
    const RngKey key{job.seed, y * job.width + x, s};
    Tracer<Fp32> tracer(scene, key, job.max_depth);
    for (int i = 0; i < kNodes; ++i) alive[i] = false;
    rays[1] = camera_ray<Fp32>(scene.camera, job.width, job.height, x, y, job.spp, key);
    alive[1] = true;
    // Trace down: level d holds nodes [2^(d-1), 2^d).
    for (int level = 1; level <= Depth; ++level) {
      for (int i = 1 << (level - 1); i < (1 << level); ++i) {
        if (!alive[i]) continue;
        const NodeShading<float> n = tracer.shade_node(rays[i], uint32_t(level), uint32_t(i));
        colour[i] = n.local;
        hit[i] = n.hit;
        kr[i] = n.kr;
        kt[i] = n.kt;
        if (level < Depth) {
          rays[2 * i] = n.reflected;
          alive[2 * i] = n.hit && n.kr > 0.0f;
          rays[2 * i + 1] = n.refracted;
          alive[2 * i + 1] = n.hit && n.kt > 0.0f;
        }
      }
    }
    // Combine up: the same arithmetic, in the same order, as the recursive combine().
    for (int i = kNodes - 1; i >= 1; --i) {
      if (!alive[i] || !hit[i]) continue;
      NodeShading<float> n;
      n.local = colour[i];
      n.kr = kr[i];
      n.kt = kt[i];
      const bool has_children = 2 * i < kNodes;
      const Vec3f reflected = has_children && alive[2 * i] ? colour[2 * i] : Vec3f{};
      const Vec3f refracted = has_children && alive[2 * i + 1] ? colour[2 * i + 1] : Vec3f{};
      colour[i] = combine(n, reflected, refracted);
    }
    sum += colour[1];
    ray_count += tracer.rays;
  }
  const Vec3f c = sum * (1.0f / float(job.spp));
  job.framebuffer[size_t(y) * job.width + x] = {c.x, c.y, c.z};
  add_rays(job.ray_counter, ray_count);
}

// The scene through a device pointer, as in cuda-fixed (whose comment says why). It costs
// registers: ptxas keeps the view's fields it loads, where a kernel parameter is read from the
// constant bank at each use. Depth 5, ptxas -v (sm_90, CUDA 13.0.88): 126 registers, so 8
// blocks of 64 threads an SM; before the pointer (dcdf9f5, the first H100 baseline's tree) 95,
// so 10. That is the 21% slower kernel the H100 baselines saw (issue 23).
template <int Depth>
__global__ void render_iterative(const SceneView* scene_ptr, PixelJob job) {
  iterative_pixel<Depth>(*scene_ptr, job);
}

// The experiment (RAYLAB_ITERATIVE_SCENE, depth 5 only): the scene as a kernel parameter again
// (107 registers, no spills: 9 blocks), and that with 10 blocks asked of ptxas (96 registers,
// 28 bytes of spills). The miscompile of cuda_fixed.cu hit a parameter bound to the recursive
// trace's reference; this kernel does not recurse, and the GPU agreement tests would see it.
template <int Depth>
__global__ void render_iterative_by_value(const __grid_constant__ SceneView scene, PixelJob job) {
  iterative_pixel<Depth>(scene, job);
}
template <int Depth>
__global__ void __launch_bounds__(64, 10)
    render_iterative_by_value_10(const __grid_constant__ SceneView scene, PixelJob job) {
  iterative_pixel<Depth>(scene, job);
}

enum class SceneArgument { Pointer, Value, Value10Blocks };

constexpr uint32_t kExperimentDepth = 5;

template <int Depth>
void launch_depth(uint32_t depth, const SceneView* scene, const PixelJob& job) {
  if constexpr (Depth <= int(kIterativeMaxDepth)) {
    if (depth == uint32_t(Depth)) {
      apply_carveout_override(render_iterative<Depth>);
      render_iterative<Depth><<<paper_grid(job.width, job.height), paper_block()>>>(scene, job);
      RAYLAB_CUDA_CHECK_LAUNCH("render_iterative");
      return;
    }
    launch_depth<Depth + 1>(depth, scene, job);
  } else {
    throw UnsupportedScene("cuda-iterative is compiled for depths 1 to " +
                           std::to_string(kIterativeMaxDepth) + ", not " + std::to_string(depth));
  }
}

class CudaIterative final : public CudaRenderer {
 public:
  CudaIterative() : CudaRenderer("cuda-iterative") {}

 private:
  void prepare_variant(const Scene& /*scene*/) override {
    if (settings_.max_depth < 1 || settings_.max_depth > kIterativeMaxDepth)
      throw UnsupportedScene("cuda-iterative is compiled for depths 1 to " +
                             std::to_string(kIterativeMaxDepth) + ", not " +
                             std::to_string(settings_.max_depth));
    const char* knob = std::getenv("RAYLAB_ITERATIVE_SCENE");
    const std::string choice = knob && *knob ? knob : "pointer";
    if (choice == "pointer") {
      argument_ = SceneArgument::Pointer;
    } else if (choice == "value" || choice == "value-10-blocks") {
      if (settings_.max_depth != kExperimentDepth)
        throw UnsupportedScene("cuda-iterative: RAYLAB_ITERATIVE_SCENE=" + choice +
                               " is compiled for depth " + std::to_string(kExperimentDepth) +
                               " only, not " + std::to_string(settings_.max_depth));
      argument_ = choice == "value" ? SceneArgument::Value : SceneArgument::Value10Blocks;
    } else {
      throw UnsupportedScene(
          "cuda-iterative: RAYLAB_ITERATIVE_SCENE is pointer, value or value-10-blocks, not " +
          choice);
    }
  }
  void launch() override {
    const PixelJob job = pixel_job();
    if (argument_ == SceneArgument::Pointer) {
      launch_depth<1>(settings_.max_depth, scene_.device_view(), job);
      return;
    }
    const auto kernel = argument_ == SceneArgument::Value
                            ? render_iterative_by_value<kExperimentDepth>
                            : render_iterative_by_value_10<kExperimentDepth>;
    apply_carveout_override(kernel);
    kernel<<<paper_grid(job.width, job.height), paper_block()>>>(scene_.view(), job);
    RAYLAB_CUDA_CHECK_LAUNCH("render_iterative");
  }

  SceneArgument argument_ = SceneArgument::Pointer;
};

}  // namespace

void register_cuda_iterative(Registry& registry) {
  registry.add({"cuda-iterative",
                "the paper's CUDA iterative: ray tree in fixed arrays (1 << depth), two phases",
                Device::Cuda, "fp32", ~0u, kIterativeMaxDepth,
                [] { return std::make_unique<CudaIterative>(); }});
}

}  // namespace raylab
