// The generator's distribution and determinism, and save -> load giving back every bit.
#include <gtest/gtest.h>

#include <cmath>
#include <cstdio>
#include <cstring>
#include <filesystem>
#include <random>
#include <string>

#include "renderers/scene/generator.h"
#include "renderers/scene/scene_json.h"
#include "renderers/scene/validate.h"

namespace raylab {
namespace {

uint32_t bits(float f) {
  uint32_t b;
  std::memcpy(&b, &f, sizeof b);
  return b;
}

// Compares raw bytes: exactness means bit-identical floats, and -0 is not +0.
template <typename T>
void expect_same_bytes(const std::vector<T>& a, const std::vector<T>& b, const char* what) {
  ASSERT_EQ(a.size(), b.size()) << what;
  for (size_t i = 0; i < a.size(); ++i)
    ASSERT_EQ(std::memcmp(&a[i], &b[i], sizeof(T)), 0) << what << "[" << i << "] differs";
}

void expect_identical(const Scene& a, const Scene& b) {
  expect_same_bytes(a.spheres, b.spheres, "spheres");
  expect_same_bytes(a.sphere_material, b.sphere_material, "sphere_material");
  expect_same_bytes(a.vertices, b.vertices, "vertices");
  expect_same_bytes(a.triangles, b.triangles, "triangles");
  expect_same_bytes(a.triangle_material, b.triangle_material, "triangle_material");
  expect_same_bytes(a.materials, b.materials, "materials");
  expect_same_bytes(a.lights, b.lights, "lights");
  expect_same_bytes(std::vector<Vec3f>{a.ambient, a.background},
                    std::vector<Vec3f>{b.ambient, b.background}, "ambient, background");
  const Camera &ca = a.camera, &cb = b.camera;
  expect_same_bytes(std::vector<Vec3f>{ca.position, ca.forward, ca.up, ca.right},
                    std::vector<Vec3f>{cb.position, cb.forward, cb.up, cb.right}, "camera");
  EXPECT_EQ(bits(ca.vfov_degrees), bits(cb.vfov_degrees));
  EXPECT_EQ(ca.width, cb.width);
  EXPECT_EQ(ca.height, cb.height);
  EXPECT_EQ(a.name, b.name);
}

std::string temp_path(const std::string& name) {
  return (std::filesystem::temp_directory_path() / ("raylab_" + name)).string();
}

Scene round_trip(const Scene& scene) {
  return load_scene_text(scene_to_json_text(scene), "roundtrip.json", ".");
}

TEST(SceneGenerator, PaperSetup) {
  const Scene s = generate_paper_scene(1000, 1);
  ASSERT_EQ(s.spheres.size(), 1001u);
  ASSERT_EQ(s.materials.size(), 1001u);
  EXPECT_TRUE(validate_scene(s).empty());
  // Ground: index 0.
  EXPECT_EQ(s.spheres[0].x, 0.0f);
  EXPECT_EQ(s.spheres[0].y, -10004.0f);
  EXPECT_EQ(s.spheres[0].z, 20.0f);
  EXPECT_EQ(s.spheres[0].w, 10000.0f);
  EXPECT_FLOAT_EQ(s.materials[0].diffuse.x, 51.0f / 255.0f);
  EXPECT_EQ(s.materials[0].reflectivity, 0.0f);
  // Camera at (0, 20, -20) looking down 30 degrees: centre ray (0, -0.5, 0.866).
  EXPECT_EQ(s.camera.position.y, 20.0f);
  EXPECT_NEAR(s.camera.forward.x, 0.0, 1e-7);
  EXPECT_NEAR(s.camera.forward.y, -0.5, 1e-6);
  EXPECT_NEAR(s.camera.forward.z, std::sqrt(3.0) / 2, 1e-6);
  EXPECT_EQ(s.camera.vfov_degrees, 30.0f);
  EXPECT_EQ(s.camera.width, 1280u);
  EXPECT_EQ(s.camera.height, 720u);
  // Two 4 x 4 area lights, 2 x 2 samples.
  ASSERT_EQ(s.lights.size(), 2u);
  EXPECT_EQ(s.lights[0].kind, LightKind::Area);
  EXPECT_EQ(s.lights[0].position.z, 35.0f);
  EXPECT_EQ(s.lights[0].intensity, 1.4f);
  EXPECT_EQ(s.lights[1].position.x, 20.0f);
  EXPECT_EQ(s.lights[1].intensity, 1.8f);
  EXPECT_EQ(s.lights[1].samples, 2u);
  EXPECT_EQ(s.lights[1].u_axis.x, 4.0f);
  EXPECT_EQ(s.lights[1].v_axis.y, 4.0f);
  EXPECT_EQ(s.ambient.x, 1.0f);
  EXPECT_EQ(s.features(), kFeatureSpheres | kFeatureReflection | kFeatureAreaLight);
}

TEST(SceneGenerator, Distribution) {
  const uint32_t n = 200000;
  const Scene s = generate_paper_scene(n, 42);
  double sum_x = 0, sum_r = 0;
  for (uint32_t i = 0; i < n; ++i) {
    const Vec4f& sp = s.spheres[i + 1];
    ASSERT_GE(sp.x, -11.0f);
    ASSERT_LT(sp.x, 11.0f);
    ASSERT_GE(sp.y, -3.0f);
    ASSERT_LT(sp.y, 7.0f);
    ASSERT_GE(sp.z, 5.0f);
    ASSERT_LT(sp.z, 20.0f);
    ASSERT_GT(sp.w, 0.0f);
    ASSERT_LT(sp.w, 1.0f);
    ASSERT_EQ(s.sphere_material[i + 1], i + 1);
    const Material& m = s.materials[i + 1];
    ASSERT_EQ(m.reflectivity, i % 5 == 0 ? 1.0f : 0.0f) << i;
    ASSERT_EQ(m.ka, 0.2f);
    ASSERT_EQ(m.kd, 0.5f);
    ASSERT_EQ(m.ks, 0.0f);
    ASSERT_EQ(m.shininess, 128.0f);
    ASSERT_EQ(m.transparency, 0.0f);
    for (float c : {m.diffuse.x, m.diffuse.y, m.diffuse.z}) {
      ASSERT_GE(c, 0.0f);
      ASSERT_LT(c, 1.0f);
    }
    sum_x += sp.x;
    sum_r += sp.w;
  }
  EXPECT_NEAR(sum_x / n, 0.0, 0.1);
  EXPECT_NEAR(sum_r / n, 0.5, 0.01);
}

TEST(SceneGenerator, DeterministicAndPortable) {
  const Scene a = generate_paper_scene(100, 1), b = generate_paper_scene(100, 1);
  expect_identical(a, b);
  // A prefix property: sphere i does not depend on the count.
  const Scene longer = generate_paper_scene(1000, 1);
  for (size_t i = 0; i < a.spheres.size(); ++i)
    ASSERT_EQ(std::memcmp(&a.spheres[i], &longer.spheres[i], sizeof(Vec4f)), 0);
  // Golden bits: the same on every platform and compiler (Philox + exact integer arithmetic).
  EXPECT_EQ(bits(a.spheres[1].x), bits(-9.0343895f));
  EXPECT_EQ(bits(a.spheres[1].y), bits(4.790059f));
  EXPECT_EQ(bits(a.spheres[1].z), bits(15.561502f));
  EXPECT_EQ(bits(a.spheres[1].w), bits(0.2464202f));
  const Scene other = generate_paper_scene(100, 2);
  EXPECT_NE(bits(other.spheres[1].x), bits(a.spheres[1].x));
}

TEST(SceneGenerator, ZeroSpheresStillHasTheGround) {
  const Scene s = generate_paper_scene(0, 1);
  EXPECT_EQ(s.spheres.size(), 1u);
  EXPECT_TRUE(validate_scene(s).empty());
}

TEST(SceneRoundTrip, GeneratedSceneIsExact) {
  const Scene s = generate_paper_scene(5000, 9);
  const std::string path = temp_path("roundtrip_generated.json");
  save_scene_file(s, path);
  const Scene loaded = load_scene_file(path);
  expect_identical(s, loaded);
  std::filesystem::remove(path);
}

TEST(SceneRoundTrip, SmallGeneratedSceneUsesObjectForms) {
  const Scene s = generate_paper_scene(10, 3);
  const std::string text = scene_to_json_text(s);
  EXPECT_NE(text.find("\"spheres\""), std::string::npos);
  EXPECT_NE(text.find("\"materials\""), std::string::npos);
  expect_identical(s, round_trip(s));
}

TEST(SceneRoundTrip, SaveLoadSaveGivesTheSameText) {
  const Scene s = generate_paper_scene(300, 5);
  const std::string first = scene_to_json_text(s);
  EXPECT_EQ(scene_to_json_text(round_trip(s)), first);
}

// A scene built in code with awkward values: every light kind, odd axes, a look-at camera,
// negative zero, shared vertices, ambient above 1.
Scene awkward_scene(uint32_t seed) {
  std::mt19937 rng(seed);  // test input only; the generator under test never uses <random>
  std::uniform_real_distribution<float> u(-100.0f, 100.0f), unit(0.0f, 1.0f);
  Scene s;
  s.name = "awkward \"quoted\" name";
  s.camera =
      camera_look_at({u(rng), u(rng), u(rng)}, {u(rng), u(rng), u(rng)}, {0, 1, 0}, 47.3f, 333, 77);
  s.ambient = {1.7f, 0.3f, 2.9f};
  s.background = {unit(rng), -0.0f, 0.0f};
  for (int i = 0; i < 150; ++i) {
    Material m;
    m.diffuse = {unit(rng), unit(rng), unit(rng)};
    m.specular = {unit(rng), 1.0f, unit(rng)};
    m.ka = unit(rng);
    m.kd = unit(rng) * 3;
    m.ks = unit(rng);
    m.shininess = unit(rng) * 500;
    m.reflectivity = unit(rng);
    m.transparency = unit(rng);
    m.ior = 1 + unit(rng);
    m.glossiness = i % 2 ? unit(rng) : 0.0f;
    m.glossy_transparency = unit(rng);
    s.add_material(m);
  }
  for (int i = 0; i < 130; ++i)
    s.add_sphere({u(rng), u(rng), i == 0 ? -0.0f : u(rng)}, unit(rng) + 1e-3f, uint32_t(i % 150));
  for (int i = 0; i < 40; ++i) s.add_vertex({u(rng), u(rng), u(rng)});
  for (uint32_t i = 0; i + 2 < 40; ++i) s.add_triangle(i, i + 1, i + 2, i % 7);

  Light point;
  point.kind = LightKind::Point;
  point.position = {u(rng), u(rng), u(rng)};
  point.intensity = 123.456f;
  point.color = {unit(rng), unit(rng), unit(rng)};
  Light directional;
  directional.kind = LightKind::Directional;
  directional.direction = Vec3f(normalize(Vec3d(u(rng), u(rng), u(rng))));
  Light spot;
  spot.kind = LightKind::Spot;
  spot.position = {u(rng), u(rng), u(rng)};
  spot.direction = Vec3f(normalize(Vec3d(u(rng), u(rng), u(rng))));
  spot.cos_outer = float(std::cos(0.61));
  spot.cos_inner = float(std::cos(0.3));
  Light area;
  area.kind = LightKind::Area;
  area.position = {u(rng), u(rng), u(rng)};
  area.u_axis = {u(rng), u(rng), 0.5f};
  area.v_axis = {0.25f, u(rng), u(rng)};
  area.samples = 5;
  s.lights = {point, directional, spot, area};
  return s;
}

TEST(SceneRoundTrip, AwkwardValuesAreExact) {
  for (uint32_t seed = 1; seed <= 20; ++seed) {
    const Scene s = awkward_scene(seed);
    ASSERT_TRUE(validate_scene(s).empty());
    expect_identical(s, round_trip(s));
  }
}

TEST(SceneRoundTrip, EulerCameraIsWrittenAsAngles) {
  Scene s = generate_paper_scene(3, 1);
  s.camera = camera_from_euler({1, 2, 3}, 12.5f, -40.0f, 55.0f, 640, 480);
  const std::string text = scene_to_json_text(s);
  EXPECT_NE(text.find("\"rotation\": {\"pitch\": 12.5, \"yaw\": -40}"), std::string::npos) << text;
  expect_identical(s, round_trip(s));
}

TEST(SceneRoundTrip, FloatsSurviveTextThroughDouble) {
  // The writer's shortest digits are read back through double (as nlohmann parses numbers);
  // check a broad sample of bit patterns, including subnormals and the extremes.
  std::mt19937 rng(7);
  Scene s = generate_paper_scene(0, 1);
  std::vector<float> samples = {
      std::numeric_limits<float>::max(), std::numeric_limits<float>::min(),
      std::numeric_limits<float>::denorm_min(), -0.0f, 1e-45f,
      // Its shortest digits read through double give the next float.
      std::strtof("7.038531e-26", nullptr), -std::strtof("7.038531e-26", nullptr)};
  for (int i = 0; i < 200000; ++i) {
    uint32_t b = rng() & 0x7FFFFFFFu;
    if ((b & 0x7F800000u) == 0x7F800000u) continue;  // inf / NaN
    float f;
    std::memcpy(&f, &b, sizeof f);
    samples.push_back(i % 2 ? -f : f);
  }
  for (size_t i = 0; i < samples.size(); ++i) s.add_vertex({samples[i], 0, 0});
  // One real triangle, so the vertices are written (indexed form: they are shared).
  const uint32_t a = s.add_vertex({0, 0, 0}), b = s.add_vertex({1, 0, 0}),
                 c = s.add_vertex({0, 1, 0});
  s.add_triangle(a, b, c, 0);
  const Scene loaded = round_trip(s);
  expect_same_bytes(s.vertices, loaded.vertices, "vertices");
}

TEST(SceneRoundTrip, ShippedScenesRoundTrip) {
  for (const auto& entry :
       std::filesystem::recursive_directory_iterator(std::string(RAYLAB_SOURCE_DIR) + "/scenes")) {
    if (entry.path().extension() != ".json") continue;
    SCOPED_TRACE(entry.path().string());
    const Scene s = load_scene_file(entry.path().string());
    expect_identical(s, round_trip(s));
  }
}

TEST(SceneRoundTrip, InvalidSceneIsNotSaved) {
  Scene s = generate_paper_scene(2, 1);
  s.spheres[1].w = -1;
  EXPECT_THROW(scene_to_json_text(s), SceneError);
}

// The million-sphere scene survives the file format whole. Its generate and save times are a
// benchmark (`raylab scene generate --spheres 1000000` prints both; experiment records carry
// `scene_ms`), not this test's business: a timed test fails on a loaded machine.
TEST(SceneGenerator, MillionSpheresSaveAndLoadWhole) {
  const Scene s = generate_paper_scene(1000000, 11);
  const std::string path = temp_path("million.json");
  save_scene_file(s, path);
  const Scene loaded = load_scene_file(path);
  EXPECT_EQ(loaded.spheres.size(), 1000001u);
  EXPECT_EQ(std::memcmp(&loaded.spheres.front(), &s.spheres.front(), sizeof(Vec4f)), 0);
  EXPECT_EQ(std::memcmp(&loaded.spheres.back(), &s.spheres.back(), sizeof(Vec4f)), 0);
  std::filesystem::remove(path);
}

}  // namespace
}  // namespace raylab
