#include "renderers/scene/bvh_build.h"

#include "renderers/core/bvh_box.h"

#include <algorithm>
#include <chrono>
#include <cmath>
#include <limits>

namespace raylab {
namespace {

constexpr uint32_t kBins = 16;
constexpr uint32_t kMaxLeafSize = 4;
constexpr uint32_t kParallelFrom = 1u << 16;  // primitives; below, a serial build

struct Box {
  float lo[3] = {std::numeric_limits<float>::infinity(), std::numeric_limits<float>::infinity(),
                 std::numeric_limits<float>::infinity()};
  float hi[3] = {-std::numeric_limits<float>::infinity(), -std::numeric_limits<float>::infinity(),
                 -std::numeric_limits<float>::infinity()};

  void grow(const Box& b) {
    for (int a = 0; a < 3; ++a) {
      lo[a] = std::min(lo[a], b.lo[a]);
      hi[a] = std::max(hi[a], b.hi[a]);
    }
  }
  void grow(const float* p) {
    for (int a = 0; a < 3; ++a) {
      lo[a] = std::min(lo[a], p[a]);
      hi[a] = std::max(hi[a], p[a]);
    }
  }
  bool empty() const { return lo[0] > hi[0]; }
  // Half the surface area: only ratios matter.
  double half_area() const {
    if (empty()) return 0;
    const double dx = double(hi[0]) - lo[0], dy = double(hi[1]) - lo[1], dz = double(hi[2]) - lo[2];
    return dx * dy + dy * dz + dz * dx;
  }
};

struct Prim {
  Box box;
  float centre[3];
};

struct Bin {
  Box box, centres;
  uint32_t count = 0;
};

// Split of a range in two, children's boxes and centroid boxes included.
struct Split {
  Box left, right, left_centres, right_centres;
};

// A subtree left for later: built on its own (in parallel with the others) into its own node
// array, then appended. The result is the same tree as a serial build, in a different order.
struct Subtree {
  uint32_t node, begin, end, depth;
  Box box, centres;
};

class Builder {
 public:
  Builder(std::vector<Prim>& prims, std::vector<uint32_t>& order, std::vector<BvhNode>& nodes)
      : prims_(prims), order_(order), nodes_(nodes) {}

  uint32_t max_depth = 0, leaves = 0;
  // When set, ranges of at most defer_at primitives are recorded here instead of built.
  std::vector<Subtree>* deferred = nullptr;
  uint32_t defer_at = 0;

  void build(uint32_t node, uint32_t begin, uint32_t end, const Box& box, const Box& centres,
             uint32_t depth) {
    BvhNode& n = nodes_[node];
    n.lo = {box.lo[0], box.lo[1], box.lo[2]};
    n.hi = {box.hi[0], box.hi[1], box.hi[2]};
    const uint32_t count = end - begin;
    if (deferred && count <= defer_at) {
      deferred->push_back({node, begin, end, depth, box, centres});
      return;
    }

    Split split;
    uint32_t mid = begin;
    bool have_split = false;
    if (count > 1) {
      const bool depth_bound = depth + median_levels(count) >= kBvhMaxDepth;
      if (!depth_bound) have_split = sah_split(begin, end, box, centres, count, &mid, &split);
      if (!have_split && count > kMaxLeafSize) {
        median_split(begin, end, centres, &mid, &split);
        have_split = true;
      }
    }
    if (!have_split) {
      n.first = begin;
      n.count = count;
      max_depth = std::max(max_depth, depth);
      ++leaves;
      return;
    }
    const uint32_t left = uint32_t(nodes_.size());
    nodes_.emplace_back();
    nodes_.emplace_back();
    nodes_[node].first = left;  // n may dangle after emplace_back
    nodes_[node].count = 0;
    build(left, begin, mid, split.left, split.left_centres, depth + 1);
    build(left + 1, mid, end, split.right, split.right_centres, depth + 1);
  }

 private:
  // Levels of median splits until every leaf has at most kMaxLeafSize primitives.
  static uint32_t median_levels(uint32_t count) {
    uint32_t levels = 0;
    while (count > kMaxLeafSize) {
      count = (count + 1) / 2;
      ++levels;
    }
    return levels;
  }

