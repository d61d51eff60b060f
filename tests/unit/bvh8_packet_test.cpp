// Packets over the 8-wide tree (renderers/cpu/bvh8_packet.h) against single rays, lane by lane:
// the SIMD sphere test against intersect_sphere (the answer and t to the bit, both queries, rays
// from on, inside and near the sphere); the packet's box test against BvhRay<float>::hits; the
// beam's test (packet_beam.h) conservative for every lane; the packet's closest hit (t and
// primitive, exactly) and occlusion against Bvh4AccelT's single-ray queries on random scenes, the
// shipped and hard ones, with rays from one origin (a hit point's shadow rays), from many (a
// tile's neighbours), leaving surfaces, incoherent, and with one lane live; and the eight-wide
// light samples (area_light_samples8.h) against Tracer::light_sample.
#include <gtest/gtest.h>

#include <cmath>
#include <cstdio>
#include <cstring>
#include <limits>
#include <random>
#include <vector>

#include "renderers/core/tracer.h"
#include "renderers/cpu/area_light_samples8.h"
#include "renderers/cpu/bvh4_build.h"
#include "renderers/cpu/bvh8_packet.h"
#include "renderers/cpu/camera_rays8.h"
#include "renderers/scene/generator.h"
#include "tests/support/bvh_checks.h"

namespace raylab {
namespace {

using testing::file_scenes;
using testing::random_scene;

#define REQUIRE_AVX2() \
  if (!cpu_has_avx2()) GTEST_SKIP() << "no AVX2 on this CPU: no packets"

uint32_t bits_of(float v) {
  uint32_t b;
  std::memcpy(&b, &v, sizeof b);
  return b;
}

// The AVX2 functions under test through plain arguments, so the tests themselves, which run
// (and skip) on any CPU, hold no AVX2 code.
#pragma GCC push_options
#pragma GCC target("avx2")
template <Query Q>
uint32_t sphere_lanes(const Vec4f& s, const RayPacket8& pk, uint32_t lanes, uint32_t far_only,
                      const float* limits, float* t) {
  __m256 t_v = _mm256_setzero_ps();
  const uint32_t hits =
      sphere_packet_hits<Q>(s, pk, lanes, far_only, _mm256_loadu_ps(limits), &t_v);
  _mm256_storeu_ps(t, t_v);
  return hits;
}
uint32_t box_lanes(const Bvh8Node& n, uint32_t k, const RayPacket8& pk, float* entry) {
  __m256 e;
  const uint32_t hits = packet_box_hits(n, k, pk, _mm256_load_ps(pk.t_max), &e);
  _mm256_storeu_ps(entry, e);
  return hits;
}
// The beam's children, or false where the packet has no beam (mixed signs).
bool beam_children(const RayPacket8& pk, const Bvh8Node& n, uint32_t* in, bool* common,
                   float* entry) {
  PacketBeam beam;
  if (!beam.set(pk)) return false;
  __m256 e;
  *in = beam.common_origin ? beam.hits<true>(n, &e) : beam.hits<false>(n, &e);
  *common = beam.common_origin;
  _mm256_storeu_ps(entry, e);
  return true;
}
void philox_lanes(const uint32_t (&c)[4][8], uint32_t k0, uint32_t k1, uint32_t* r0, uint32_t* r1) {
  __m256i w0, w1;
  philox8(_mm256_loadu_si256(reinterpret_cast<const __m256i*>(c[0])),
          _mm256_loadu_si256(reinterpret_cast<const __m256i*>(c[1])),
          _mm256_loadu_si256(reinterpret_cast<const __m256i*>(c[2])),
          _mm256_loadu_si256(reinterpret_cast<const __m256i*>(c[3])), k0, k1, &w0, &w1);
  _mm256_storeu_si256(reinterpret_cast<__m256i*>(r0), w0);
  _mm256_storeu_si256(reinterpret_cast<__m256i*>(r1), w1);
}
#pragma GCC pop_options

// The packet of `rays` (up to 8) with their limits, lanes 0..n-1 set.
RayPacket8 packet_of(const std::vector<Ray<float>>& rays, const std::vector<float>& limits) {
  RayPacket8 pk{};
  for (size_t i = 0; i < rays.size(); ++i) pk.set(uint32_t(i), rays[i], limits[i]);
  return pk;
}

// Random rays around spheres of every scale: through them, grazing, from inside, from on their
// surface (spawned as the tracer spawns, inwards or outwards), far away and very near.
struct SphereRays {
  std::mt19937 rng{7};
  std::uniform_real_distribution<float> u{-1, 1};
  std::uniform_int_distribution<int> pick{0, 7};

