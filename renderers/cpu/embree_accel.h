// Embree (3.x) as the intersection structure of the shared tracer: `EmbreeAccel` supplies the
// tracer's closest() and occluded() through rtcIntersect1 / rtcOccluded1 on an RTCScene that
// `EmbreeScene` builds from the scene's spheres and triangles. Host only, float only; built only
// where CMake found Embree (RAYLAB_HAVE_EMBREE). The same tracer and random numbers as every
// other variant, so the image is `reference`'s up to float rounding (docs/model.md).
//
// Geometry 0 holds the spheres, geometry 1 the triangles; primitive ids map back to intersect.h's
// (spheres 0..S-1, then triangles S..S+T-1).
//
// Spheres are user geometry with intersect.h's own intersect_sphere, not Embree's
// RTC_GEOMETRY_TYPE_SPHERE_POINT. Embree's point-sphere takes the roots as tb -+ td (tb the
// projection of the centre on the ray): another rounding than intersect_sphere's q / (c / q)
// form, so its t differs from every other variant's, and the self-intersection rules would have
// to be a filter that tells the far root by the sign of Ng . dir. Tried that way (Embree 3.13.5,
// this 2-core machine): no faster than cpu-bvh on the paper's benchmark scene (a filter call
// per candidate sphere hit; this user geometry is about 1.6x faster than cpu-bvh there), 90% of
// figure 1's pixels no longer bit-identical to cpu-bvh's (still within tolerance of the reference),
// and 2 of 28752 ground pixels of scenes/hard/grazing-ground.json dark, which the acne test rejects
// (a grazing ray given the wrong root, most likely). Our callback gives the same (t, prim) as
// BruteForce for every sphere and applies the rules itself; it costs a callback per sphere in a
// leaf instead of Embree's SIMD test of 4 or 8.
//
// Triangles are Embree's own (RTC_GEOMETRY_TYPE_TRIANGLE), with RTC_SCENE_FLAG_ROBUST: robust
// traversal and no accuracy-reducing shortcuts, Embree's mode "for avoiding artifacts caused by
// rays shooting through edges of neighboring primitives". It is not proven watertight as
// intersect.h's Woop test is (Embree issue #387); on scenes/hard/shared-edges.json every ray
// through an edge hits, and a few of those through a vertex shared by six triangles slip
// (tests/cpu/embree_variants_test.cpp; without the flag, 7% of the edge rays slip). Their t
// differs from intersect_triangle's by rounding (up to ~2e-5 relative on grazing rays).
//
// Self-intersection (docs/model.md, "Spawning rays"): the tracer offsets every ray's origin off
// its surface by the hit point's error bound before Embree sees it, and the query carries the
// ray's origin_prim and origin_inside in an extended RTCIntersectContext. The triangle
// geometry's intersection and occlusion filters reject the triangle the ray leaves, any t <= 0
// (Embree accepts t equal to tnear = 0), and what intersect_triangle's rounding rules reject
// near the ray's ends (judged on our own t for that triangle); the sphere callback is
// intersect_sphere with BruteForce's rules.
//
// EmbreeAccel traces one ray at a time (rtcIntersect1 / rtcOccluded1 per tracer ray).
// EmbreePacketAccel (cpu-embree-packet) traces the same rays where the tracer has them together
// through Embree's 8-wide packet API: a tile's camera rays by rtcIntersect8, the shadow rays of
// neighbouring pixels towards a light and of one hit point by rtcOccluded8 (tile_tracer.h,
// tracer.h's shadow batches), with RTC_INTERSECT_CONTEXT_FLAG_COHERENT; the rest one at a time.
// The callbacks take any N: each lane's ray as the tracer made it is the query's packet's lane
// named by the Embree ray's id.
#pragma once

#include <embree3/rtcore.h>

#include <mutex>
#include <string>
#include <type_traits>

#include "renderers/core/intersect.h"
#include "renderers/cpu/cpu_renderer.h"
#include "renderers/scene/scene.h"

namespace raylab {

// What the callbacks need to know about the ray being traced. Embree hands them the context
// pointer, so the context comes first (standard layout: a pointer to it is a pointer to this).
struct EmbreeQuery {
  RTCIntersectContext context;
  const SceneView* scene;
  const Ray<float>* ray;  // a single-ray query's ray; null for a packet's
  float t_max;            // the query's: a shadow ray's light distance, for the filter's end rule
  const RayPacket8* packet = nullptr;  // a packet query's rays, lane = the Embree ray's id
};
static_assert(std::is_standard_layout_v<EmbreeQuery>, "callbacks cast the context back");

// An Embree device and scene over one raylab scene. Move-only; releases both.
class EmbreeScene {
 public:
  static constexpr unsigned kSphereGeometry = 0;
  static constexpr unsigned kTriangleGeometry = 1;