  static uint32_t bin_of(float c, float lo, float scale) {
    const int b = int((c - lo) * scale);
    return uint32_t(std::clamp(b, 0, int(kBins) - 1));
  }

  // Binned SAH over all three axes. False when no split is worth it (count <= kMaxLeafSize and
  // a leaf is cheaper) or possible (every centroid in one bin on every axis).
  bool sah_split(uint32_t begin, uint32_t end, const Box& box, const Box& centres, uint32_t count,
                 uint32_t* mid, Split* out) {
    Bin bins[3][kBins];
    float scale[3];
    for (int a = 0; a < 3; ++a) {
      const float extent = centres.hi[a] - centres.lo[a];
      scale[a] = extent > 0 ? float(kBins) / extent : 0.0f;
      if (!std::isfinite(scale[a])) scale[a] = 0.0f;  // a denormal extent: treat as a point
    }
    for (uint32_t i = begin; i < end; ++i) {
      const Prim& p = prims_[order_[i]];
      for (int a = 0; a < 3; ++a) {
        Bin& b = bins[a][bin_of(p.centre[a], centres.lo[a], scale[a])];
        b.box.grow(p.box);
        b.centres.grow(p.centre);
        ++b.count;
      }
    }
    // Cost in units of one primitive test, relative to the node's area; a traversal step costs 1.
    const double area = box.half_area();
    double best_cost = std::numeric_limits<double>::infinity();
    int best_axis = -1;
    uint32_t best_bin = 0;
    for (int a = 0; a < 3; ++a) {
      if (scale[a] == 0) continue;
      double right_area[kBins];
      uint32_t right_count[kBins];
      Box acc;
      uint32_t n = 0;
      for (uint32_t b = kBins - 1; b > 0; --b) {
        acc.grow(bins[a][b].box);
        n += bins[a][b].count;
        right_area[b] = acc.half_area();
        right_count[b] = n;
      }
      acc = Box();
      n = 0;
      for (uint32_t b = 1; b < kBins; ++b) {
        acc.grow(bins[a][b - 1].box);
        n += bins[a][b - 1].count;
        if (n == 0 || right_count[b] == 0) continue;
        const double cost =
            1.0 + (acc.half_area() * n + right_area[b] * right_count[b]) / (area > 0 ? area : 1);
        if (cost < best_cost) {
          best_cost = cost;
          best_axis = a;
          best_bin = b;
        }
      }
    }
    if (best_axis < 0) return false;
    if (count <= kMaxLeafSize && best_cost >= double(count)) return false;
    const int a = best_axis;
    for (uint32_t b = 0; b < kBins; ++b) {
      Bin& bin = bins[a][b];
      if (bin.count == 0) continue;
      (b < best_bin ? out->left : out->right).grow(bin.box);
      (b < best_bin ? out->left_centres : out->right_centres).grow(bin.centres);
    }
    const float lo = centres.lo[a], s = scale[a];
    const auto first_right =
        std::partition(order_.begin() + begin, order_.begin() + end,
                       [&](uint32_t i) { return bin_of(prims_[i].centre[a], lo, s) < best_bin; });
    *mid = uint32_t(first_right - order_.begin());
    return true;
  }

  // Halves by centroid along the widest centroid axis (ties broken by primitive id, so the
  // result is deterministic even when every centroid coincides).
  void median_split(uint32_t begin, uint32_t end, const Box& centres, uint32_t* mid, Split* out) {
    int a = 0;
    for (int k = 1; k < 3; ++k)
      if (centres.hi[k] - centres.lo[k] > centres.hi[a] - centres.lo[a]) a = k;
    *mid = begin + (end - begin) / 2;
    std::nth_element(order_.begin() + begin, order_.begin() + *mid, order_.begin() + end,
                     [&](uint32_t i, uint32_t j) {
                       const float ci = prims_[i].centre[a], cj = prims_[j].centre[a];
                       return ci < cj || (ci == cj && i < j);
                     });
    for (uint32_t i = begin; i < end; ++i) {
      const Prim& p = prims_[order_[i]];
      (i < *mid ? out->left : out->right).grow(p.box);
      (i < *mid ? out->left_centres : out->right_centres).grow(p.centre);
    }
  }