  Vec4f sphere() {
    const float scales[] = {1e-4f, 1e-2f, 1, 100, 1e4f};
    const float r = scales[pick(rng) % 5] * (0.5f + std::abs(u(rng)));
    const float far = scales[pick(rng) % 5] * 10;
    return {u(rng) * far, u(rng) * far, u(rng) * far, r};
  }
  Vec3f direction() { return normalize(Vec3f(u(rng), u(rng), u(rng)) + Vec3f(0, 0, 1e-3f)); }
  // A ray of one of several kinds for `s`; *far_only where it leaves s inwards.
  Ray<float> ray(const Vec4f& s, bool* far_only) {
    const Vec3f c(s.x, s.y, s.z);
    Ray<float> r;
    *far_only = false;
    switch (pick(rng)) {
      case 0:  // from inside
        r.origin = c + direction() * (s.w * 0.9f * std::abs(u(rng)));
        r.dir = direction();
        break;
      case 1:
      case 2: {  // from on the surface, as a spawned ray leaves it (either way)
        Ray<float> in;
        in.origin = c + direction() * (s.w * 4);
        in.dir = normalize(c - in.origin + direction() * (s.w * 0.5f));
        Vec3f p = c + normalize(in.origin - c) * s.w;
        const Vec3f n = normalize(p - c);
        const bool inwards = pick(rng) % 2 == 0;
        r.dir = normalize(direction() + (inwards ? -n : n) * 1.5f);
        r.origin = offset_origin(p, inwards ? -n : n, s.w * 1e-6f);
        r.origin_prim = 0;
        r.origin_inside = inwards;
        *far_only = inwards;
        break;
      }
      case 3: {  // grazing
        const Vec3f d = direction();
        Vec3f side = normalize(cross(d, Vec3f(0.3f, 0.5f, 0.7f)));
        r.origin = c + side * (s.w * (1 + 1e-6f * u(rng))) - d * (s.w * 3);
        r.dir = d;
        break;
      }
      default:  // from anywhere, at the sphere or not
        r.origin = c + direction() * (s.w * (2 + 50 * std::abs(u(rng))));
        r.dir = pick(rng) % 2 ? normalize(c - r.origin + direction() * s.w) : direction();
    }
    return r;
  }
};

template <Query Q>
void expect_sphere_lanes_are_the_scalar_test() {
  SphereRays gen;
  uint64_t hits = 0, misses = 0;
  for (int trial = 0; trial < 40000; ++trial) {
    const Vec4f s = gen.sphere();
    std::vector<Ray<float>> rays;
    std::vector<float> limits;
    uint32_t far_only = 0;
    for (uint32_t lane = 0; lane < 8; ++lane) {
      bool far;
      rays.push_back(gen.ray(s, &far));
      if (far) far_only |= 1u << lane;
      limits.push_back(gen.pick(gen.rng) == 0 ? 3.0e38f : s.w * 10 * std::abs(gen.u(gen.rng)));
    }
    const RayPacket8 pk = packet_of(rays, limits);
    const uint32_t lanes = trial % 5 == 0 ? (1u << (trial % 8)) : kAllPacketLanes;
    float t[8];
    const uint32_t got = sphere_lanes<Q>(s, pk, lanes, far_only, limits.data(), t);
    for (uint32_t lane = 0; lane < 8; ++lane) {
      if (!((lanes >> lane) & 1u)) {
        ASSERT_FALSE((got >> lane) & 1u);
        continue;
      }
      float want_t = 0;
      const bool want =
          intersect_sphere<Fp32, Q>(s, rays[lane], (far_only >> lane) & 1u, limits[lane], &want_t);
      ASSERT_EQ(bool((got >> lane) & 1u), want) << "trial " << trial << " lane " << lane;
      if (want) {
        ASSERT_EQ(bits_of(t[lane]), bits_of(want_t)) << "trial " << trial << " lane " << lane;
        ++hits;
      } else {
        ++misses;
      }
    }
  }
  std::printf("[ packets  ] sphere test: %llu hits, %llu misses, every lane the scalar test's\n",
              (unsigned long long)hits, (unsigned long long)misses);
  EXPECT_GT(hits, 20000u);
  EXPECT_GT(misses, 20000u);
}

TEST(SpherePacket, ClosestLanesAreTheScalarTest) {
  REQUIRE_AVX2();
  expect_sphere_lanes_are_the_scalar_test<Query::Closest>();
}

TEST(SpherePacket, ShadowLanesAreTheScalarTest) {
  REQUIRE_AVX2();
  expect_sphere_lanes_are_the_scalar_test<Query::Shadow>();
}

// A random 8-wide node and a packet, for the box tests.
struct NodeAndPacket {
  Bvh8Node node;
  BvhNode boxes[8];
  std::vector<Ray<float>> rays;
  std::vector<float> limits;
};

NodeAndPacket random_node_and_packet(std::mt19937& rng, bool common_origin, float spread) {
  std::uniform_real_distribution<float> u(-1, 1), size(0, 3);
  std::uniform_int_distribution<int> pick(0, 9);
  const float scale = pick(rng) < 3 ? 1e4f : (pick(rng) < 5 ? 10.0f : 1e-2f);
  NodeAndPacket np;
  const Vec3f origin(u(rng) * scale, u(rng) * scale, u(rng) * scale);
  Vec3f base(u(rng), u(rng), u(rng));
  if (pick(rng) == 0) base.x = 0;  // along an axis plane
  for (uint32_t lane = 0; lane < 8; ++lane) {
    Ray<float> r;
    r.origin = common_origin ? origin : origin + Vec3f(u(rng), u(rng), u(rng)) * (scale * 0.01f);
    Vec3f d = base + Vec3f(u(rng), u(rng), u(rng)) * spread;
    if (d.x == 0 && d.y == 0 && d.z == 0) d.z = 1;
    r.dir = normalize(d);
    np.rays.push_back(r);
    np.limits.push_back(pick(rng) == 0 ? 3.0e38f : std::abs(u(rng)) * scale * 3);
  }
  for (uint32_t k = 0; k < 8; ++k) {
    Vec3f lo(u(rng) * scale, u(rng) * scale, u(rng) * scale);
    Vec3f ext(size(rng) * scale * 0.3f, size(rng) * scale * 0.3f, size(rng) * scale * 0.3f);
    if (pick(rng) == 0) ext.y = 0;                 // flat
    if (pick(rng) == 0) lo = origin - ext * 0.5f;  // around the origin
    if (pick(rng) < 3) {  // on the first ray, so the test decides near the margin
      lo = np.rays[0].origin + np.rays[0].dir * (u(rng) * scale) - ext * 0.5f;
    }
    np.boxes[k].lo = lo;
    np.boxes[k].hi = lo + ext;
    const float b[6] = {lo.x, lo.x + ext.x, lo.y, lo.y + ext.y, lo.z, lo.z + ext.z};
    for (uint32_t p = 0; p < 6; ++p) np.node.bounds[p][k] = b[p];
    np.node.child[k] = k;
  }
  np.node.mask = 0xff;
  return np;
}

// The packet's box test is BvhRay<float>::hits lane by lane, entry included; the beam accepts
// every child some lane accepts, with an entry bound at most that lane's entry.
TEST(PacketBoxes, LanesAreTheScalarTestAndTheBeamIsConservative) {
  REQUIRE_AVX2();
  std::mt19937 rng(13);
  uint64_t accepted = 0, rejected = 0, beam_culled = 0, beams = 0;
  for (int trial = 0; trial < 60000; ++trial) {
    const bool common = trial % 2 == 0;
    const float spread = trial % 3 == 0 ? 1.0f : (trial % 3 == 1 ? 0.05f : 1e-4f);
    NodeAndPacket np = random_node_and_packet(rng, common, spread);
    RayPacket8 pk = packet_of(np.rays, np.limits);
    const uint32_t lanes = trial % 7 == 0 ? 1u << (trial % 8) : kAllPacketLanes;
    complete_packet(pk, lanes);
    uint32_t any_lane = 0;
    float lowest_entry[8];
    for (uint32_t k = 0; k < 8; ++k) lowest_entry[k] = INFINITY;
    for (uint32_t k = 0; k < 8; ++k) {
      float entry[8];
      const uint32_t got = box_lanes(np.node, k, pk, entry);
      for (uint32_t lane = 0; lane < 8; ++lane) {
        if (!((lanes >> lane) & 1u)) continue;
        const BvhRay<float> scalar(np.rays[lane]);
        float want_entry = 0;
        const bool want = scalar.hits(np.boxes[k], np.limits[lane], &want_entry);
        ASSERT_EQ(bool((got >> lane) & 1u), want) << "trial " << trial << " child " << k;
        if (want) {
          ASSERT_EQ(entry[lane], want_entry) << "trial " << trial << " child " << k;
          any_lane |= 1u << k;
          lowest_entry[k] = std::min(lowest_entry[k], want_entry);
          ++accepted;
        } else {
          ++rejected;
        }
      }
    }
    uint32_t in = 0;
    bool common_origin = false;
    float entry[8];
    if (!beam_children(pk, np.node, &in, &common_origin, entry)) continue;
    ++beams;
    if (common) {
      EXPECT_TRUE(common_origin);
    }
    ASSERT_EQ(in & any_lane, any_lane) << "trial " << trial << ": the beam dropped a lane's child";
    for (uint32_t k = 0; k < 8; ++k) {
      if ((any_lane >> k) & 1u) {
        ASSERT_LE(entry[k], lowest_entry[k]) << "trial " << trial;
      }
    }
    beam_culled += uint32_t(__builtin_popcount(~in & 0xffu));
  }
  std::printf(
      "[ packets  ] box tests: %llu accepted, %llu rejected lane by lane; %llu beams culled "
      "%llu children\n",
      (unsigned long long)accepted, (unsigned long long)rejected, (unsigned long long)beams,
      (unsigned long long)beam_culled);
  EXPECT_GT(accepted, 50000u);
  EXPECT_GT(rejected, 50000u);
  EXPECT_GT(beam_culled, 10000u);  // a beam that culled nothing would test nothing
}

// The safe inverse of complete_packet is BvhRay's, lane by lane, zeros and signs included; lanes
// outside the mask become copies of the first live one.
TEST(PacketBoxes, CompletedPacketIsTheScalarRays) {
  REQUIRE_AVX2();
  std::vector<Ray<float>> rays;
  const float dirs[][3] = {{0, 0, 1},       {-0.0f, 1, 0},   {1e-35f, -1, 0},
                           {-1e-35f, 0, 1}, {0.6f, 0.8f, 0}, {-1, 0, 0}};
  for (const auto& d : dirs) {
    Ray<float> r;
    r.origin = {1, 2, 3};
    r.dir = {d[0], d[1], d[2]};
    rays.push_back(r);
  }
  RayPacket8 pk = packet_of(rays, std::vector<float>(rays.size(), 5.0f));
  complete_packet(pk, (1u << rays.size()) - 1);
  for (uint32_t lane = 0; lane < 8; ++lane) {
    const Ray<float>& r = rays[lane < rays.size() ? lane : 0];
    const BvhRay<float> b(r);
    EXPECT_EQ(pk.inv_dir[0][lane], b.inv_dir.x) << lane;
    EXPECT_EQ(pk.inv_dir[1][lane], b.inv_dir.y) << lane;
    EXPECT_EQ(pk.inv_dir[2][lane], b.inv_dir.z) << lane;
    EXPECT_EQ(pk.origin[0][lane], r.origin.x);
    EXPECT_EQ(pk.t_max[lane], 5.0f);
  }
}

SceneView view_with(const Scene& scene, const Bvh4View& tree) {
  SceneView view = scene.view();
  view.host_accel = &tree;
  return view;
}

// Packets of one of four kinds over the scene: a hit point's shadow rays (one origin, towards
// points near one another), neighbouring rays (origins close, directions close), camera-like
// rays (one origin, a small cone) and incoherent ones (anywhere, any direction); some lanes
// leaving a surface they hit; some packets with one lane live.
struct PacketMaker {
  const Scene& scene;
  SceneView brute;
  testing::Bounds b;
  std::mt19937 rng;
  std::uniform_real_distribution<double> unit{0, 1};
  std::normal_distribution<double> gauss;

