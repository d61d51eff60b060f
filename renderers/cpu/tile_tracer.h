// The shared tracer (renderers/core/tracer.h) over tiles of 4 x 2 pixels, for a host Accel with
// packet queries (TracesPacketTiles: Bvh4PacketAccelT, bvh8_packet.h): each sample's eight
// camera rays traced as one packet, their hit points shaded together, with the shadow rays of
// neighbouring pixels towards the same light traced as packets of eight (two hit points' four
// samples of a 2 x 2 area light, or eight points' rays to a point light), and each pixel's
// reflected and refracted rays followed by the tracer's own recursion (whose hit points batch
// their shadow rays per light, tracer.h).
//
// The same image as render_pixel, sample for sample: every ray is the one the recursion shoots,
// each query answers as the single-ray one does (bvh8_packet.h), the random numbers are keyed by
// (pixel, sample, node) as there, and every sum is taken in the recursion's order: a pixel's
// light samples are added to its colour light by light and sample by sample, its samples to its
// sum one after the other. Only the order in which the tile's pixels do their work differs.
#pragma once

#include <cstdint>
#include <type_traits>

#include "renderers/core/tracer.h"
#include "renderers/cpu/area_light_samples8.h"
#include "renderers/cpu/camera_rays8.h"
#include "renderers/cpu/ray_packet.h"

namespace raylab {

// Whether Accel traces packets of camera rays and of shadow rays from several origins: a host
// Accel that says so with `static constexpr bool kPacketTiles = true` and has
//   static bool traces_packets(const SceneView&);  // packets on this view, with AVX2
//   template <typename P> static void closest_packet(const SceneView&, RayPacket8&, uint32_t lanes,
//                                                    Hit<float>* hits);
//   template <typename P> static uint32_t occluded_packet(const SceneView&, RayPacket8&,
//                                                         uint32_t lanes);
// (the lanes of `lanes` set in the packet; the rest of it theirs to complete). The tile tracer
// runs only where traces_packets() says so: it draws area-light samples with AVX2.
template <typename A, typename = void>
struct TracesPacketTiles : std::false_type {};
template <typename A>
struct TracesPacketTiles<A, std::void_t<decltype(A::kPacketTiles)>>
    : std::bool_constant<A::kPacketTiles> {};

constexpr uint32_t kTileWidth = 4, kTileHeight = 2;
static_assert(kTileWidth * kTileHeight == kPacketWidth, "a tile's camera rays are one packet");

template <typename P, typename Accel, uint32_t Features>
struct TileTracer {
  using T = typename P::Real;
  using PixelTracer = Tracer<P, Accel, Features>;
  using LightSample = typename PixelTracer::LightSample;
  using SurfaceHit = typename PixelTracer::SurfaceHit;
  static_assert(std::is_same_v<T, float>, "packets trace float rays");

  // The mean colour of each pixel of the tile whose top left pixel is (x0, y0), clipped to the
  // image, into colour[lane] (lane = row * kTileWidth + column); its rays added to *rays.
  static void render(const SceneView& scene, uint32_t width, uint32_t height, uint32_t x0,
                     uint32_t y0, uint32_t spp, uint32_t max_depth, uint64_t seed, Vec3<T>* colour,
                     uint64_t* rays) {
    uint32_t lanes = 0;
    for (uint32_t lane = 0; lane < kPacketWidth; ++lane)
      if (x0 + lane % kTileWidth < width && y0 + lane / kTileWidth < height) lanes |= 1u << lane;
    Vec3<T> sum[kPacketWidth];
    for (uint32_t s = 0; s < spp; ++s) {
      Vec3<T> c[kPacketWidth];
      sample(scene, width, height, x0, y0, lanes, s, spp, max_depth, seed, c, rays);
      for (uint32_t m = lanes; m != 0; m &= m - 1) {
        const uint32_t lane = uint32_t(__builtin_ctz(m));
        sum[lane] += c[lane];
      }
    }
    for (uint32_t m = lanes; m != 0; m &= m - 1) {
      const uint32_t lane = uint32_t(__builtin_ctz(m));
      colour[lane] = sum[lane] * (T(1) / T(spp));
    }
  }

 private:
  static RngKey key_of(uint32_t width, uint32_t x0, uint32_t y0, uint32_t lane, uint32_t s,
                       uint64_t seed) {
    return {seed, (y0 + lane / kTileWidth) * width + x0 + lane % kTileWidth, s};
  }

