// The GPU LBVH build (lbvh_build.h): the steps of renderers/core/lbvh.h as kernels, with the
// same inputs as the host driver (renderers/scene/lbvh_build.cpp), so both build the same tree:
//   1. padded primitive boxes (bvh_box.h) and the bounds of their centres, reduced per warp and
//      then with atomics on order-preserving integers; then the bounds of the centres the
//      Morton grid spans, those of all but the large primitives (lbvh.h);
//   2. 31-bit keys: the Morton code of each centre (lbvh_morton30) and the large-primitive bit;
//   3. cub's radix sort of (code, primitive) pairs: stable, so equal codes keep primitive order,
//      as the host's sort of (code << 32 | id) keys does;
//   4. one thread per internal node: lbvh_internal_node + lbvh_write_node;
//   5. one thread per node slot that is a leaf: lbvh_refit_upwards, with an atomic counter per
//      node.
//   6. with leaves of more than one primitive, one thread per internal node:
//      lbvh_leaf_over_small_range.
// Unlike the host driver it does not cut the tree at kBvhMaxDepth: cuda-bvh traverses with a
// stack of kLbvhStackSize, deeper than any radix tree over 62 key bits.
#include <cub/device/device_radix_sort.cuh>

#include <stdexcept>
#include <string>

#include "profiling/nvtx.h"
#include "renderers/core/bvh_box.h"
#include "renderers/core/lbvh.h"
#include "renderers/cuda/cuda_check.h"
#include "renderers/cuda/lbvh_build.h"