  PacketMaker(const Scene& s, uint32_t seed)
      : scene(s), brute(s.view()), b(testing::scene_bounds(s, true)), rng(seed) {}

  Vec3f point() {
    const Vec3f size = b.hi - b.lo;
    return {float(b.lo.x - size.x * 0.25 + unit(rng) * size.x * 1.5),
            float(b.lo.y - size.y * 0.25 + unit(rng) * size.y * 1.5),
            float(b.lo.z - size.z * 0.25 + unit(rng) * size.z * 1.5)};
  }
  Vec3f dir() { return normalize(Vec3f(float(gauss(rng)), float(gauss(rng)), float(gauss(rng)))); }
  float extent() { return length(b.hi - b.lo) + 1e-3f; }

  // A point on a surface with a ray leaving it (the tracer's spawning), or a free point.
  Ray<float> start(bool on_surface) {
    Ray<float> r;
    r.origin = point();
    r.dir = dir();
    if (!on_surface) return r;
    const Hit<float> h = BruteForce::closest<Fp32>(brute, r, 3.0e38f);
    if (!h.found()) return r;
    return testing::spawned_ray<Fp32>(brute, r, h, dir());
  }

  void make(std::vector<Ray<float>>* rays, std::vector<float>* limits, int kind) {
    rays->clear();
    limits->clear();
    const float ext = extent();
    const Ray<float> base = start(unit(rng) < 0.5);
    const Vec3f target = point();
    for (uint32_t lane = 0; lane < 8; ++lane) {
      Ray<float> r = base;
      float limit = 3.0e38f;
      switch (kind) {
        case 0: {  // shadow rays of one hit point towards nearby samples, ending there
          const Vec3f t = target + dir() * (ext * 0.02f);
          const Vec3f d = t - r.origin;
          r.dir = normalize(d);
          limit = length(d);
          break;
        }
        case 1:  // neighbours: origins close, directions close
          r = start(false);
          r.origin = base.origin + dir() * (ext * 1e-3f);
          r.dir = normalize(base.dir + dir() * 0.02f);
          limit = unit(rng) < 0.5 ? 3.0e38f : float(unit(rng)) * ext;
          break;
        case 2:  // camera-like: one origin, a cone
          r.dir = normalize(normalize(target - base.origin) + dir() * 0.01f);
          break;
        default:  // incoherent
          r = start(unit(rng) < 0.5);
          limit = unit(rng) < 0.5 ? 3.0e38f : float(unit(rng)) * ext;
      }
      rays->push_back(r);
      limits->push_back(limit);
    }
  }
};

struct PacketCounts {
  uint64_t lanes = 0, hits = 0, occluded = 0;
};

// Every lane of packet queries against Bvh4AccelT's single-ray queries over the 8-wide tree.
void compare_packets(const Scene& scene, uint32_t packets, uint32_t seed, PacketCounts* counts) {
  const Bvh4 tree = build_bvh4(scene, true);
  const Bvh4View v = tree.view();
  const SceneView view = view_with(scene, v);
  if (scene.spheres.empty() && scene.triangles.empty()) return;
  PacketMaker maker(scene, seed);
  std::vector<Ray<float>> rays;
  std::vector<float> limits;
  for (uint32_t i = 0; i < packets; ++i) {
    const int kind = int(i % 4);
    maker.make(&rays, &limits, kind);
    const uint32_t lanes = i % 9 == 0 ? 1u << (i % 8) : (i % 9 == 1 ? 0x3fu : kAllPacketLanes);
    // The packet traversals themselves (the Accel sends packets of one or two lanes to single
    // rays; these take any mask).
    RayPacket8 pk = packet_of(rays, limits);
    Hit<float> got[8];
    closest8_packet<kAllFeatures, Fp32>(view, v, pk, lanes, got);
    RayPacket8 pk2 = packet_of(rays, limits);
    const uint32_t occluded = occluded8_packet<kAllFeatures, Fp32>(view, v, pk2, lanes);
    for (uint32_t lane = 0; lane < 8; ++lane) {
      if (!((lanes >> lane) & 1u)) {
        ASSERT_FALSE((occluded >> lane) & 1u);
        continue;
      }
      const Hit<float> want = Bvh4Accel::closest<Fp32>(view, rays[lane], limits[lane]);
      ASSERT_EQ(got[lane].prim, want.prim)
          << scene.name << " packet " << i << " (kind " << kind << ") lane " << lane;
      ASSERT_EQ(got[lane].t, want.t) << scene.name << " packet " << i << " lane " << lane;
      const bool want_occ = Bvh4Accel::occluded<Fp32>(view, rays[lane], limits[lane]);
      ASSERT_EQ(bool((occluded >> lane) & 1u), want_occ)
          << scene.name << " packet " << i << " (kind " << kind << ") lane " << lane;
      ++counts->lanes;
      counts->hits += want.found();
      counts->occluded += want_occ;
    }
  }
}

TEST(Bvh8Packet, RandomScenesLaneByLane) {
  REQUIRE_AVX2();
  PacketCounts c;
  for (uint32_t seed = 1; seed <= 3; ++seed) {
    const Scene scene = random_scene(200 * seed, 150 * seed, seed);
    compare_packets(scene, 3000, seed, &c);
  }
  compare_packets(generate_paper_scene(1000, 1), 4000, 9, &c);
  std::printf("[ packets  ] random scenes: %llu lanes, %llu hits, %llu occluded\n",
              (unsigned long long)c.lanes, (unsigned long long)c.hits,
              (unsigned long long)c.occluded);
  EXPECT_GT(c.hits, c.lanes / 10);
  EXPECT_GT(c.occluded, c.lanes / 10);
}

TEST(Bvh8Packet, ShippedAndHardScenesLaneByLane) {
  REQUIRE_AVX2();
  PacketCounts c;
  for (const Scene& scene : file_scenes()) {
    SCOPED_TRACE(scene.name);
    compare_packets(scene, 600, 21, &c);
  }
  std::printf("[ packets  ] shipped and hard scenes: %llu lanes, %llu hits, %llu occluded\n",
              (unsigned long long)c.lanes, (unsigned long long)c.hits,
              (unsigned long long)c.occluded);
  EXPECT_GT(c.hits, 1000u);
}

// A hit point's shadow batch (tracer.h's occluded_batch, one origin, light by light) answers as
// the single rays do, with runs of every length.
TEST(Bvh8Packet, ShadowBatchesAreTheSingleRays) {
  REQUIRE_AVX2();
  const Scene scene = generate_paper_scene(1000, 1);
  const Bvh4 tree = build_bvh4(scene, true);
  const Bvh4View v = tree.view();
  const SceneView view = view_with(scene, v);
  PacketMaker maker(scene, 5);
  struct Sample {
    Vec3f to_light;
    float dist;
    uint32_t light;
  };
  uint64_t occluded = 0, total = 0;
  for (int i = 0; i < 4000; ++i) {
    const Ray<float> from = maker.start(true);
    const uint32_t count = 1 + uint32_t(i % 8);
    Sample s[8];
    uint32_t light = 0;
    for (uint32_t k = 0; k < count; ++k) {
      if (maker.unit(maker.rng) < 0.3) ++light;
      const Vec3f t = maker.point();
      s[k] = {normalize(t - from.origin), length(t - from.origin), light};
    }
    const uint32_t got = Bvh4PacketAccel::occluded_batch<Fp32>(view, from, s, count);
    for (uint32_t k = 0; k < count; ++k) {
      Ray<float> r = from;
      r.dir = s[k].to_light;
      const bool want = Bvh4Accel::occluded<Fp32>(view, r, s[k].dist);
      ASSERT_EQ(bool((got >> k) & 1u), want) << "batch " << i << " ray " << k;
      occluded += want;
      ++total;
    }
    ASSERT_EQ(got >> count, 0u);
  }
  EXPECT_GT(occluded, total / 10);
  EXPECT_LT(occluded, total);
}

// philox8 and area_light_samples8 are philox4x32_10 and Tracer::light_sample, lane by lane.
TEST(AreaLightSamples8, LanesAreLightSample) {
  REQUIRE_AVX2();
  const Scene scene = generate_paper_scene(100, 3);
  const SceneView view = scene.view();
  std::mt19937 rng(17);
  std::uniform_real_distribution<float> u(-1, 1);
  std::uniform_int_distribution<uint32_t> word;
  for (int trial = 0; trial < 2000; ++trial) {
    uint32_t c[4][8];
    for (auto& row : c)
      for (uint32_t& w : row) w = word(rng);
    const uint32_t k0 = word(rng), k1 = word(rng);
    uint32_t r0[8], r1[8];
    philox_lanes(c, k0, k1, r0, r1);
    for (uint32_t lane = 0; lane < 8; ++lane) {
      const Random4 want = philox4x32_10(c[0][lane], c[1][lane], c[2][lane], c[3][lane], k0, k1);
      ASSERT_EQ(r0[lane], want.v[0]);
      ASSERT_EQ(r1[lane], want.v[1]);
    }
  }
  uint64_t valid = 0, invalid = 0;
  for (int trial = 0; trial < 20000; ++trial) {
    Light light = scene.lights[trial % scene.lights.size()];
    light.samples = 1 + uint32_t(trial % 4);
    const uint32_t n_side = light.samples, li = uint32_t(trial % 3);
    const uint64_t seed = (uint64_t(word(rng)) << 32) | word(rng);
    const uint32_t sample = word(rng) % 16, node = 1 + word(rng) % 64;
    AreaSampleInputs in{};
    Vec3f p[8], n[8];
    for (uint32_t lane = 0; lane < 8; ++lane) {
      in.pixel[lane] = word(rng) % 1000000;
      in.sx[lane] = word(rng) % n_side;
      in.sy[lane] = word(rng) % n_side;
      p[lane] = Vec3f(u(rng) * 20, u(rng) * 20, u(rng) * 20);
      // Some normals facing away and some points on the light's plane: the sample is dropped.
      n[lane] = normalize(Vec3f(u(rng), u(rng), u(rng)));
      if (lane == 7) p[lane] = light.position;
      for (uint32_t a = 0; a < 3; ++a) {
        in.p[a][lane] = p[lane][int(a)];
        in.n[a][lane] = n[lane][int(a)];
      }
      in.offset[lane] = std::abs(u(rng)) * 1e-3f;
    }
    const uint32_t lanes = trial % 6 == 0 ? 0x0fu : 0xffu;
    AreaSampleOutputs out;
    const uint32_t got =
        area_light_samples8(light, li, n_side, seed, sample, node, in, lanes, &out);
    SceneView one = view;
    one.lights = &light;
    one.light_count = 1;
    for (uint32_t lane = 0; lane < 8; ++lane) {
      if (!((lanes >> lane) & 1u)) {
        ASSERT_FALSE((got >> lane) & 1u);
        continue;
      }
      const Tracer<Fp32, BruteForce, kSpheresMirrors> tracer(one, {seed, in.pixel[lane], sample},
                                                             5);
      Tracer<Fp32, BruteForce, kSpheresMirrors>::LightSample want;
      const bool ok = tracer.light_sample(light, li, in.sx[lane], in.sy[lane], n_side, p[lane],
                                          in.offset[lane], n[lane], node, &want);
      ASSERT_EQ(bool((got >> lane) & 1u), ok) << "trial " << trial << " lane " << lane;
      if (!ok) {
        ++invalid;
        continue;
      }
      ++valid;
      ASSERT_EQ(out.to_light[0][lane], want.to_light.x) << "trial " << trial << " lane " << lane;
      ASSERT_EQ(out.to_light[1][lane], want.to_light.y);
      ASSERT_EQ(out.to_light[2][lane], want.to_light.z);
      ASSERT_EQ(out.dist[lane], want.dist);
      ASSERT_EQ(out.n_dot_l[lane], want.n_dot_l);
    }
  }
  EXPECT_GT(valid, 20000u);
  EXPECT_GT(invalid, 20000u);
}

// camera_rays8 is camera_ray, lane by lane: with one sample a pixel (the centre) and with more
// (jittered), at the image's corners and far from them.
TEST(CameraRays8, LanesAreCameraRay) {
  REQUIRE_AVX2();
  Scene scene = generate_paper_scene(10, 1);
  const SceneView view = scene.view();
  std::mt19937 rng(19);
  std::uniform_int_distribution<uint32_t> word;
  for (int trial = 0; trial < 5000; ++trial) {
    const uint32_t width = 1 + word(rng) % 4000, height = 1 + word(rng) % 3000;
    const uint32_t x0 = (word(rng) % width) & ~3u, y0 = (word(rng) % height) & ~1u;
    const uint32_t spp = trial % 3 == 0 ? 1 : 1 + word(rng) % 64, sample = word(rng) % spp;
    const uint64_t seed = (uint64_t(word(rng)) << 32) | word(rng);
    float origin[3][8], dir[3][8];
    camera_rays8(view.camera, width, height, x0, y0, spp, sample, seed, origin, dir);
    for (uint32_t lane = 0; lane < 8; ++lane) {
      const uint32_t x = x0 + lane % 4, y = y0 + lane / 4;
      const Ray<float> want =
          camera_ray<Fp32>(view.camera, width, height, x, y, spp, {seed, y * width + x, sample});
      ASSERT_EQ(bits_of(dir[0][lane]), bits_of(want.dir.x))
          << "trial " << trial << " lane " << lane;
      ASSERT_EQ(bits_of(dir[1][lane]), bits_of(want.dir.y))
          << "trial " << trial << " lane " << lane;
      ASSERT_EQ(bits_of(dir[2][lane]), bits_of(want.dir.z))
          << "trial " << trial << " lane " << lane;
      ASSERT_EQ(origin[0][lane], want.origin.x);
      ASSERT_EQ(origin[1][lane], want.origin.y);
      ASSERT_EQ(origin[2][lane], want.origin.z);
    }
  }
}

}  // namespace
}  // namespace raylab
