#include "renderers/cpu/bvh4_build.h"

#include <chrono>
#include <limits>
#include <stdexcept>
#include <string>

namespace raylab {
namespace {

double half_area(const BvhNode& n) {
  const double dx = double(n.hi.x) - n.lo.x, dy = double(n.hi.y) - n.lo.y,
               dz = double(n.hi.z) - n.lo.z;
  return dx * dy + dy * dz + dz * dx;
}

template <uint32_t W>
class Collapser {
 public:
  using Node = BvhWideNode<W>;
  Collapser(const Bvh& binary, std::vector<Node>& out) : in_(binary), out_(out) {}
  uint32_t depth = 0, leaf_count = 0;

  // The W-wide node for binary node `b`'s subtree (at wide depth `level`); returns its index.
  uint32_t collapse(uint32_t b, uint32_t level) {
    uint32_t slots[W];
    uint32_t count = 0;
    const BvhNode& root = in_.nodes[b];
    if (root.count > 0) {
      slots[count++] = b;  // a leaf root: one child
    } else {
      slots[count++] = root.first;
      slots[count++] = root.first + 1;
    }
    while (count < W) {
      int widest = -1;
      double area = -1;
      for (uint32_t k = 0; k < count; ++k) {
        const BvhNode& n = in_.nodes[slots[k]];
        if (n.count == 0 && half_area(n) > area) {
          area = half_area(n);
          widest = int(k);
        }
      }
      if (widest < 0) break;
      // Its two children take its place, in order.
      const uint32_t first = in_.nodes[slots[widest]].first;
      for (uint32_t k = count; k > uint32_t(widest) + 1; --k) slots[k] = slots[k - 1];
      slots[widest] = first;
      slots[widest + 1] = first + 1;
      ++count;
    }
    const uint32_t index = uint32_t(out_.size());
    out_.emplace_back();
    Node node;
    const float inf = std::numeric_limits<float>::infinity();
    for (uint32_t k = 0; k < W; ++k) {
      for (uint32_t a = 0; a < 3; ++a) {
        node.bounds[2 * a][k] = inf;
        node.bounds[2 * a + 1][k] = -inf;
      }
      node.child[k] = 0;
    }
    node.mask = 0;
    for (uint32_t k = 0; k < count; ++k) {
      const BvhNode& c = in_.nodes[slots[k]];
      node.bounds[0][k] = c.lo.x;
      node.bounds[1][k] = c.hi.x;
      node.bounds[2][k] = c.lo.y;
      node.bounds[3][k] = c.hi.y;
      node.bounds[4][k] = c.lo.z;
      node.bounds[5][k] = c.hi.z;
      node.mask |= 1u << k;
      if (c.count > 0) {
        if (c.count > kBvh4MaxLeafCount || c.first > kBvh4MaxLeafFirst)
          throw std::invalid_argument("collapse_bvh4: a leaf of " + std::to_string(c.count) +
                                      " primitives from " + std::to_string(c.first) +
                                      " does not fit a 4-wide child reference");
        node.child[k] = bvh4_leaf_ref(c.first, c.count);
        ++leaf_count;
        if (level + 1 > depth) depth = level + 1;
      } else {
        node.child[k] = collapse(slots[k], level + 1);
      }
    }
    out_[index] = node;
    return index;
  }

 private:
  const Bvh& in_;
  std::vector<Node>& out_;
};

}  // namespace

bool cpu_has_avx2() {
  return __builtin_cpu_supports("avx2");
}

Bvh4 collapse_bvh4(const Bvh& binary, bool eight) {
  const auto start = std::chrono::steady_clock::now();
  if (binary.depth > kBvhMaxDepth)
    throw std::invalid_argument("collapse_bvh4: a binary tree " + std::to_string(binary.depth) +
                                " levels deep is deeper than the traversal stack allows (" +
                                std::to_string(kBvhMaxDepth) + ")");
  Bvh4 out;
  out.binary_nodes = uint32_t(binary.nodes.size());
  out.prims = binary.prims;
  if (!binary.nodes.empty()) {
    out.nodes.reserve(binary.nodes.size() / 2 + 1);
    Collapser<4> four(binary, out.nodes);
    four.collapse(0, 0);
    out.nodes.shrink_to_fit();
    out.depth = four.depth;
    out.leaf_count = four.leaf_count;
    if (eight) {
      out.nodes8.reserve(binary.nodes.size() / 2 + 1);
      Collapser<8> wide(binary, out.nodes8);
      wide.collapse(0, 0);
      out.nodes8.shrink_to_fit();
      out.depth8 = wide.depth;
    }
  }
  out.collapse_ms =
      std::chrono::duration<double, std::milli>(std::chrono::steady_clock::now() - start).count();
  return out;
}

Bvh4 build_bvh4(const Scene& scene, bool eight) {
  const Bvh binary = build_bvh(scene);
  Bvh4 out = collapse_bvh4(binary, eight);
  out.build_ms = binary.build_ms + out.collapse_ms;
  return out;
}

}  // namespace raylab