  EmbreeScene() = default;
  EmbreeScene(const EmbreeScene&) = delete;
  EmbreeScene& operator=(const EmbreeScene&) = delete;
  EmbreeScene(EmbreeScene&& other) noexcept;
  EmbreeScene& operator=(EmbreeScene&& other) noexcept;
  ~EmbreeScene();

  // Builds over `scene` (RTC_BUILD_QUALITY_HIGH, robust) and sets build_ms to the wall time of
  // the geometry setup and commit. Throws std::runtime_error with Embree's error code and
  // message when Embree reports one (rtcGetDeviceError after each step). The callbacks read the
  // primitives through the SceneView each query carries, so `scene` must outlive the queries
  // only as that view's arrays must.
  void build(const Scene& scene);

  RTCScene handle() const { return scene_; }
  double build_ms = 0;

 private:
  void release();
  // Throws if the device has an error pending, naming `step`.
  void check(const char* step);
  static void on_error(void* self, RTCError code, const char* message);

  RTCDevice device_ = nullptr;
  RTCScene scene_ = nullptr;
  std::mutex error_mutex_;  // Embree may report from any thread
  std::string last_error_;  // the message of the last error callback
};

// "RTC_ERROR_INVALID_ARGUMENT" and so on.
const char* embree_error_name(RTCError code);

// The Accel policy (tracer.h). Falls back to brute force while no RTCScene is attached
// (SceneView::host_accel), as BvhAccel does without nodes.
struct EmbreeAccel {
  static void attach(SceneView& view, const EmbreeScene& scene) {
    view.host_accel = static_cast<const void*>(scene.handle());
  }

  template <typename P>
  static Hit<float> closest(const SceneView& scene, const Ray<float>& ray, float t_max) {
    static_assert(std::is_same_v<typename P::Real, float>, "Embree traces float rays");
    RTCScene rtc = static_cast<RTCScene>(const_cast<void*>(scene.host_accel));
    if (!rtc) return BruteForce::closest<P>(scene, ray, t_max);
    EmbreeQuery query;
    rtcInitIntersectContext(&query.context);
    query.scene = &scene;
    query.ray = &ray;
    query.t_max = t_max;
    RTCRayHit rh;
    set_ray(ray, t_max, &rh.ray);
    rh.hit.geomID = RTC_INVALID_GEOMETRY_ID;
    rh.hit.primID = RTC_INVALID_GEOMETRY_ID;
    rh.hit.instID[0] = RTC_INVALID_GEOMETRY_ID;
    rtcIntersect1(rtc, &query.context, &rh);
    if (rh.hit.geomID == RTC_INVALID_GEOMETRY_ID) return {t_max, kNoPrimitive};
    const uint32_t prim = rh.hit.geomID == EmbreeScene::kSphereGeometry
                              ? rh.hit.primID
                              : scene.sphere_count + rh.hit.primID;
    return {rh.ray.tfar, prim};
  }

  template <typename P>
  static bool occluded(const SceneView& scene, const Ray<float>& ray, float t_max) {
    static_assert(std::is_same_v<typename P::Real, float>, "Embree traces float rays");
    RTCScene rtc = static_cast<RTCScene>(const_cast<void*>(scene.host_accel));
    if (!rtc) return BruteForce::occluded<P>(scene, ray, t_max);
    EmbreeQuery query;
    rtcInitIntersectContext(&query.context);
    query.scene = &scene;
    query.ray = &ray;
    query.t_max = t_max;
    RTCRay r;
    set_ray(ray, t_max, &r);
    rtcOccluded1(rtc, &query.context, &r);
    return r.tfar < 0.0f;  // Embree sets tfar to -inf on a hit
  }

 private:
  // t in (0, t_max): tnear 0; the rounding rules near the ends are the filters' (intersect.h).
  static void set_ray(const Ray<float>& ray, float t_max, RTCRay* r) {
    r->org_x = ray.origin.x;
    r->org_y = ray.origin.y;
    r->org_z = ray.origin.z;
    r->tnear = 0.0f;
    r->dir_x = ray.dir.x;
    r->dir_y = ray.dir.y;
    r->dir_z = ray.dir.z;
    r->time = 0.0f;
    r->tfar = t_max;
    r->mask = 0xffffffffu;
    r->id = 0;
    r->flags = 0;
  }
};

// EmbreeAccel with Embree's packet queries for the tracer's shadow batches and packet tiles
// (tracer.h, tile_tracer.h): the same scene, callbacks and rules.
struct EmbreePacketAccel : EmbreeAccel {
  static constexpr bool kShadowBatches = true;
  static constexpr bool kPacketTiles = true;

  // The tile tracer draws area-light samples with AVX2 (tile_tracer.h).
  static bool traces_packets(const SceneView& scene) {
    return scene.host_accel != nullptr && cpu_has_avx2();
  }

