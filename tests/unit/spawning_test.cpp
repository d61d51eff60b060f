// The spawning rules of docs/model.md ("Spawning rays"), piece by piece: the error bounds of hit
// points (float_error.h, intersect.h) contain the true surface, an offset origin lies on the
// side the ray leaves, and a ray leaving a surface meets neither a coplanar neighbour nor a
// coincident twin, at every distance from the origin and in both precisions; the rules at a
// shadow ray's far end; lights at zero distance.
#include <gtest/gtest.h>

#include <cmath>
#include <random>

#include "renderers/core/tracer.h"
#include "renderers/scene/scene.h"

namespace raylab {
namespace {

using LD = long double;

TEST(FloatSteps, NextFloatUpAndDown) {
  EXPECT_EQ(next_float_up(1.0f), std::nextafter(1.0f, 2.0f));
  EXPECT_EQ(next_float_down(1.0f), std::nextafter(1.0f, 0.0f));
  EXPECT_EQ(next_float_up(-1.0f), std::nextafter(-1.0f, 0.0f));
  EXPECT_EQ(next_float_down(-1.0f), std::nextafter(-1.0f, -2.0f));
  EXPECT_EQ(next_float_up(0.0f), std::nextafter(0.0f, 1.0f));
  EXPECT_EQ(next_float_up(-0.0f), std::nextafter(0.0f, 1.0f));
  EXPECT_EQ(next_float_down(0.0f), -std::nextafter(0.0f, 1.0f));
  EXPECT_EQ(next_float_up(1e5), std::nextafter(1e5, 2e5));
  EXPECT_EQ(next_float_down(1e5), std::nextafter(1e5, 0.0));
  EXPECT_EQ(next_float_up(INFINITY), INFINITY);
  EXPECT_EQ(next_float_down(-INFINITY), -INFINITY);
  EXPECT_TRUE(std::isnan(next_float_up(NAN)));
  // gamma(n) = n u / (1 - n u), never rounded below n u.
  for (int n = 1; n <= 12; ++n) {
    const long double uf = std::ldexp(1.0L, -24), ud = std::ldexp(1.0L, -53);
    EXPECT_GE((long double)gamma_bound<float>(n), n * uf) << n;
    EXPECT_GE((long double)gamma_bound<double>(n), n * ud) << n;
    EXPECT_NEAR((long double)gamma_bound<float>(n), n * uf / (1 - n * uf), uf * uf * n) << n;
  }
}

#ifdef RAYLAB_HOST_SSE2
// The host's SSE offset_origin gives offset_origin_scalar's bits (any NaN for a NaN): on signed
// zeros, coordinates that the offset does not move, the smallest and largest floats, denormals,
// NaN and -inf, and on a million random points, normals and distances across every exponent.
TEST(FloatSteps, SseOffsetOriginIsTheScalarOne) {
  const float specials[] = {0.0f,    -0.0f,    1.0f, -1.0f, 1e-45f, -1e-45f,  1e-38f, -1e-38f,
                            3.4e38f, -3.4e38f, 1e5f, -1e5f, 0.5f,   -2.5e-3f, NAN,    -INFINITY};
  // A NaN's payload is whichever operand of p + offset the compiler put first: any NaN is one.
  const auto same = [](float a, float b) {
    return float_bits(a) == float_bits(b) || (std::isnan(a) && std::isnan(b));
  };
  const auto same_bits = [&](const Vec3f& a, const Vec3f& b) {
    return same(a.x, b.x) && same(a.y, b.y) && same(a.z, b.z);
  };
  int checked = 0;
  for (float px : specials)
    for (float nx : specials)
      for (float d : {0.0f, 1e-45f, 1e-7f, 1.0f, 1e30f}) {
        const Vec3f p{px, -px, 1.0f}, n{nx, 0.0f, -nx};
        ASSERT_TRUE(same_bits(offset_origin_sse(p, n, d), offset_origin_scalar(p, n, d)))
            << "p.x " << px << " n.x " << nx << " d " << d;
        ++checked;
      }
  std::mt19937 rng(7);
  std::uniform_real_distribution<float> unit(-1.0f, 1.0f);
  std::uniform_int_distribution<int> exponent(-60, 60);
  for (int i = 0; i < 1000000; ++i) {
    const auto draw = [&] { return std::ldexp(unit(rng), exponent(rng)); };
    const Vec3f p{draw(), draw(), draw()};
    const Vec3f n = normalize(Vec3f{unit(rng), unit(rng), unit(rng)});
    const float d = std::ldexp(std::fabs(unit(rng)), exponent(rng) - 20);
    ASSERT_TRUE(same_bits(offset_origin_sse(p, n, d), offset_origin_scalar(p, n, d)))
        << "draw " << i;
    ++checked;
  }
  EXPECT_EQ(checked, 16 * 16 * 5 + 1000000);
}
#endif

// The true distance (long double) of a float point from a triangle's plane, along the unit
// normal n of the triangle.
LD plane_distance(const Vec3f& a, const Vec3f& b, const Vec3f& c, LD px, LD py, LD pz) {
  const LD ux = LD(b.x) - a.x, uy = LD(b.y) - a.y, uz = LD(b.z) - a.z;
  const LD vx = LD(c.x) - a.x, vy = LD(c.y) - a.y, vz = LD(c.z) - a.z;
  LD nx = uy * vz - uz * vy, ny = uz * vx - ux * vz, nz = ux * vy - uy * vx;
  const LD len = std::sqrt(nx * nx + ny * ny + nz * nz);
  nx /= len, ny /= len, nz /= len;
  return nx * (px - a.x) + ny * (py - a.y) + nz * (pz - a.z);
}

template <typename P>
struct Floor {
  // A tilted parallelogram lattice cell at (D, D, D), cut into two triangles along a diagonal
  // they share: integer corners, so the two are exactly coplanar in float.
  Vec3f a, b, c, d;
  explicit Floor(float D)
      : a{D, D, D}, b{D + 8, D + 2, D}, c{D + 8, D + 3, D + 8}, d{D, D + 1, D + 8} {}
};

// Rays at the floor from above at every angle, to random points of both triangles: the hit
// point's bound reaches the plane, the offset origin is above it, and a ray leaving towards the
// upper side (shadow or reflection, grazing to steep) meets neither triangle.
template <typename P>
void check_floor(float distance, uint32_t seed) {
  using T = typename P::Real;
  const Floor<P> f(distance);
  std::mt19937 rng(seed);
  std::uniform_real_distribution<double> unit(0, 1);
  const Vec3<T> u = Vec3<T>(f.b) - Vec3<T>(f.a), v = Vec3<T>(f.d) - Vec3<T>(f.a);
  const Vec3<T> up = -normalize(cross(u, v));  // the side the rays come from
  uint64_t hits = 0;
  double worst = 0;
  for (int i = 0; i < 4000; ++i) {
    // A target point on the quad, near the shared diagonal half the time.
    double s = unit(rng), r = unit(rng);
    if (i % 2) r = s + (unit(rng) - 0.5) * 1e-3;
    r = r < 0 ? 0 : (r > 1 ? 1 : r);
    const Vec3<T> target = Vec3<T>(f.a) + u * T(s) + v * T(r);
    // From above, at an angle between grazing and vertical.
    const double elevation = 0.01 + 1.5 * unit(rng), azimuth = 6.283 * unit(rng);
    const Vec3<T> tu = normalize(u), tv = normalize(cross(up, tu));
    const Vec3<T> toward =
        normalize(tu * T(std::cos(azimuth) * std::cos(elevation)) +
                  tv * T(std::sin(azimuth) * std::cos(elevation)) + up * T(std::sin(elevation)));
    Ray<T> ray;
    ray.origin = target + toward * T(30);
    ray.dir = -toward;
    ray.dir = normalize(ray.dir);
    T t1 = 0, t2 = 0;
    const bool h1 = intersect_triangle<P>(f.a, f.b, f.c, ray, T(1e30f), &t1);
    const bool h2 = intersect_triangle<P>(f.a, f.c, f.d, ray, T(1e30f), &t2);
    if (!h1 && !h2) continue;
    ++hits;
    const bool first = h1 && (!h2 || t1 <= t2);
    const Vec3f &a = f.a, &b = first ? f.b : f.c, &c = first ? f.c : f.d;
    const SurfacePoint<T> sp = triangle_point<P>(a, b, c, ray, first ? t1 : t2);
    const Vec3<T> n = dot(sp.normal, ray.dir) < T(0) ? sp.normal : -sp.normal;
    const T off = offset_distance(n, sp.error);
    // The bound along the normal reaches the true plane.
    const LD dist = plane_distance(a, b, c, sp.p.x, sp.p.y, sp.p.z);
    ASSERT_LE(std::fabs(dist), LD(off)) << "hit " << i << " at " << distance;
    worst = std::max(worst, double(std::fabs(dist) / LD(off)));
    // The offset origin is off the plane on n's side: the signed distance along the plane's
    // normal, times the side n is on.
    const Vec3<T> o = offset_origin(sp.p, n, off);
    const LD side =
        plane_distance(a, b, c, LD(a.x) + n.x, LD(a.y) + n.y, LD(a.z) + n.z) > 0 ? 1 : -1;
    ASSERT_GT(plane_distance(a, b, c, o.x, o.y, o.z) * side, 0)
        << "hit " << i << " at " << distance;
    // Leaving upwards, from grazing to steep: neither the neighbour nor the triangle itself.
    for (double e : {1e-4, 1e-2, 0.1, 0.5, 1.4}) {
      Ray<T> out;
      out.origin = o;
      out.dir = normalize(tu * T(std::cos(e) * std::cos(azimuth + 1)) +
                          tv * T(std::cos(e) * std::sin(azimuth + 1)) + n * T(std::sin(e)));
      T t;
      EXPECT_FALSE((intersect_triangle<P>(f.a, f.b, f.c, out, T(1e30f), &t)))
          << "leaving at elevation " << e << " from hit " << i << " at " << distance << ": t " << t;
      EXPECT_FALSE((intersect_triangle<P, Query::Shadow>(f.a, f.c, f.d, out, T(1e30f), &t)))
          << "leaving at elevation " << e << " from hit " << i << " at " << distance << ": t " << t;
      if (::testing::Test::HasFailure()) return;
    }
  }
  EXPECT_GT(hits, 3000u);
  std::printf("[ spawning ] %s floor at %g: %llu hits, true plane at most %.2f of the bound\n",
              P::name, double(distance), (unsigned long long)hits, worst);
}

TEST(Spawning, CoplanarNeighboursAreNotHitFloat) {
  for (float d : {0.0f, 1e3f, 1e4f, 1e5f, 1e6f}) check_floor<Fp32>(d, 1);
}

TEST(Spawning, CoplanarNeighboursAreNotHitDouble) {
  for (float d : {0.0f, 1e3f, 1e5f}) check_floor<Fp64>(d, 2);
}

// A direction uniform on the sphere, in the test's precision.
template <typename T>
Vec3<T> random_direction(std::normal_distribution<double>& g, std::mt19937& rng) {
  return normalize(Vec3<T>(T(g(rng)), T(g(rng)), T(g(rng))));
}

// Spheres from tiny to huge, at and far from the origin: the paper's ground sphere among them.
const Vec4f kTestSpheres[] = {{0, 0, 0, 1},
                              {3, -2, 5, 1e-4f},
                              {1e5f, 1e5f, 1e5f, 1},
                              {0, -10004, 20, 10000},
                              {1e4f, 2e4f, -3e4f, 1e3f}};

// Random rays about one of kTestSpheres: its centre and radius in the test's precision, and the
// draws the checks make from one seed.
template <typename T>
struct SphereRays {
  SphereRays(const Vec4f& s, uint32_t seed) : rng(seed), c(T(s.x), T(s.y), T(s.z)), r(T(s.w)) {}
  Vec3<T> direction() { return random_direction<T>(g, rng); }
  double uniform() { return unit(rng); }
  // A unit vector across dir, to aim off the centre with.
  static Vec3<T> side(const Vec3<T>& dir) {
    return normalize(cross(dir, Vec3<T>(T(0.3), T(1), T(0.2))));
  }

