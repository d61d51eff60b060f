// cuda-shared: the paper's section 6. At the start of each block the whole scene is copied into
// dynamic shared memory, by one thread per block as the paper did, and every ray reads it from
// there. A scene larger than the device's shared memory per block is refused with the sizes.
#include "renderers/cuda/carveout_override.h"
#include "renderers/cuda/paper_kernels.cuh"
#include "renderers/cuda/recursion_stack.h"
#include "renderers/registry.h"

namespace raylab {
namespace {

// Byte offsets of each array in the block's shared buffer, 16-byte aligned so the sphere
// records keep their vector loads.
struct SharedLayout {
  uint32_t spheres, sphere_material, vertices, triangles, triangle_material, materials, lights;
  uint32_t total;
};

constexpr uint32_t align16(uint32_t n) {
  return (n + 15u) & ~15u;
}

SharedLayout shared_layout(const SceneView& s) {
  SharedLayout l{};
  uint32_t at = 0;
  auto place = [&at](uint32_t bytes) {
    const uint32_t offset = at;
    at = align16(at + bytes);
    return offset;
  };
  l.spheres = place(s.sphere_count * sizeof(Vec4f));
  l.sphere_material = place(s.sphere_count * sizeof(uint32_t));
  l.vertices = place(s.vertex_count * sizeof(Vec3f));
  l.triangles = place(s.triangle_count * sizeof(Vec3u));
  l.triangle_material = place(s.triangle_count * sizeof(uint32_t));
  l.materials = place(s.material_count * sizeof(Material));
  l.lights = place(s.light_count * sizeof(Light));
  l.total = at;
  return l;
}

template <typename T>
__device__ void copy_array(T* to, const T* from, uint32_t count) {
  for (uint32_t i = 0; i < count; ++i) to[i] = from[i];
}

__global__ void render_shared(SceneView global_scene, SharedLayout layout, PixelJob job) {
  extern __shared__ __align__(16) unsigned char shared_scene[];
  SceneView scene = global_scene;
  scene.spheres = reinterpret_cast<const Vec4f*>(shared_scene + layout.spheres);
  scene.sphere_material = reinterpret_cast<const uint32_t*>(shared_scene + layout.sphere_material);
  scene.vertices = reinterpret_cast<const Vec3f*>(shared_scene + layout.vertices);
  scene.triangles = reinterpret_cast<const Vec3u*>(shared_scene + layout.triangles);
  scene.triangle_material =
      reinterpret_cast<const uint32_t*>(shared_scene + layout.triangle_material);
  scene.materials = reinterpret_cast<const Material*>(shared_scene + layout.materials);
  scene.lights = reinterpret_cast<const Light*>(shared_scene + layout.lights);
  if (threadIdx.x == 0 && threadIdx.y == 0) {
    // One thread copies everything, as in the paper (section 6): the rest of the block waits.
    copy_array(const_cast<Vec4f*>(scene.spheres), global_scene.spheres, scene.sphere_count);
    copy_array(const_cast<uint32_t*>(scene.sphere_material), global_scene.sphere_material,
               scene.sphere_count);
    copy_array(const_cast<Vec3f*>(scene.vertices), global_scene.vertices, scene.vertex_count);
    copy_array(const_cast<Vec3u*>(scene.triangles), global_scene.triangles, scene.triangle_count);
    copy_array(const_cast<uint32_t*>(scene.triangle_material), global_scene.triangle_material,
               scene.triangle_count);
    copy_array(const_cast<Material*>(scene.materials), global_scene.materials,
               scene.material_count);
    copy_array(const_cast<Light*>(scene.lights), global_scene.lights, scene.light_count);
  }
  __syncthreads();

  const uint32_t x = blockIdx.x * blockDim.x + threadIdx.x;
  const uint32_t y = blockIdx.y * blockDim.y + threadIdx.y;
  if (x >= job.width || y >= job.height) return;
  uint64_t rays = 0;
  const Vec3f c = render_pixel<Fp32>(scene, job.width, job.height, x, y, job.spp, job.max_depth,
                                     job.seed, &rays);
  job.framebuffer[size_t(y) * job.width + x] = {c.x, c.y, c.z};
  add_rays(job.ray_counter, rays);
}

class CudaShared final : public CudaRenderer {
 public:
  CudaShared() : CudaRenderer("cuda-shared") {}

 private:
  void prepare_variant(const Scene& /*scene*/) override {
    layout_ = shared_layout(scene_.view());
    int device = 0, limit = 0;
    RAYLAB_CUDA_CHECK(cudaGetDevice(&device));
    RAYLAB_CUDA_CHECK(
        cudaDeviceGetAttribute(&limit, cudaDevAttrMaxSharedMemoryPerBlockOptin, device));
    if (layout_.total > uint32_t(limit))
      throw UnsupportedScene("cuda-shared: the scene needs " + std::to_string(layout_.total) +
                             " bytes of shared memory per block (" +
                             std::to_string(scene_.view().sphere_count) + " spheres, " +
                             std::to_string(scene_.view().triangle_count) + " triangles, " +
                             std::to_string(scene_.view().material_count) +
                             " materials), the device allows " + std::to_string(limit));
    RAYLAB_CUDA_CHECK(cudaFuncSetAttribute(
        render_shared, cudaFuncAttributeMaxDynamicSharedMemorySize, int(layout_.total)));
    set_recursion_stack(name_, settings_.max_depth, render_shared);
    apply_carveout_override(render_shared);
  }
  void launch() override {
    render_shared<<<paper_grid(width_, height_), paper_block(), layout_.total>>>(
        scene_.view(), layout_, pixel_job());
    RAYLAB_CUDA_CHECK_LAUNCH("render_shared");
  }

  SharedLayout layout_{};
};

}  // namespace

void register_cuda_shared(Registry& registry) {
  registry.add({"cuda-shared",
                "the paper's CUDA shared memory: scene copied to shared memory per block",
                Device::Cuda, "fp32", ~0u, kMaxRecursiveDepth,
                [] { return std::make_unique<CudaShared>(); }});
}

}  // namespace raylab