  template <typename P>
  static uint32_t occluded_packet(const SceneView& scene, RayPacket8& pk, uint32_t lanes) {
    static_assert(std::is_same_v<typename P::Real, float>, "Embree traces float rays");
    RTCScene rtc = static_cast<RTCScene>(const_cast<void*>(scene.host_accel));
    EmbreeQuery query;
    start_packet_query(scene, pk, &query);
    alignas(32) int valid[kPacketWidth];
    RTCRay8 r;
    set_rays(pk, lanes, valid, &r);
    rtcOccluded8(valid, rtc, &query.context, &r);
    uint32_t occluded = 0;
    for (uint32_t lane = 0; lane < kPacketWidth; ++lane)
      if (((lanes >> lane) & 1u) && r.tfar[lane] < 0.0f) occluded |= 1u << lane;
    return occluded;
  }

  template <typename P>
  static void closest_packet(const SceneView& scene, RayPacket8& pk, uint32_t lanes,
                             Hit<float>* hits) {
    static_assert(std::is_same_v<typename P::Real, float>, "Embree traces float rays");
    RTCScene rtc = static_cast<RTCScene>(const_cast<void*>(scene.host_accel));
    EmbreeQuery query;
    start_packet_query(scene, pk, &query);
    alignas(32) int valid[kPacketWidth];
    RTCRayHit8 rh;
    set_rays(pk, lanes, valid, &rh.ray);
    for (uint32_t lane = 0; lane < kPacketWidth; ++lane) {
      rh.hit.geomID[lane] = RTC_INVALID_GEOMETRY_ID;
      rh.hit.primID[lane] = RTC_INVALID_GEOMETRY_ID;
      rh.hit.instID[0][lane] = RTC_INVALID_GEOMETRY_ID;
    }
    rtcIntersect8(valid, rtc, &query.context, &rh);
    for (uint32_t lane = 0; lane < kPacketWidth; ++lane) {
      if (!((lanes >> lane) & 1u)) continue;
      if (rh.hit.geomID[lane] == RTC_INVALID_GEOMETRY_ID) {
        hits[lane] = {pk.t_max[lane], kNoPrimitive};
        continue;
      }
      const uint32_t prim = rh.hit.geomID[lane] == EmbreeScene::kSphereGeometry
                                ? rh.hit.primID[lane]
                                : scene.sphere_count + rh.hit.primID[lane];
      hits[lane] = {rh.ray.tfar[lane], prim};
    }
  }

  // A hit point's shadow rays (tracer.h, TracesShadowBatches): one rtcOccluded8.
  template <typename P, typename Sample>
  static uint32_t occluded_batch(const SceneView& scene, const Ray<float>& from,
                                 const Sample* samples, uint32_t count) {
    RayPacket8 pk;
    Ray<float> r = from;
    for (uint32_t i = 0; i < count; ++i) {
      r.dir = samples[i].to_light;
      pk.set(i, r, samples[i].dist);
    }
    return occluded_packet<P>(scene, pk, (1u << count) - 1);
  }

 private:
  static void start_packet_query(const SceneView& scene, const RayPacket8& pk, EmbreeQuery* query) {
    rtcInitIntersectContext(&query->context);
    query->context.flags = RTC_INTERSECT_CONTEXT_FLAG_COHERENT;
    query->scene = &scene;
    query->ray = nullptr;
    query->t_max = 0;
    query->packet = &pk;
  }
  // The packet's lanes of `lanes` as Embree's rays, t in (0, t_max) as set_ray, the lane as id.
  static void set_rays(const RayPacket8& pk, uint32_t lanes, int* valid, RTCRay8* r) {
    for (uint32_t lane = 0; lane < kPacketWidth; ++lane) {
      valid[lane] = ((lanes >> lane) & 1u) ? -1 : 0;
      r->org_x[lane] = pk.origin[0][lane];
      r->org_y[lane] = pk.origin[1][lane];
      r->org_z[lane] = pk.origin[2][lane];
      r->tnear[lane] = 0.0f;
      r->dir_x[lane] = pk.dir[0][lane];
      r->dir_y[lane] = pk.dir[1][lane];
      r->dir_z[lane] = pk.dir[2][lane];
      r->time[lane] = 0.0f;
      r->tfar[lane] = pk.t_max[lane];
      r->mask[lane] = 0xffffffffu;
      r->id[lane] = lane;
      r->flags[lane] = 0;
    }
  }
};

// prepare() of CpuRenderer<P, Threading, EmbreeAccel>: the RTCScene, timed as the acceleration
// structure's build.
template <>
struct AccelStructure<EmbreeAccel> {
  EmbreeScene embree;

  void build(const Scene& scene, SceneView& view) {
    NvtxRange range("embree build");
    embree.build(scene);
    EmbreeAccel::attach(view, embree);
  }
  PrepareStats stats() const {
    PrepareStats s;
    s.accel = "embree";
    s.accel_build_ms = embree.build_ms;
    return s;
  }
};

template <>
struct AccelStructure<EmbreePacketAccel> : AccelStructure<EmbreeAccel> {};

}  // namespace raylab