namespace raylab {
namespace {

constexpr uint32_t kThreads = 256;

uint32_t blocks_for(uint32_t n) {
  return (n + kThreads - 1) / kThreads;
}

// Floats as unsigned integers in the same order, so atomicMin/atomicMax order floats.
__device__ uint32_t ordered_bits(float f) {
  const uint32_t b = __float_as_uint(f);
  return (b & 0x80000000u) ? ~b : (b | 0x80000000u);
}
__device__ float from_ordered_bits(uint32_t u) {
  return __uint_as_float((u & 0x80000000u) ? (u & 0x7fffffffu) : ~u);
}

struct CentreBounds {
  uint32_t lo[3], hi[3];  // ordered_bits
};

__device__ Vec3f centre_of(const Vec3f& lo, const Vec3f& hi) {
  return Vec3f(0.5f * lo.x + 0.5f * hi.x, 0.5f * lo.y + 0.5f * hi.y, 0.5f * lo.z + 0.5f * hi.z);
}

// Adds the centre of each thread that has one (`has`) to *bounds: reduced across the warp, then
// one atomic per axis and warp. Every thread of the warp calls it.
__device__ void add_centre(bool has, const Vec3f& c, CentreBounds* bounds) {
  uint32_t lo[3] = {0xffffffffu, 0xffffffffu, 0xffffffffu}, hi[3] = {0, 0, 0};
  if (has) {
    lo[0] = hi[0] = ordered_bits(c.x);
    lo[1] = hi[1] = ordered_bits(c.y);
    lo[2] = hi[2] = ordered_bits(c.z);
  }
  for (int a = 0; a < 3; ++a) {
    lo[a] = __reduce_min_sync(0xffffffffu, lo[a]);
    hi[a] = __reduce_max_sync(0xffffffffu, hi[a]);
  }
  if (threadIdx.x % 32 == 0)
    for (int a = 0; a < 3; ++a) {
      atomicMin(&bounds->lo[a], lo[a]);
      atomicMax(&bounds->hi[a], hi[a]);
    }
}

__global__ void primitive_boxes(SceneView scene, uint32_t n, Vec3f* box_lo, Vec3f* box_hi,
                                CentreBounds* bounds) {
  const uint32_t i = blockIdx.x * blockDim.x + threadIdx.x;
  Vec3f a, b;
  if (i < n) {
    padded_primitive_box(scene, i, &a, &b);
    box_lo[i] = a;
    box_hi[i] = b;
  }
  add_centre(i < n, centre_of(a, b), bounds);
}

__device__ Vec3f bounds_lo(const CentreBounds& b) {
  return Vec3f(from_ordered_bits(b.lo[0]), from_ordered_bits(b.lo[1]), from_ordered_bits(b.lo[2]));
}
__device__ Vec3f bounds_hi(const CentreBounds& b) {
  return Vec3f(from_ordered_bits(b.hi[0]), from_ordered_bits(b.hi[1]), from_ordered_bits(b.hi[2]));
}

// The bounds of the centres of the primitives that are not large (lbvh.h), into *grid: what the
// Morton grid spans. Left empty (lo above hi) when every primitive is large.
__global__ void grid_bounds(const Vec3f* box_lo, const Vec3f* box_hi, uint32_t n,
                            const CentreBounds* all, CentreBounds* grid) {
  const uint32_t i = blockIdx.x * blockDim.x + threadIdx.x;
  Vec3f a, b;
  bool small = false;
  if (i < n) {
    a = box_lo[i];
    b = box_hi[i];
    small = !(lbvh_extent(a, b) > lbvh_large_threshold(bounds_lo(*all), bounds_hi(*all)));
  }
  add_centre(small, centre_of(a, b), grid);
}

// 1024 cells over the extent, or 0 for a flat axis: the host driver's cell_scale.
__device__ float cell_scale(float lo, float hi) {
  const float extent = hi - lo;
  const float scale = extent > 0 ? 1024.0f / extent : 0.0f;
  return isfinite(scale) ? scale : 0.0f;
}

__global__ void morton_codes(const Vec3f* box_lo, const Vec3f* box_hi, uint32_t n,
                             const CentreBounds* all, const CentreBounds* grid, uint32_t* codes,
                             uint32_t* ids) {
  const uint32_t i = blockIdx.x * blockDim.x + threadIdx.x;
  if (i >= n) return;
  // The grid's bounds, or every centre's when every primitive is large (as the host driver).
  const bool empty = grid->lo[0] > grid->hi[0];
  const Vec3f lo = bounds_lo(empty ? *all : *grid), hi = bounds_hi(empty ? *all : *grid);
  const Vec3f scale(cell_scale(lo.x, hi.x), cell_scale(lo.y, hi.y), cell_scale(lo.z, hi.z));
  const bool large =
      lbvh_extent(box_lo[i], box_hi[i]) > lbvh_large_threshold(bounds_lo(*all), bounds_hi(*all));
  codes[i] = lbvh_key(lbvh_morton30(centre_of(box_lo[i], box_hi[i]), lo, scale), large);
  ids[i] = i;
}

__global__ void internal_nodes(const uint32_t* codes, uint32_t n, const uint32_t* sorted_prims,
                               const Vec3f* box_lo, const Vec3f* box_hi, BvhNode* nodes,
                               uint32_t* parents) {
  const uint32_t i = blockIdx.x * blockDim.x + threadIdx.x;
  if (i >= n - 1) return;
  lbvh_write_node(i, lbvh_internal_node(codes, n, i), sorted_prims, box_lo, box_hi, nodes, parents);
}

// lbvh_refit_upwards' memory operations across threads (lbvh.h, LbvhSerialSync).
struct LbvhDeviceSync {
  __device__ uint32_t arrive(uint32_t* counter) const {
    __threadfence();  // this thread's boxes before the count that lets the sibling read them
    const uint32_t before = atomicAdd(counter, 1u);
    __threadfence();
    return before;
  }
  __device__ BvhNode load(const BvhNode* node) const {
    // Written by another SM: through L2, never a stale L1 line.
    const float4* p = reinterpret_cast<const float4*>(node);
    return node_from_halves(__ldcg(p), __ldcg(p + 1));
  }
};

__global__ void refit(uint32_t slots, BvhNode* nodes, const uint32_t* parents, uint32_t* counters) {
  const uint32_t slot = blockIdx.x * blockDim.x + threadIdx.x;
  if (slot >= slots || nodes[slot].count == 0) return;
  lbvh_refit_upwards(slot, nodes, parents, counters, LbvhDeviceSync{});
}

__global__ void small_leaves(const uint32_t* codes, uint32_t n, uint32_t max_leaf, BvhNode* nodes) {
  const uint32_t i = blockIdx.x * blockDim.x + threadIdx.x;
  if (i >= n - 1) return;
  lbvh_leaf_over_small_range(i, lbvh_internal_node(codes, n, i), max_leaf, nodes);
}

__global__ void single_leaf(const Vec3f* box_lo, const Vec3f* box_hi, BvhNode* nodes) {
  BvhNode leaf;
  leaf.lo = box_lo[0];
  leaf.hi = box_hi[0];
  leaf.first = 0;
  leaf.count = 1;
  nodes[0] = leaf;
}

}  // namespace

void build_lbvh_on_gpu(const SceneView& scene, DeviceBvh* out, uint32_t max_leaf) {
  NvtxRange range("lbvh build (gpu)");
  if (max_leaf < 1 || max_leaf > kLbvhMaxLeafSize)
    throw std::invalid_argument("build_lbvh_on_gpu: leaves of 1 to " +
                                std::to_string(kLbvhMaxLeafSize) + " primitives, not " +
                                std::to_string(max_leaf));
  const uint32_t n = scene.sphere_count + scene.triangle_count;
  out->node_count = n == 0 ? 0 : 2 * n - 1;
  out->build_ms = 0;
  out->nodes.allocate(out->node_count);
  out->prims.allocate(n);
  if (n == 0) return;

  DeviceBuffer<Vec3f> box_lo(n), box_hi(n);
  DeviceBuffer<CentreBounds> bounds(1), grid(1);
  DeviceBuffer<uint32_t> codes(n), codes_sorted(n), ids(n), parents(out->node_count),
      counters(out->node_count);
  size_t sort_bytes = 0;
  RAYLAB_CUDA_CHECK(cub::DeviceRadixSort::SortPairs(nullptr, sort_bytes, codes.get(),
                                                    codes_sorted.get(), ids.get(), out->prims.get(),
                                                    int(n), 0, kLbvhKeyBits));
  DeviceBuffer<unsigned char> sort_temp(sort_bytes);
  const CentreBounds empty{{0xffffffffu, 0xffffffffu, 0xffffffffu}, {0, 0, 0}};
  RAYLAB_CUDA_CHECK(cudaMemcpy(bounds.get(), &empty, sizeof(empty), cudaMemcpyHostToDevice));
  RAYLAB_CUDA_CHECK(cudaMemcpy(grid.get(), &empty, sizeof(empty), cudaMemcpyHostToDevice));
  RAYLAB_CUDA_CHECK(cudaMemset(counters.get(), 0, counters.bytes()));

  cudaEvent_t start, stop;
  RAYLAB_CUDA_CHECK(cudaEventCreate(&start));
  RAYLAB_CUDA_CHECK(cudaEventCreate(&stop));
  RAYLAB_CUDA_CHECK(cudaEventRecord(start));
  primitive_boxes<<<blocks_for(n), kThreads>>>(scene, n, box_lo.get(), box_hi.get(), bounds.get());
  RAYLAB_CUDA_CHECK_LAUNCH("lbvh primitive_boxes");
  if (n == 1) {
    RAYLAB_CUDA_CHECK(cudaMemset(out->prims.get(), 0, sizeof(uint32_t)));
    single_leaf<<<1, 1>>>(box_lo.get(), box_hi.get(), out->nodes.get());
    RAYLAB_CUDA_CHECK_LAUNCH("lbvh single_leaf");
  } else {
    grid_bounds<<<blocks_for(n), kThreads>>>(box_lo.get(), box_hi.get(), n, bounds.get(),
                                             grid.get());
    RAYLAB_CUDA_CHECK_LAUNCH("lbvh grid_bounds");
    morton_codes<<<blocks_for(n), kThreads>>>(box_lo.get(), box_hi.get(), n, bounds.get(),
                                              grid.get(), codes.get(), ids.get());
    RAYLAB_CUDA_CHECK_LAUNCH("lbvh morton_codes");
    RAYLAB_CUDA_CHECK(cub::DeviceRadixSort::SortPairs(sort_temp.get(), sort_bytes, codes.get(),
                                                      codes_sorted.get(), ids.get(),
                                                      out->prims.get(), int(n), 0, kLbvhKeyBits));
    internal_nodes<<<blocks_for(n - 1), kThreads>>>(codes_sorted.get(), n, out->prims.get(),
                                                    box_lo.get(), box_hi.get(), out->nodes.get(),
                                                    parents.get());
    RAYLAB_CUDA_CHECK_LAUNCH("lbvh internal_nodes");
    refit<<<blocks_for(out->node_count), kThreads>>>(out->node_count, out->nodes.get(),
                                                     parents.get(), counters.get());
    RAYLAB_CUDA_CHECK_LAUNCH("lbvh refit");
    if (max_leaf > 1) {
      small_leaves<<<blocks_for(n - 1), kThreads>>>(codes_sorted.get(), n, max_leaf,
                                                    out->nodes.get());
      RAYLAB_CUDA_CHECK_LAUNCH("lbvh small_leaves");
    }
  }
  RAYLAB_CUDA_CHECK(cudaEventRecord(stop));
  RAYLAB_CUDA_CHECK(cudaEventSynchronize(stop));
  float ms = 0;
  RAYLAB_CUDA_CHECK(cudaEventElapsedTime(&ms, start, stop));
  out->build_ms = ms;
  cudaEventDestroy(start);
  cudaEventDestroy(stop);
}

}  // namespace raylab