  // Sample s of every pixel of the tile: trace(camera ray, 1, 1)'s colour, into c[lane].
  static void sample(const SceneView& scene, uint32_t width, uint32_t height, uint32_t x0,
                     uint32_t y0, uint32_t lanes, uint32_t s, uint32_t spp, uint32_t max_depth,
                     uint64_t seed, Vec3<T>* c, uint64_t* rays) {
    // camera_ray's rays, eight at once (camera_rays8.h).
    RayPacket8 pk;
    camera_rays8(scene.camera, width, height, x0, y0, spp, s, seed, pk.origin, pk.dir);
    Ray<T> camera[kPacketWidth];
    for (uint32_t lane = 0; lane < kPacketWidth; ++lane) {
      pk.t_max[lane] = T(3.0e38f);
      pk.origin_prim[lane] = kNoPrimitive;
      pk.origin_inside[lane] = 0;
      camera[lane] = pk.ray(lane);
    }
    Hit<T> hit[kPacketWidth];
    Accel::template closest_packet<P>(scene, pk, lanes, hit);
    *rays += uint64_t(__builtin_popcount(lanes));

    // The hit points, and their local shading together.
    const PixelTracer any(scene, key_of(width, x0, y0, uint32_t(__builtin_ctz(lanes)), s, seed),
                          max_depth);
    SurfaceHit h[kPacketWidth];
    uint32_t hits = 0;
    for (uint32_t m = lanes; m != 0; m &= m - 1) {
      const uint32_t lane = uint32_t(__builtin_ctz(m));
      if (!hit[lane].found()) {
        c[lane] = Vec3<T>(scene.background);  // trace(): a miss is the background
        continue;
      }
      h[lane] = any.surface_hit(camera[lane], hit[lane]);
      hits |= 1u << lane;
    }
    if (hits == 0) return;
    Vec3<T> local[kPacketWidth];
    local_shading(scene, width, x0, y0, s, seed, max_depth, camera, hit, h, hits, local, rays);

    // Each pixel's children by the recursion, then trace()'s combine.
    for (uint32_t m = hits; m != 0; m &= m - 1) {
      const uint32_t lane = uint32_t(__builtin_ctz(m));
      PixelTracer tracer(scene, key_of(width, x0, y0, lane, s, seed), max_depth);
      NodeShading<T> n;
      n.hit = true;
      n.local = local[lane];
      if (1 < max_depth) tracer.spawn_children(camera[lane], hit[lane], h[lane], 1, &n);
      Vec3<T> reflected{}, refracted{};
      if (n.kr > T(0)) reflected = tracer.trace(n.reflected, 2, 2);
      if (n.kt > T(0)) refracted = tracer.trace(n.refracted, 2, 3);
      c[lane] = combine(n, reflected, refracted);
      *rays += tracer.rays;
    }
  }

  // local_shading (tracer.h) of node 1 of every lane of `hits`, into local[lane]: light by light,
  // each lane's samples, their shadow rays in packets of eight (lane by lane, so a packet holds
  // neighbouring pixels'), then each lane's visible samples added in their order.
  static void local_shading(const SceneView& scene, uint32_t width, uint32_t x0, uint32_t y0,
                            uint32_t s, uint64_t seed, uint32_t max_depth, const Ray<T>* camera,
                            const Hit<T>* hit, const SurfaceHit* h, uint32_t hits, Vec3<T>* local,
                            uint64_t* rays) {
    for (uint32_t m = hits; m != 0; m &= m - 1) {
      const uint32_t lane = uint32_t(__builtin_ctz(m));
      const Material& mat = *h[lane].m;
      local[lane] = Vec3<T>(mat.diffuse) * Vec3<T>(scene.ambient) * T(mat.ka);
    }
    const Tile tile{scene, width, x0, y0, s, seed, max_depth, camera, hit, h, hits, local, rays};
    for (uint32_t li = 0; li < scene.light_count; ++li) {
      const Light& light = scene.lights[li];
      if (has_feature(Features, kFeatureAreaLight) && light.kind == LightKind::Area)
        area_light(tile, light, li);
      else
        other_light(tile, light, li);
    }
  }

  // What the shading of a tile's hit points reads and writes.
  struct Tile {
    const SceneView& scene;
    uint32_t width, x0, y0, s;
    uint64_t seed;
    uint32_t max_depth;
    const Ray<T>* camera;
    const Hit<T>* hit;
    const SurfaceHit* h;
    uint32_t hits;
    Vec3<T>* local;
    uint64_t* rays;
  };

  // What a visible sample of lane `lane` adds, added to its colour.
  static void add_lit(const Tile& t, uint32_t lane, const LightSample& ls) {
    const Material& mat = *t.h[lane].m;
    t.local[lane] += PixelTracer::lit(ls, mat, Vec3<T>(mat.diffuse), Vec3<T>(mat.specular),
                                      t.h[lane].n, -t.camera[lane].dir);
  }