  std::mt19937 rng;
  std::normal_distribution<double> g;
  std::uniform_real_distribution<double> unit{0, 1};
  const Vec3<T> c;
  const T r;
};

// The bounds of both roots of a ray/sphere hold the true root of the equation the code solves,
// |f + t d|^2 = r^2 with |d| = 1 and f = o - c exact, computed in long double from the same
// float inputs: for rays from outside aimed at and grazing the sphere, from inside it towards
// and away from its centre (where the far root is c / q, not q), and from points on it. The
// bound E of the root a query accepts is read off the shadow query, which accepts it exactly
// when t + E < t_max: the least such t_max, by bisection.
template <typename P>
void check_root_bounds(const Vec4f& s, uint32_t seed) {
  using T = typename P::Real;
  SphereRays<T> rays(s, seed);
  const Vec3<T>& c = rays.c;
  const T r = rays.r;
  uint64_t roots = 0, far_roots = 0;
  LD worst = 0;
  for (int i = 0; i < 4000; ++i) {
    const Vec3<T> dir = rays.direction();
    const Vec3<T> side = SphereRays<T>::side(dir);
    Ray<T> ray;
    // From outside (1.5-30 radii) aimed at the sphere, or from inside (0-0.999 radii) or on it,
    // towards its centre or any way.
    const double where = rays.uniform();
    const double dist = where < 0.4   ? 1.5 + 30 * rays.uniform()
                        : where < 0.8 ? 0.999 * rays.uniform()
                                      : 1;
    ray.origin = c - dir * (r * T(dist));
    ray.dir = where < 0.4 ? normalize(c + side * (r * T(rays.uniform())) - ray.origin)
              : where < 0.6 || where >= 0.8 ? dir
                                            : rays.direction();
    const LD fx = LD(ray.origin.x) - LD(c.x), fy = LD(ray.origin.y) - LD(c.y),
             fz = LD(ray.origin.z) - LD(c.z);
    const LD dx = ray.dir.x, dy = ray.dir.y, dz = ray.dir.z;
    const LD b = fx * dx + fy * dy + fz * dz;
    const LD lx = fx - dx * b, ly = fy - dy * b, lz = fz - dz * b;
    const LD disc = LD(r) * LD(r) - (lx * lx + ly * ly + lz * lz);
    if (disc < 0) continue;  // no true root to compare with
    const LD q = b > 0 ? -(b + std::sqrt(disc)) : std::sqrt(disc) - b;
    const LD cq = (fx * fx + fy * fy + fz * fz - LD(r) * LD(r)) / q;
    for (bool far_only : {false, true}) {
      T t;
      if (!intersect_sphere<P>(s, ray, far_only, T(3.0e38f), &t)) continue;
      const LD true_t = std::fabs(LD(t) - q) < std::fabs(LD(t) - cq) ? q : cq;
      // The least t_max the shadow query accepts t under, t + E.
      LD lo = t, hi = 4 * LD(t) + 1;
      T t_shadow;
      if (!intersect_sphere<P, Query::Shadow>(s, ray, far_only, T(hi), &t_shadow)) continue;
      while (hi - lo > (hi - LD(t)) * 1e-4L + 1e-30L) {
        const LD mid = (lo + hi) / 2;
        (intersect_sphere<P, Query::Shadow>(s, ray, far_only, T(mid), &t_shadow) ? hi : lo) = mid;
      }
      const LD bound = hi - LD(t), error = std::fabs(LD(t) - true_t);
      ++roots;
      far_roots += far_only;
      worst = std::max(worst, error / bound);
      ASSERT_LE(error, bound) << (far_only ? "far" : "near") << " root " << double(t) << " off by "
                              << double(error) << ", bound " << double(bound) << ", true "
                              << double(true_t) << ", ray " << i << " from " << dist << " radii";
    }
  }
  std::printf(
      "[ spawning ] %s sphere r %g at %g: %llu roots (%llu far), true root at most %.2f "
      "of the bound\n",
      P::name, double(r), double(length(c)), (unsigned long long)roots,
      (unsigned long long)far_roots, double(worst));
  EXPECT_GT(far_roots, 2000u);
}

TEST(Spawning, SphereRootBoundsHoldTheTrueRoots) {
  for (const Vec4f& s : kTestSpheres) {
    check_root_bounds<Fp32>(s, 5);
    check_root_bounds<Fp64>(s, 6);
  }
}

// The quick acceptance (a root far above its bound, tested without division) decides exactly
// as the full bound does: the same hit or miss, the same root, for closest-hit and shadow
// queries, with rays from far away, from just off the surface (where the quick test must give
// way to the full one), from on it and from inside, and shadow limits near the root.
template <typename P>
void check_quick_acceptance(const Vec4f& s, uint32_t seed) {
  using T = typename P::Real;
  SphereRays<T> rays(s, seed);
  const Vec3<T>& c = rays.c;
  const T r = rays.r;
  uint64_t decisions = 0, far_hits = 0;
  for (int i = 0; i < 20000; ++i) {
    const Vec3<T> dir = rays.direction();
    const Vec3<T> side = SphereRays<T>::side(dir);
    // Distance of the origin from the centre in radii: far, just outside (1 + 1e-7 to 1 + 1e-2),
    // on the surface, or inside.
    const double where = rays.uniform();
    const double dist = where < 0.3   ? 1.5 + 30 * rays.uniform()
                        : where < 0.6 ? 1 + std::pow(10.0, -7 + 5 * rays.uniform())
                        : where < 0.8 ? 1
                                      : 0.999 * rays.uniform();
    Ray<T> ray;
    ray.origin = c - dir * (r * T(dist));
    ray.dir =
        where < 0.6 ? normalize(c + side * (r * T(rays.uniform())) - ray.origin) : rays.direction();
    for (bool far_only : {false, true}) {
      T t_full, t_quick;
      const bool full =
          intersect_sphere<P, Query::Closest, false>(s, ray, far_only, T(3.0e38f), &t_full);
      const bool quick_hit = intersect_sphere<P>(s, ray, far_only, T(3.0e38f), &t_quick);
      ++decisions;
      ASSERT_EQ(full, quick_hit) << "closest-hit decision, ray " << i << " from " << dist
                                 << " radii, far_only " << far_only;
      if (!full) continue;
      ASSERT_EQ(t_full, t_quick) << "ray " << i;
      far_hits += where < 0.3;
      // Shadow limits from just above the root to twice it.
      for (double above : {1e-6, 1e-4, 1e-3, 1e-2, 0.03, 0.05, 0.0625, 0.07, 1.0}) {
        const T t_max = T(double(t_full) * (1 + above));
        T ts_full = 0, ts_quick = 0;
        const bool sf =
            intersect_sphere<P, Query::Shadow, false>(s, ray, far_only, t_max, &ts_full);
        const bool sq = intersect_sphere<P, Query::Shadow>(s, ray, far_only, t_max, &ts_quick);
        ++decisions;
        ASSERT_EQ(sf, sq) << "shadow decision at t_max = t (1 + " << above << "), ray " << i;
        if (sf) {  // braces: ASSERT_EQ is an if/else of its own
          ASSERT_EQ(ts_full, ts_quick) << "ray " << i;
        }
      }
    }
  }
  std::printf("[ spawning ] %s sphere r %g at %g: %llu decisions, the same both ways\n", P::name,
              double(r), double(length(c)), (unsigned long long)decisions);
  EXPECT_GT(far_hits, 1000u);
}

TEST(Spawning, QuickRootAcceptanceDecidesAsTheFullBound) {
  for (const Vec4f& s : kTestSpheres) {
    check_quick_acceptance<Fp32>(s, 7);
    check_quick_acceptance<Fp64>(s, 8);
  }
}

// Rays at a sphere from all around, at radii and distances from tiny to huge: the reprojected
// point's bound reaches the true sphere, the offset origin is outside it, and a ray leaving
// outwards misses the sphere's coincident twin.
template <typename P>
void check_sphere(const Vec4f& s, uint32_t seed) {
  using T = typename P::Real;
  SphereRays<T> rays(s, seed);
  const Vec3<T>& c = rays.c;
  const T r = rays.r;
  uint64_t hits = 0;
  for (int i = 0; i < 3000; ++i) {
    const Vec3<T> dir = rays.direction();
    // Aimed at the sphere, from 1.5 to 30 radii away, more or less grazing.
    const Vec3<T> side = SphereRays<T>::side(dir);
    Ray<T> ray;
    ray.origin = c - dir * (r * T(1.5 + 30 * rays.uniform())) + side * (r * T(rays.uniform()));
    ray.dir = normalize(c + side * (r * T(0.999 * rays.uniform())) - ray.origin);
    T t;
    if (!intersect_sphere<P>(s, ray, false, T(3.0e38f), &t)) continue;
    ++hits;
    const SurfacePoint<T> sp = sphere_point<P>(s, ray, t);
    const T off = offset_distance(sp.normal, sp.error);
    const auto true_radius_minus = [&](const Vec3<T>& q) {
      const LD x = LD(q.x) - s.x, y = LD(q.y) - s.y, z = LD(q.z) - s.z;
      return std::sqrt(x * x + y * y + z * z) - LD(s.w);
    };
    ASSERT_LE(std::fabs(true_radius_minus(sp.p)), LD(off)) << "hit " << i;
    const Vec3<T> o = offset_origin(sp.p, sp.normal, off);
    ASSERT_GT(true_radius_minus(o), 0) << "hit " << i;
    // Leaving outwards, tangent to steep, the same sphere written again is not hit.
    for (double e : {1e-5, 1e-2, 0.3, 1.5}) {
      const Vec3<T> tangent = normalize(cross(sp.normal, side));
      Ray<T> out;
      out.origin = o;
      out.dir = normalize(tangent * T(std::cos(e)) + sp.normal * T(std::sin(e)));
      EXPECT_FALSE((intersect_sphere<P>(s, out, false, T(3.0e38f), &t)))
          << "twin hit at t " << t << " leaving hit " << i << " at elevation " << e;
      EXPECT_FALSE((intersect_sphere<P, Query::Shadow>(s, out, false, T(3.0e38f), &t)));
      if (::testing::Test::HasFailure()) return;
    }
    // Leaving inwards from the inner side: the twin's far root, a chord away.
    const Vec3<T> inner = offset_origin(sp.p, -sp.normal, off);
    Ray<T> in;
    in.origin = inner;
    in.dir = normalize(-sp.normal + side * T(0.5));
    ASSERT_TRUE(intersect_sphere<P>(s, in, false, T(3.0e38f), &t));
    EXPECT_GT(t, r * T(0.5));
  }
  EXPECT_GT(hits, 2000u);
}

TEST(Spawning, CoincidentSpheresDoNotShadowEachOther) {
  for (const Vec4f& s : kTestSpheres) {
    check_sphere<Fp32>(s, 3);
    check_sphere<Fp64>(s, 4);
  }
}

// A shadow ray to a light lying on a triangle or a sphere is not blocked by it, a closest-hit
// query still finds it (the end rule is the shadow query's alone), and a surface a real
// distance before the light blocks as before.
TEST(Spawning, SurfacesThroughTheLightDoNotShadowIt) {
  const Vec3f a{-5, 0, -5}, b{5, 0, -5}, c{0, 0, 5};
  for (float height : {0.5f, 3.0f, 40.0f}) {
    for (const Vec3f light : {Vec3f{0, 0, 0}, Vec3f{1.25f, 0, 0.5f}}) {  // on the triangle
      Ray<float> ray;
      ray.origin = {2, height, -1};
      const Vec3f d = light - ray.origin;
      const float dist = length(d);
      ray.dir = d * (1.0f / dist);
      float t;
      EXPECT_FALSE((intersect_triangle<Fp32, Query::Shadow>(a, b, c, ray, dist, &t)));
      EXPECT_TRUE((intersect_triangle<Fp32>(a, b, c, ray, 2 * dist, &t)));
      EXPECT_FALSE((intersect_triangle<Fp32, Query::Shadow>(
          a, b, c, ray, dist * (1 - 64 * gamma_bound<float>(1)), &t)));
      EXPECT_TRUE((intersect_triangle<Fp32, Query::Shadow>(a, b, c, ray, dist * 1.01f, &t)));
    }
  }
  const Vec4f s{0, 1, 0, 1};
  Ray<float> ray;
  ray.origin = {4, 5, 1};
  const Vec3f light{0, 2, 0};  // the sphere's top
  const Vec3f d = light - ray.origin;
  const float dist = length(d);
  ray.dir = d * (1.0f / dist);  // arrives from above the tangent plane: no chord before it
  float t;
  EXPECT_FALSE((intersect_sphere<Fp32, Query::Shadow>(s, ray, false, dist, &t)));
  EXPECT_TRUE((intersect_sphere<Fp32, Query::Shadow>(s, ray, false, dist * 1.1f, &t)));
}

// A light at the shaded point, or in its tangent plane, gives nothing, and never a NaN: the
// floor at y = 0 under a point light on it, seen straight down through the light itself.
TEST(Spawning, ALightOnTheSurfaceGivesNothingAndNoNan) {
  Scene scene;
  scene.vertices = {{-4, 0, -4}, {4, 0, -4}, {4, 0, 4}, {-4, 0, 4}, {0, 0, 0}};
  scene.triangles = {{4, 0, 1}, {4, 1, 2}, {4, 2, 3}, {4, 3, 0}};  // fan around the origin
  scene.triangle_material = {0, 0, 0, 0};
  Material m;
  m.diffuse = {1, 1, 1};
  m.ka = 0.25f;
  m.kd = 1;
  scene.materials = {m};
  Light point;
  point.kind = LightKind::Point;
  point.position = {0, 0, 0};
  point.intensity = 100;
  Light spot = point;
  spot.kind = LightKind::Spot;
  spot.position = {1, 0, 1};
  spot.direction = {0, -1, 0};
  spot.cos_inner = 0.9f;
  spot.cos_outer = 0.5f;
  scene.lights = {point, spot};
  scene.ambient = {1, 1, 1};
  scene.camera.position = {0, 6, 0};
  scene.camera.forward = {0, -1, 0};
  scene.camera.up = {0, 0, 1};
  scene.camera.right = {1, 0, 0};
  scene.camera.vfov_degrees = 90;
  const SceneView view = scene.view();
  for (int precision = 0; precision < 2; ++precision) {
    for (uint32_t x : {15u, 30u, 40u, 41u, 55u}) {
      uint64_t rays = 0;
      // 81 x 81: pixel 40 is the centre, whose ray meets the floor exactly at the light.
      const Vec3d c = precision == 0
                          ? Vec3d(render_pixel<Fp32>(view, 81, 81, x, 40, 1, 1, 7, &rays))
                          : render_pixel<Fp64>(view, 81, 81, x, 40, 1, 1, 7, &rays);
      EXPECT_TRUE(std::isfinite(c.x) && std::isfinite(c.y) && std::isfinite(c.z));
      EXPECT_EQ(c.x, 0.25) << "pixel " << x << (precision ? " fp64" : " fp32");
    }
  }
}

}  // namespace
}  // namespace raylab
