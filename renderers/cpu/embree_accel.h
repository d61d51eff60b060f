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
// One ray at a time (rtcIntersect1 per tracer ray) keeps the tracer, and so the shading, the
// one every variant runs; Embree's packet (rtcIntersect4/8/16) or stream (rtcIntersect1M) APIs
// over the pixels' rays are a possible speed-up that would need a wavefront tracer.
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
  const Ray<float>* ray;
  float t_max;  // the query's: a shadow ray's light distance, for the filter's end rule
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

}  // namespace raylab