  std::vector<Prim>& prims_;
  std::vector<uint32_t>& order_;
  std::vector<BvhNode>& nodes_;
};

}  // namespace

void primitive_box(const Scene& scene, uint32_t prim, Vec3f* lo, Vec3f* hi) {
  // Only the geometry: Scene::view() would also derive the features, O(materials) a call.
  SceneView geometry;
  geometry.spheres = scene.spheres.data();
  geometry.sphere_count = uint32_t(scene.spheres.size());
  geometry.vertices = scene.vertices.data();
  geometry.triangles = scene.triangles.data();
  padded_primitive_box(geometry, prim, lo, hi);
}

Bvh build_bvh(const Scene& scene) {
  const auto start = std::chrono::steady_clock::now();
  Bvh bvh;
  const uint32_t count = uint32_t(scene.spheres.size() + scene.triangles.size());
  if (count > 0) {
    std::vector<Prim> prims(count);
    Box box, centres;
    const SceneView view = scene.view();  // once: it derives the features
#pragma omp parallel for schedule(static)
    for (int64_t i = 0; i < int64_t(count); ++i) {
      Vec3f lo, hi;
      padded_primitive_box(view, uint32_t(i), &lo, &hi);
      Prim& p = prims[size_t(i)];
      p.box.lo[0] = lo.x;
      p.box.lo[1] = lo.y;
      p.box.lo[2] = lo.z;
      p.box.hi[0] = hi.x;
      p.box.hi[1] = hi.y;
      p.box.hi[2] = hi.z;
      for (int a = 0; a < 3; ++a) p.centre[a] = 0.5f * p.box.lo[a] + 0.5f * p.box.hi[a];
    }
    for (const Prim& p : prims) {
      box.grow(p.box);
      centres.grow(p.centre);
    }
    bvh.prims.resize(count);
    for (uint32_t i = 0; i < count; ++i) bvh.prims[i] = i;
    bvh.nodes.reserve(2 * size_t(count));
    bvh.nodes.emplace_back();
    Builder builder(prims, bvh.prims, bvh.nodes);
    // Large scenes: the top of the tree serially, then its subtrees of at most 1/32 of the
    // primitives on every core (disjoint ranges of the index list), appended in order.
    std::vector<Subtree> subtrees;
    if (count >= kParallelFrom) {
      builder.deferred = &subtrees;
      builder.defer_at = count / 32;
    }
    builder.build(0, 0, count, box, centres, 0);
    uint32_t depth = builder.max_depth, leaves = builder.leaves;
    std::vector<std::vector<BvhNode>> built(subtrees.size());
    std::vector<uint32_t> sub_depth(subtrees.size()), sub_leaves(subtrees.size());
#pragma omp parallel for schedule(dynamic, 1)
    for (int64_t i = 0; i < int64_t(subtrees.size()); ++i) {
      const Subtree& t = subtrees[size_t(i)];
      std::vector<BvhNode>& local = built[size_t(i)];
      local.reserve(2 * size_t(t.end - t.begin));
      local.emplace_back();
      Builder sub(prims, bvh.prims, local);
      sub.build(0, t.begin, t.end, t.box, t.centres, t.depth);
      sub_depth[size_t(i)] = sub.max_depth;
      sub_leaves[size_t(i)] = sub.leaves;
    }
    for (size_t i = 0; i < subtrees.size(); ++i) {
      // Local node j > 0 goes to offset + j - 1; the local root fills the slot its parent reserved.
      const uint32_t offset = uint32_t(bvh.nodes.size());
      const auto relocate = [&](BvhNode n) {
        if (n.count == 0) n.first = offset + n.first - 1;
        return n;
      };
      bvh.nodes[subtrees[i].node] = relocate(built[i][0]);
      for (size_t j = 1; j < built[i].size(); ++j) bvh.nodes.push_back(relocate(built[i][j]));
      depth = std::max(depth, sub_depth[i]);
      leaves += sub_leaves[i];
      std::vector<BvhNode>().swap(built[i]);
    }
    bvh.depth = depth;
    bvh.leaf_count = leaves;
    bvh.nodes.shrink_to_fit();
  }
  bvh.build_ms =
      std::chrono::duration<double, std::milli>(std::chrono::steady_clock::now() - start).count();
  return bvh;
}

}  // namespace raylab
