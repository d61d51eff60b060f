// Unit tests of the shared core: random numbers, intersection, camera, shading, images.
#include <gtest/gtest.h>

#include <array>
#include <cmath>
#include <cstdio>
#include <filesystem>
#include <random>
#include <set>
#include <utility>
#include <vector>

#include "renderers/core/image_compare.h"
#include "renderers/core/image_io.h"
#include "renderers/core/tracer.h"
#include "renderers/scene/scene.h"

namespace raylab {
namespace {

// ---- random numbers ----

TEST(Philox, MatchesTheKnownAnswerOfRandom123) {
  // Random123's kat_vectors: philox4x32 10 rounds, counter 0, key 0.
  const Random4 r = philox4x32_10(0, 0, 0, 0, 0, 0);
  EXPECT_EQ(r.v[0], 0x6627e8d5u);
  EXPECT_EQ(r.v[1], 0xe169c58du);
  EXPECT_EQ(r.v[2], 0xbc57ac4cu);
  EXPECT_EQ(r.v[3], 0x9b00dbd8u);
  // All ones.
  const Random4 s = philox4x32_10(~0u, ~0u, ~0u, ~0u, ~0u, ~0u);
  EXPECT_EQ(s.v[0], 0x408f276du);
  EXPECT_EQ(s.v[1], 0x41c83b0eu);
  EXPECT_EQ(s.v[2], 0xa20bc7c6u);
  EXPECT_EQ(s.v[3], 0x6d5451fdu);
}

TEST(Philox, UnitFloatsAreInRangeAndExactInDouble) {
  EXPECT_EQ(to_unit_float(0), 0.0f);
  EXPECT_LT(to_unit_float(~0u), 1.0f);
  const float f = to_unit_float(0x12345678u);
  EXPECT_EQ(double(f), double(0x12345678u >> 8) / 16777216.0);
}

TEST(Philox, DecisionsDrawDifferentNumbersAndAreUniform) {
  const RngKey key{42, 1234, 3};
  std::set<uint32_t> firsts;
  for (Purpose p : {Purpose::PixelJitter, Purpose::AreaLightSample, Purpose::GlossyReflection,
                    Purpose::GlossyRefraction})
    for (uint32_t node : {1u, 2u, 3u}) firsts.insert(draw(key, node, p).v[0]);
  EXPECT_EQ(firsts.size(), 12u);
  double sum = 0, sum_sq = 0;
  const int n = 40000;
  for (int i = 0; i < n; ++i) {
    const double u = to_unit_float(draw({7, uint32_t(i), 0}, 1, Purpose::PixelJitter).v[1]);
    sum += u;
    sum_sq += u * u;
  }
  EXPECT_NEAR(sum / n, 0.5, 0.01);
  EXPECT_NEAR(sum_sq / n - (sum / n) * (sum / n), 1.0 / 12, 0.005);
}

// ---- intersection ----

Ray<double> ray_d(Vec3d o, Vec3d d) {
  Ray<double> r;
  r.origin = o;
  r.dir = normalize(d);
  return r;
}

TEST(SphereIntersection, HitsFromOutsideAndInside) {
  const Vec4f s{0, 0, 5, 1};
  double t = 0;
  ASSERT_TRUE(intersect_sphere<Fp64>(s, ray_d({0, 0, 0}, {0, 0, 1}), false, 1e30, &t));
  EXPECT_DOUBLE_EQ(t, 4.0);
  ASSERT_TRUE(intersect_sphere<Fp64>(s, ray_d({0, 0, 5}, {0, 0, 1}), false, 1e30, &t));
  EXPECT_DOUBLE_EQ(t, 1.0);  // from the centre: the exit, not "no hit" as in the paper
  EXPECT_FALSE(intersect_sphere<Fp64>(s, ray_d({0, 0, 0}, {0, 0, -1}), false, 1e30, &t));
  EXPECT_FALSE(intersect_sphere<Fp64>(s, ray_d({0, 2, 0}, {0, 0, 1}), false, 1e30, &t));
  EXPECT_FALSE(intersect_sphere<Fp64>(s, ray_d({0, 0, 0}, {0, 0, 1}), false, 3.9, &t));
}

TEST(SphereIntersection, FarOnlyFindsTheExitOfARayLeavingTheSurfaceInwards) {
  const Vec4f s{0, 0, 5, 1};
  float t = 0;
  Ray<float> r;
  r.origin = {0, 0, 4};
  r.dir = {0, 0, 1};
  ASSERT_TRUE(intersect_sphere<Fp32>(s, r, true, 1e30f, &t));
  EXPECT_NEAR(t, 2.0f, 1e-6f);
}

TEST(SphereIntersection, HugeSphereKeepsItsDigitsInFloat) {
  // The paper's ground: radius 10000 centred at y = -10004. A ray down from y = 1 must hit at
  // y = -4 to within a float step there, where b^2 - c would lose everything.
  const Vec4f ground{0, -10004, 20, 10000};
  Ray<float> r;
  r.origin = {0, 1, 20};
  r.dir = {0, -1, 0};
  float t = 0;
  ASSERT_TRUE(intersect_sphere<Fp32>(ground, r, false, 1e30f, &t));
  EXPECT_NEAR(t, 5.0f, 2e-3f);
}

TEST(SphereIntersection, GrazingRayTouchesOrMissesWithoutNan) {
  const Vec4f s{0, 1, 5, 1};
  double t = 0;
  const bool hit = intersect_sphere<Fp64>(s, ray_d({0, 0, 0}, {0, 0, 1}), false, 1e30, &t);
  if (hit) {
    EXPECT_TRUE(std::isfinite(t));
  }
  EXPECT_FALSE(intersect_sphere<Fp64>(s, ray_d({0, -1e-9, 0}, {0, 0, 1}), false, 1e30, &t));
}

TEST(TriangleIntersection, HitsInsideMissesOutside) {
  const Vec3f a{-1, -1, 5}, b{1, -1, 5}, c{0, 1, 5};
  double t = 0;
  ASSERT_TRUE(intersect_triangle<Fp64>(a, b, c, ray_d({0, 0, 0}, {0, 0, 1}), 1e30, &t));
  EXPECT_DOUBLE_EQ(t, 5.0);
  ASSERT_TRUE(intersect_triangle<Fp64>(a, b, c, ray_d({0, 0, 10}, {0, 0, -1}), 1e30, &t));  // back
  EXPECT_FALSE(intersect_triangle<Fp64>(a, b, c, ray_d({2, 0, 0}, {0, 0, 1}), 1e30, &t));
  EXPECT_FALSE(intersect_triangle<Fp64>(a, b, c, ray_d({0, 0, 6}, {0, 0, 1}), 1e30, &t));
}

TEST(TriangleIntersection, SharedEdgeIsWatertight) {
  // Two triangles sharing the diagonal of a skewed quad; rays along the diagonal must hit one.
  const Vec3f p0{-1.3f, -0.7f, 3.1f}, p1{1.1f, -0.9f, 2.9f}, p2{0.9f, 1.2f, 3.3f},
      p3{-1.05f, 0.95f, 3.0f};
  int misses = 0;
  for (int i = 1; i < 2000; ++i) {
    const float s = float(i) / 2000.0f;
    const Vec3f on_edge = p0 + (p2 - p0) * s;
    Ray<float> r;
    r.origin = {0.013f, -0.021f, -1.0f};
    r.dir = normalize(on_edge - r.origin);
    float t = 0;
    const bool hit = intersect_triangle<Fp32>(p0, p1, p2, r, 1e30f, &t) ||
                     intersect_triangle<Fp32>(p0, p2, p3, r, 1e30f, &t);
    if (!hit) ++misses;
  }
  EXPECT_EQ(misses, 0);
}

// intersect_triangle's inside test on ray_triangle's edge functions computed as nvcc computes
// them by default (--fmad=true): each product contracted with the subtraction that takes it,
// the shear p.x - s.x p.z into fma(-s.x, p.z, p.x), and, unless `rounded_edges`, each edge
// function a * b - c * d into fma(a, b, -(c * d)); with `rounded_edges`, edge_function's products
// rounded on their own, as the device computes them now. Whether the ray meets the triangle's
// plane inside it.
template <typename T>
bool inside_as_nvcc_computes(const Vec3f& a, const Vec3f& b, const Vec3f& c, const Ray<T>& ray,
                             bool rounded_edges) {
  const T ax = std::fabs(ray.dir.x), ay = std::fabs(ray.dir.y), az = std::fabs(ray.dir.z);
  const int kz = ax > ay ? (ax > az ? 0 : 2) : (ay > az ? 1 : 2);
  int kx = kz == 2 ? 0 : kz + 1, ky = kx == 2 ? 0 : kx + 1;
  if (ray.dir[kz] < T(0)) std::swap(kx, ky);
  const T sz = T(1) / ray.dir[kz], sx = ray.dir[kx] * sz, sy = ray.dir[ky] * sz;
  const auto shear = [&](const Vec3f& v) {
    const Vec3<T> p = Vec3<T>(v) - ray.origin;
    return std::pair<T, T>(std::fma(-sx, p[kz], p[kx]), std::fma(-sy, p[kz], p[ky]));
  };
  const auto [Ax, Ay] = shear(a);
  const auto [Bx, By] = shear(b);
  const auto [Cx, Cy] = shear(c);
  const auto edge = [&](T px, T py, T qx, T qy) {
    return rounded_edges ? edge_function(px, py, qx, qy) : std::fma(px, qy, -(py * qx));
  };
  const T U = edge(Cx, Cy, Bx, By), V = edge(Ax, Ay, Cx, Cy), W = edge(Bx, By, Ax, Ay);
  return !((U < T(0) || V < T(0) || W < T(0)) && (U > T(0) || V > T(0) || W > T(0)));
}

// The floor and camera of scenes/hard/light-on-surface.json: a 4 x 4 grid of cells of side 4
// at y = 0, each cut along its diagonal, seen straight down from 6 above at 90 degrees. At
// 160 x 90 (the spawning cases' size) and 161 x 91 (the scene's own) many pixel centres look
// exactly along the diagonals, where a shared edge's two products are equal in the ray's frame.
// Every ray that lands on the floor hits one of its triangles, as the host computes them and as
// the device now does; with the edge functions contracted into fmas, rays through the diagonals
// miss both triangles where the product's rounding error is negative: the black pixels every
// CUDA variant drew on that floor before edge_function. (lost_x, lost_y) is the first such pixel
// the GPU tests reported at that size and precision (tests/gpu/cuda_variants_test.cpp, at
// 73a4e0a), and this emulation of nvcc's arithmetic loses it too.
template <typename P>
void check_light_on_surface_floor(uint32_t width, uint32_t height, uint32_t lost_x,
                                  uint32_t lost_y) {
  using T = typename P::Real;
  Scene scene;
  scene.camera.position = {0, 6, 0};
  scene.camera.forward = {0, -1, 0};
  scene.camera.up = {0, 0, 1};
  scene.camera.right = {1, 0, 0};
  scene.camera.vfov_degrees = 90;
  for (int j = 0; j < 5; ++j)
    for (int i = 0; i < 5; ++i) scene.add_vertex({-8.0f + 4 * i, 0, -8.0f + 4 * j});
  std::vector<std::array<uint32_t, 3>> triangles;
  for (uint32_t j = 0; j < 4; ++j)
    for (uint32_t i = 0; i < 4; ++i) {
      const uint32_t a = 5 * j + i;  // the scene's faces: (a, a + 1, a + 6) and (a, a + 6, a + 5)
      triangles.push_back({a, a + 1, a + 6});
      triangles.push_back({a, a + 6, a + 5});
    }
  const SceneView view = scene.view();
  uint32_t on_floor = 0, misses = 0, device_misses = 0, contracted_misses = 0;
  bool lost_on_floor = false, lost = false;
  for (uint32_t y = 0; y < height; ++y)
    for (uint32_t x = 0; x < width; ++x) {
      const Ray<T> ray = camera_ray<P>(view.camera, width, height, x, y, 1, RngKey{0, 0, 0});
      // Where it meets y = 0, kept well inside the floor's edges.
      const double s = -6.0 / double(ray.dir.y);
      if (std::fabs(s * double(ray.dir.x)) > 7.9 || std::fabs(s * double(ray.dir.z)) > 7.9)
        continue;
      ++on_floor;
      bool hit = false, device_hit = false, contracted_hit = false;
      for (const auto& t : triangles) {
        const Vec3f &a = scene.vertices[t[0]], &b = scene.vertices[t[1]], &c = scene.vertices[t[2]];
        T t_hit;
        hit = hit || intersect_triangle<P>(a, b, c, ray, T(3.0e38f), &t_hit);
        device_hit = device_hit || inside_as_nvcc_computes(a, b, c, ray, true);
        contracted_hit = contracted_hit || inside_as_nvcc_computes(a, b, c, ray, false);
      }
      misses += !hit;
      device_misses += !device_hit;
      contracted_misses += !contracted_hit;
      if (x == lost_x && y == lost_y) {
        lost_on_floor = true;
        lost = !contracted_hit;
      }
    }
  EXPECT_GT(on_floor, width * height / 2);
  EXPECT_EQ(misses, 0u) << P::name << " " << width << " x " << height;
  EXPECT_EQ(device_misses, 0u) << P::name << " " << width << " x " << height;
  // The failure mode itself, so that this test keeps looking at rays exactly through the edges.
  EXPECT_TRUE(lost_on_floor && lost) << P::name << " " << width << " x " << height << ": pixel ("
                                     << lost_x << ", " << lost_y << ") not lost to contraction";
  std::printf("[ edges    ] %s %u x %u: %u rays on the floor, %u lost with contracted edges\n",
              P::name, width, height, on_floor, contracted_misses);
}

TEST(TriangleIntersection, FloorDiagonalsAreWatertightAsNvccComputesThem) {
  check_light_on_surface_floor<Fp32>(160, 90, 64, 0);
  check_light_on_surface_floor<Fp64>(160, 90, 34, 0);
  check_light_on_surface_floor<Fp32>(161, 91, 32, 2);
  check_light_on_surface_floor<Fp64>(161, 91, 21, 13);
}

// edge_function's value for the edge the other way round is exactly its negation (up to the sign
// of a zero, which the inside test does not read), on coordinates of every magnitude. A host
// build that contracted a * b - c * d (-mfma, or -march=native, with GCC's default
// -ffp-contract=fast) would fail this, and the test above.
TEST(TriangleIntersection, EdgeFunctionIsExactlyAntisymmetric) {
  std::mt19937 rng(3);
  std::uniform_real_distribution<float> unit(-1.0f, 1.0f);
  std::uniform_int_distribution<int> exponent(-30, 30);
  const auto draw = [&] { return std::ldexp(unit(rng), exponent(rng)); };
  for (int i = 0; i < 100000; ++i) {
    const float px = draw(), py = draw(), qx = draw(), qy = draw();
    const float e = edge_function(px, py, qx, qy);
    ASSERT_EQ(-e, edge_function(qx, qy, px, py)) << "draw " << i;
    const double d = edge_function(double(px), double(py), double(qx) / 3, double(qy) / 7);
    ASSERT_EQ(-d, edge_function(double(qx) / 3, double(qy) / 7, double(px), double(py)))
        << "draw " << i;
  }
}

// ---- camera and shading ----

Scene plane_under_light(float light_height) {
  Scene scene;
  Material m;
  m.diffuse = {0.5f, 0.5f, 0.5f};
  m.ka = 0.2f;
  m.kd = 0.8f;
  scene.add_material(m);
  const uint32_t a = scene.add_vertex({-100, 0, -100}), b = scene.add_vertex({100, 0, -100}),
                 c = scene.add_vertex({100, 0, 100}), d = scene.add_vertex({-100, 0, 100});
  scene.add_triangle(a, b, c, 0);
  scene.add_triangle(a, c, d, 0);
  Light light;
  light.kind = LightKind::Point;
  light.position = {0, light_height, 0};
  light.intensity = 4.0f;
  scene.lights.push_back(light);
  scene.ambient = {1, 1, 1};
  scene.camera = camera_look_at({0, 5, -5}, {0, 0, 0}, {0, 1, 0}, 30, 64, 64);
  return scene;
}

TEST(Camera, CentreRayLooksAlongForward) {
  Scene scene;
  scene.camera = camera_from_euler({0, 20, -20}, 30, 0, 30, 1280, 720);
  const SceneView view = scene.view();
  // The paper's camera: (0,0,1) rotated 30 degrees down is (0, -0.5, 0.866).
  EXPECT_NEAR(view.camera.forward.y, -0.5f, 1e-6f);
  EXPECT_NEAR(view.camera.forward.z, 0.8660254f, 1e-6f);
  // A 2 x 2 image's pixel centres are symmetric about forward.
  const Ray<double> r00 = camera_ray<Fp64>(view.camera, 2, 2, 0, 0, 1, {1, 0, 0});
  const Ray<double> r11 = camera_ray<Fp64>(view.camera, 2, 2, 1, 1, 1, {1, 0, 0});
  const Vec3d mid = normalize(r00.dir + r11.dir);
  EXPECT_NEAR(mid.y, -0.5, 1e-6);
  EXPECT_GT(r00.dir.y, r11.dir.y);  // row 0 is the top
  EXPECT_LT(r00.dir.x, r11.dir.x);  // column 0 is the left
}

TEST(Shading, PointLightAboveAPlaneGivesLambertOverRSquared) {
  const Scene scene = plane_under_light(2.0f);
  const SceneView view = scene.view();
  Tracer<Fp64> tracer(view, {1, 0, 0}, 1);
  // Straight down onto the point below the light: N.L = 1, r = 2.
  const Vec3d c = tracer.trace(ray_d({0, 1, 0}, {0, -1, 0}), 1, 1);
  const double expected = 0.5 * 0.2 * 1.0 + 0.5 * 0.8 * 1.0 * 4.0 / 4.0;
  EXPECT_NEAR(c.x, expected, 1e-7);  // the material's floats, not the decimals
  EXPECT_EQ(tracer.rays, 2u);        // the camera ray and one shadow ray
}

TEST(Shading, LightBelowTheSurfaceGivesAmbientOnly) {
  Scene scene = plane_under_light(-2.0f);
  const SceneView view = scene.view();
  Tracer<Fp64> tracer(view, {1, 0, 0}, 1);
  // Seen from above, the light is on the other side: no shadow ray, no diffuse.
  const Vec3d c = tracer.trace(ray_d({0.5, 1, 0}, {0, -1, 0}), 1, 1);
  EXPECT_NEAR(c.x, double(0.5f) * double(0.2f), 1e-12);
  EXPECT_EQ(tracer.rays, 1u);
}

TEST(Shading, OccluderBetweenPointAndLightShadows) {
  Scene scene = plane_under_light(4.0f);
  Material blocker;
  scene.add_sphere({0, 2, 0}, 0.5f, scene.add_material(blocker));
  const SceneView view = scene.view();
  Tracer<Fp64> tracer(view, {1, 0, 0}, 1);
  const Vec3d c = tracer.trace(ray_d({0.01, 0.5, 0}, {0, -1, 0}), 1, 1);
  EXPECT_NEAR(c.x, double(0.5f) * double(0.2f), 1e-12);
}

TEST(Shading, TotalInternalReflectionGivesNoNan) {
  Scene scene;
  Material glass;
  glass.transparency = 1.0f;
  glass.ior = 2.4f;
  glass.kd = 0;
  glass.ka = 0;
  scene.add_sphere({0, 0, 0}, 1.0f, scene.add_material(glass));
  scene.background = {0.3f, 0.6f, 0.9f};
  const SceneView view = scene.view();
  for (int i = 0; i < 200; ++i) {
    const double y = -0.999 + i * 0.00999;
    Tracer<Fp32> tracer(view, {1, uint32_t(i), 0}, 12);
    Ray<float> r;
    r.origin = {0, float(y), -5};
    r.dir = {0, 0, 1};
    const Vec3f c = tracer.trace(r, 1, 1);
    ASSERT_TRUE(std::isfinite(c.x) && std::isfinite(c.y) && std::isfinite(c.z)) << "y " << y;
  }
}

TEST(Shading, AreaLightSamplesAreStratifiedOverTheRectangle) {
  // A 2 x 2 area light seen from a point straight below: with n x n samples, the mean of the
  // sampled N.L must approach the integral, and a fully blocked point gets exactly ambient.
  Scene scene = plane_under_light(3.0f);
  scene.lights[0].kind = LightKind::Area;
  scene.lights[0].u_axis = {2, 0, 0};
  scene.lights[0].v_axis = {0, 0, 2};
  scene.lights[0].samples = 4;
  scene.lights[0].intensity = 1.0f;
  const SceneView view = scene.view();
  Tracer<Fp64> tracer(view, {3, 0, 0}, 1);
  const Vec3d c = tracer.trace(ray_d({0, 1, 0}, {0, -1, 0}), 1, 1);
  EXPECT_EQ(tracer.rays, 1u + 16u);
  EXPECT_GT(c.x, 0.5 * 0.2 + 0.5 * 0.8 * 0.95);
  EXPECT_LE(c.x, 0.5 * 0.2 + 0.5 * 0.8 * 1.0);
}

// ---- images ----

TEST(Images, PfmRoundTripIsExactAndPngIsWithinOneStep) {
  Image image{5, 3};
  for (uint32_t y = 0; y < 3; ++y)
    for (uint32_t x = 0; x < 5; ++x) image.at(x, y) = {x * 0.2f, y * 0.4f, 0.123456f};
  const auto dir = std::filesystem::temp_directory_path();
  write_pfm(image, (dir / "raylab_core_test.pfm").string());
  const Image pfm = read_pfm((dir / "raylab_core_test.pfm").string());
  EXPECT_EQ(compare_images(pfm, image).max_abs, 0.0);
  write_png(image, (dir / "raylab_core_test.png").string());
  const Image png = read_png((dir / "raylab_core_test.png").string());
  EXPECT_LT(compare_images(png, image).max_abs, 0.01);
  EXPECT_THROW(read_pfm((dir / "raylab_core_test.png").string()), std::runtime_error);
  EXPECT_THROW(write_image(image, (dir / "x.bmp").string()), std::runtime_error);
}

TEST(Images, ComparisonStatistics) {
  Image a{2, 1}, b{2, 1};
  a.pixels = {{0.5f, 0.5f, 0.5f}, {0.5f, 0.5f, 0.5f}};
  b.pixels = {{0.5f, 0.5f, 0.5f}, {0.6f, 0.5f, 0.5f}};
  const ImageError e = compare_images(a, b);
  EXPECT_NEAR(e.max_abs, 0.1, 1e-6);
  EXPECT_NEAR(e.rmse, std::sqrt(0.01 / 6), 1e-6);
  EXPECT_EQ(e.differing_pixels, 1u);
  EXPECT_NEAR(e.psnr_db, 10 * std::log10(6 / 0.01), 1e-3);
  a.pixels[0].y = std::nanf("");
  EXPECT_EQ(compare_images(a, b).nan_or_inf, 1u);
  EXPECT_TRUE(std::isinf(compare_images(b, b).psnr_db));
  EXPECT_THROW(compare_images(a, Image{3, 1}), std::invalid_argument);
}

}  // namespace
}  // namespace raylab
