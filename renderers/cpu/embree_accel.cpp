// The RTCScene of cpu-embree and its callbacks (see embree_accel.h for the choices).
#include "renderers/cpu/embree_accel.h"

#include <chrono>
#include <cstring>
#include <limits>
#include <stdexcept>
#include <utility>

#include "renderers/scene/bvh_build.h"

namespace raylab {
namespace {

// The triangle buffers are copied as they are: three floats a vertex, three uint32 a triangle.
static_assert(sizeof(Vec3f) == 3 * sizeof(float) && sizeof(Vec3u) == 3 * sizeof(uint32_t));

const EmbreeQuery& query_of(const RTCIntersectContext* context) {
  return *reinterpret_cast<const EmbreeQuery*>(context);
}

// The sphere boxes are the BVH build's padded ones (bvh_build.h): a float rounding in
// intersect_sphere cannot put a hit outside them. Read during the build only.
void sphere_bounds(const RTCBoundsFunctionArguments* args) {
  const Scene& scene = *static_cast<const Scene*>(args->geometryUserPtr);
  Vec3f lo, hi;
  primitive_box(scene, args->primID, &lo, &hi);
  RTCBounds* b = args->bounds_o;
  b->lower_x = lo.x;
  b->lower_y = lo.y;
  b->lower_z = lo.z;
  b->upper_x = hi.x;
  b->upper_y = hi.y;
  b->upper_z = hi.z;
}

// Lane i of an N-wide callback's rays as the tracer made it: the query's single ray, or the
// lane of its packet that the Embree ray's id names; with the query's t_max for it.
Ray<float> query_ray(const EmbreeQuery& q, const RTCRayN* rays, unsigned N, unsigned i,
                     float* t_max) {
  if (!q.packet) {
    *t_max = q.t_max;
    return *q.ray;
  }
  const uint32_t lane = RTCRayN_id(const_cast<RTCRayN*>(rays), N, i);
  *t_max = q.packet->t_max[lane];
  return q.packet->ray(lane);
}

// intersect.h's test with BruteForce's self-intersection rules: the sphere a ray leaves
// outwards is skipped, the one it leaves inwards counts with its far root only; Q picks the
// rounding rules near the ray's ends. True with t in (0, t_max).
template <Query Q>
bool sphere_hit(const SceneView& scene, const Ray<float>& ray, uint32_t prim, float t_max,
                float* t) {
  const bool self = prim == ray.origin_prim;
  if (self && !ray.origin_inside) return false;
  return intersect_sphere<Fp32, Q>(scene.spheres[prim], ray, self, t_max, t);
}

// Any N: one lane of rtcIntersect1, the valid lanes of a packet.
void sphere_intersect(const RTCIntersectFunctionNArguments* args) {
  const EmbreeQuery& q = query_of(args->context);
  RTCRayN* rays = RTCRayHitN_RayN(args->rayhit, args->N);
  RTCHitN* hits = RTCRayHitN_HitN(args->rayhit, args->N);
  for (unsigned i = 0; i < args->N; ++i) {
    if (!args->valid[i]) continue;
    float t_max;
    const Ray<float> ray = query_ray(q, rays, args->N, i, &t_max);
    float t;
    // t < tfar: an equal t keeps the hit found first.
    if (!sphere_hit<Query::Closest>(*q.scene, ray, args->primID, RTCRayN_tfar(rays, args->N, i),
                                    &t))
      continue;
    RTCRayN_tfar(rays, args->N, i) = t;
    // The tracer computes its own normal.
    RTCHitN_Ng_x(hits, args->N, i) = RTCHitN_Ng_y(hits, args->N, i) =
        RTCHitN_Ng_z(hits, args->N, i) = 0.0f;
    RTCHitN_u(hits, args->N, i) = RTCHitN_v(hits, args->N, i) = 0.0f;
    RTCHitN_primID(hits, args->N, i) = args->primID;
    RTCHitN_geomID(hits, args->N, i) = args->geomID;
    RTCHitN_instID(hits, args->N, i, 0) = args->context->instID[0];
  }
}

void sphere_occluded(const RTCOccludedFunctionNArguments* args) {
  const EmbreeQuery& q = query_of(args->context);
  for (unsigned i = 0; i < args->N; ++i) {
    if (!args->valid[i]) continue;
    float t_max;
    const Ray<float> ray = query_ray(q, args->ray, args->N, i, &t_max);
    float t;
    if (sphere_hit<Query::Shadow>(*q.scene, ray, args->primID, RTCRayN_tfar(args->ray, args->N, i),
                                  &t))
      RTCRayN_tfar(args->ray, args->N, i) = -std::numeric_limits<float>::infinity();
  }
}

// The triangle a ray leaves is not hit again (a plane is not hit twice): reject it, whatever t
// Embree found for it (about 0, on either side of it). And t must be > 0, as in intersect.h:
// Embree accepts t == tnear (0, even -0), which a ray leaving a mesh through a vertex or an edge
// would take on the neighbouring triangle. During the filter the ray's tfar is the hit's t.
// Then intersect_triangle's rounding rules near the ray's ends (intersect.h), on our own t for
// this triangle and its error bound (Embree's t differs from ours by rounding, and its error is
// not ours to bound): a coplanar neighbour or a coincident twin a rounding error from the
// origin is not hit, and a shadow ray is not blocked a rounding error from its light.
template <Query Q>
void triangle_filter(const RTCFilterFunctionNArguments* args) {
  const EmbreeQuery& q = query_of(args->context);
  const SceneView& scene = *q.scene;
  for (unsigned i = 0; i < args->N; ++i) {
    if (args->valid[i] != -1) continue;
    float t_max;
    const Ray<float> ray = query_ray(q, args->ray, args->N, i, &t_max);
    const uint32_t prim = scene.sphere_count + RTCHitN_primID(args->hit, args->N, i);
    if (prim == ray.origin_prim || !(RTCRayN_tfar(args->ray, args->N, i) > 0.0f)) {
      args->valid[i] = 0;
      continue;
    }
    const Vec3u tri = scene.triangles[prim - scene.sphere_count];
    const RayTriangle<float> r =
        ray_triangle(scene.vertices[tri.x], scene.vertices[tri.y], scene.vertices[tri.z], ray);
    if (r.det == 0.0f) {  // the ray lies in the triangle's plane: no crossing to take
      args->valid[i] = 0;
      continue;
    }
    const float t = r.t_scaled / r.det, e = triangle_t_error(r);
    if (!(t > e) || (Q == Query::Shadow && !(t + e < t_max))) args->valid[i] = 0;
  }
}

}  // namespace

const char* embree_error_name(RTCError code) {
  switch (code) {
    case RTC_ERROR_NONE:
      return "RTC_ERROR_NONE";
    case RTC_ERROR_UNKNOWN:
      return "RTC_ERROR_UNKNOWN";
    case RTC_ERROR_INVALID_ARGUMENT:
      return "RTC_ERROR_INVALID_ARGUMENT";
    case RTC_ERROR_INVALID_OPERATION:
      return "RTC_ERROR_INVALID_OPERATION";
    case RTC_ERROR_OUT_OF_MEMORY:
      return "RTC_ERROR_OUT_OF_MEMORY";
    case RTC_ERROR_UNSUPPORTED_CPU:
      return "RTC_ERROR_UNSUPPORTED_CPU";
    case RTC_ERROR_CANCELLED:
      return "RTC_ERROR_CANCELLED";
  }
  return "unknown RTCError";
}

EmbreeScene::EmbreeScene(EmbreeScene&& other) noexcept {
  *this = std::move(other);
}

EmbreeScene& EmbreeScene::operator=(EmbreeScene&& other) noexcept {
  if (this != &other) {
    release();
    device_ = std::exchange(other.device_, nullptr);
    scene_ = std::exchange(other.scene_, nullptr);
    build_ms = other.build_ms;
    // The error callback's user pointer is the object: point it at this one.
    if (device_) rtcSetDeviceErrorFunction(device_, &EmbreeScene::on_error, this);
  }
  return *this;
}

EmbreeScene::~EmbreeScene() {
  release();
}

void EmbreeScene::release() {
  if (scene_) rtcReleaseScene(scene_);
  if (device_) rtcReleaseDevice(device_);
  scene_ = nullptr;
  device_ = nullptr;
}

void EmbreeScene::on_error(void* self, RTCError code, const char* message) {
  auto* s = static_cast<EmbreeScene*>(self);
  std::lock_guard<std::mutex> lock(s->error_mutex_);
  s->last_error_ =
      std::string(embree_error_name(code)) + (message ? std::string(": ") + message : "");
}

void EmbreeScene::check(const char* step) {
  const RTCError code = rtcGetDeviceError(device_);
  if (code == RTC_ERROR_NONE) return;
  std::string detail;
  {
    std::lock_guard<std::mutex> lock(error_mutex_);
    detail = std::exchange(last_error_, std::string());
  }
  throw std::runtime_error(std::string("embree: ") + step +
                           " failed: " + (detail.empty() ? embree_error_name(code) : detail));
}

void EmbreeScene::build(const Scene& scene) {
  release();
  device_ = rtcNewDevice(nullptr);
  if (!device_)
    throw std::runtime_error(std::string("embree: rtcNewDevice failed: ") +
                             embree_error_name(rtcGetDeviceError(nullptr)));
  rtcSetDeviceErrorFunction(device_, &EmbreeScene::on_error, this);

  const auto start = std::chrono::steady_clock::now();
  scene_ = rtcNewScene(device_);
  check("rtcNewScene");
  rtcSetSceneFlags(scene_, RTC_SCENE_FLAG_ROBUST);
  rtcSetSceneBuildQuality(scene_, RTC_BUILD_QUALITY_HIGH);
  check("scene flags and build quality");

  if (!scene.spheres.empty()) {
    RTCGeometry g = rtcNewGeometry(device_, RTC_GEOMETRY_TYPE_USER);
    check("rtcNewGeometry(RTC_GEOMETRY_TYPE_USER)");
    void* user = const_cast<Scene*>(&scene);
    rtcSetGeometryUserPrimitiveCount(g, unsigned(scene.spheres.size()));
    rtcSetGeometryUserData(g, user);
    rtcSetGeometryBoundsFunction(g, sphere_bounds, user);
    rtcSetGeometryIntersectFunction(g, sphere_intersect);
    rtcSetGeometryOccludedFunction(g, sphere_occluded);
    rtcSetGeometryBuildQuality(g, RTC_BUILD_QUALITY_HIGH);
    rtcCommitGeometry(g);
    rtcAttachGeometryByID(scene_, g, kSphereGeometry);
    rtcReleaseGeometry(g);
    check("sphere geometry");
  }

  if (!scene.triangles.empty()) {
    RTCGeometry g = rtcNewGeometry(device_, RTC_GEOMETRY_TYPE_TRIANGLE);
    check("rtcNewGeometry(RTC_GEOMETRY_TYPE_TRIANGLE)");
    // Embree's own buffers: it pads them for its 16-byte loads past the last vertex.
    void* vertices = rtcSetNewGeometryBuffer(g, RTC_BUFFER_TYPE_VERTEX, 0, RTC_FORMAT_FLOAT3,
                                             sizeof(Vec3f), scene.vertices.size());
    void* indices = rtcSetNewGeometryBuffer(g, RTC_BUFFER_TYPE_INDEX, 0, RTC_FORMAT_UINT3,
                                            sizeof(Vec3u), scene.triangles.size());
    check("triangle buffers");
    std::memcpy(vertices, scene.vertices.data(), scene.vertices.size() * sizeof(Vec3f));
    std::memcpy(indices, scene.triangles.data(), scene.triangles.size() * sizeof(Vec3u));
    rtcSetGeometryIntersectFilterFunction(g, triangle_filter<Query::Closest>);
    rtcSetGeometryOccludedFilterFunction(g, triangle_filter<Query::Shadow>);
    rtcSetGeometryBuildQuality(g, RTC_BUILD_QUALITY_HIGH);
    rtcCommitGeometry(g);
    rtcAttachGeometryByID(scene_, g, kTriangleGeometry);
    rtcReleaseGeometry(g);
    check("triangle geometry");
  }

  rtcCommitScene(scene_);
  check("rtcCommitScene");
  build_ms =
      std::chrono::duration<double, std::milli>(std::chrono::steady_clock::now() - start).count();
}

}  // namespace raylab