  // An area light: its samples drawn eight (pixel, sample) pairs at a time, lane by lane and
  // sample by sample (area_light_samples8.h), the pairs' shadow rays one packet of the pairs
  // whose sample gives something.
  static void area_light(const Tile& t, const Light& light, uint32_t li) {
    const uint32_t n_side = light.samples;
    // light_sample's radiance of an area light's sample, the same for each.
    const Vec3<T> radiance =
        Vec3<T>(light.color) * T(light.intensity) * (T(1) / T(n_side * n_side));
    AreaSampleInputs in{};
    uint32_t pair_lane[kPacketWidth];
    uint32_t pairs = 0;
    const auto trace_pairs = [&] {
      AreaSampleOutputs out;
      const uint32_t valid =
          area_light_samples8(light, li, n_side, t.seed, t.s, 1, in, (1u << pairs) - 1, &out);
      *t.rays += uint64_t(__builtin_popcount(valid));
      if (valid != 0) {
        RayPacket8 pk;
        for (uint32_t a = 0; a < 3; ++a)
          for (uint32_t i = 0; i < kPacketWidth; ++i) pk.dir[a][i] = out.to_light[a][i];
        for (uint32_t i = 0; i < kPacketWidth; ++i) pk.t_max[i] = out.dist[i];
        for (uint32_t i = 0; i < pairs; ++i) {
          const SurfaceHit& hp = t.h[pair_lane[i]];
          pk.origin[0][i] = hp.above.x;
          pk.origin[1][i] = hp.above.y;
          pk.origin[2][i] = hp.above.z;
          pk.origin_prim[i] = t.hit[pair_lane[i]].prim;
          pk.origin_inside[i] = hp.is_sphere && !hp.front ? 1u : 0u;
        }
        const uint32_t lit = valid & ~Accel::template occluded_packet<P>(t.scene, pk, valid);
        for (uint32_t m = lit; m != 0; m &= m - 1) {
          const uint32_t i = uint32_t(__builtin_ctz(m));
          add_lit(t, pair_lane[i],
                  {{out.to_light[0][i], out.to_light[1][i], out.to_light[2][i]},
                   out.dist[i],
                   radiance,
                   out.n_dot_l[i],
                   li});
        }
      }
      pairs = 0;
    };
    for (uint32_t m = t.hits; m != 0; m &= m - 1) {
      const uint32_t lane = uint32_t(__builtin_ctz(m));
      const SurfaceHit& hp = t.h[lane];
      const uint32_t pixel = key_of(t.width, t.x0, t.y0, lane, t.s, t.seed).pixel;
      for (uint32_t j = 0; j < n_side * n_side; ++j) {
        in.pixel[pairs] = pixel;
        in.sx[pairs] = j % n_side;
        in.sy[pairs] = j / n_side;
        in.p[0][pairs] = hp.sp.p.x;
        in.p[1][pairs] = hp.sp.p.y;
        in.p[2][pairs] = hp.sp.p.z;
        in.n[0][pairs] = hp.n.x;
        in.n[1][pairs] = hp.n.y;
        in.n[2][pairs] = hp.n.z;
        in.offset[pairs] = hp.offset;
        pair_lane[pairs++] = lane;
        if (pairs == kPacketWidth) trace_pairs();
      }
    }
    if (pairs > 0) trace_pairs();
  }

  // A point, spot or directional light: one sample a lane (light_sample), the lanes' shadow rays
  // one packet.
  static void other_light(const Tile& t, const Light& light, uint32_t li) {
    LightSample ls[kPacketWidth];
    RayPacket8 pk;
    uint32_t valid = 0;
    for (uint32_t m = t.hits; m != 0; m &= m - 1) {
      const uint32_t lane = uint32_t(__builtin_ctz(m));
      const SurfaceHit& hp = t.h[lane];
      const PixelTracer tracer(t.scene, key_of(t.width, t.x0, t.y0, lane, t.s, t.seed),
                               t.max_depth);
      if (!tracer.light_sample(light, li, 0, 0, 1, hp.sp.p, hp.offset, hp.n, 1, &ls[lane]))
        continue;
      pk.set(lane,
             PixelTracer::spawn(hp.above, ls[lane].to_light, t.hit[lane].prim,
                                hp.is_sphere && !hp.front),
             ls[lane].dist);
      valid |= 1u << lane;
    }
    *t.rays += uint64_t(__builtin_popcount(valid));
    if (valid == 0) return;
    const uint32_t lit = valid & ~Accel::template occluded_packet<P>(t.scene, pk, valid);
    for (uint32_t m = lit; m != 0; m &= m - 1) {
      const uint32_t lane = uint32_t(__builtin_ctz(m));
      add_lit(t, lane, ls[lane]);
    }
  }
};

}  // namespace raylab
