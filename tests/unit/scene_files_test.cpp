// Every scene that ships in scenes/ loads and validates, and the paper's scenes hold the paper's
// numbers (docs/paper-scenes.md).
#include <gtest/gtest.h>

#include <cmath>
#include <cstdio>
#include <cstdlib>
#include <cstring>
#include <filesystem>
#include <fstream>
#include <sstream>

#include "renderers/scene/generator.h"
#include "renderers/scene/scene_json.h"
#include "renderers/scene/validate.h"

namespace raylab {
namespace {

const std::string kScenes = std::string(RAYLAB_SOURCE_DIR) + "/scenes";

std::vector<std::string> shipped_scenes() {
  std::vector<std::string> files;
  for (const auto& entry : std::filesystem::recursive_directory_iterator(kScenes))
    if (entry.path().extension() == ".json") files.push_back(entry.path().string());
  std::sort(files.begin(), files.end());
  return files;
}

std::string read_text(const std::string& path) {
  std::ifstream in(path, std::ios::binary);
  std::stringstream ss;
  ss << in.rdbuf();
  return ss.str();
}

TEST(SceneFiles, EveryShippedSceneLoadsAndValidates) {
  const std::vector<std::string> files = shipped_scenes();
  ASSERT_GE(files.size(), 3u);
  for (const std::string& file : files) {
    SCOPED_TRACE(file);
    const std::vector<std::string> errors = validate_scene_file(file);
    for (const std::string& e : errors) ADD_FAILURE() << e;
    if (!errors.empty()) continue;
    const Scene scene = load_scene_file(file);
    EXPECT_TRUE(validate_scene(scene).empty());
    EXPECT_FALSE(scene.spheres.empty() && scene.triangles.empty());
  }
}

TEST(SceneFiles, BenchmarkIsTheGeneratorsOutput) {
  // scenes/paper-benchmark.json == `raylab scene generate --spheres 1000 --seed 1`.
  EXPECT_EQ(read_text(kScenes + "/paper-benchmark.json"),
            scene_to_json_text(generate_paper_scene(1000, 1)))
      << "regenerate with: raylab scene generate --spheres 1000 --seed 1 -o "
         "scenes/paper-benchmark.json";
}

TEST(SceneFiles, Figure1HoldsThePapersNumbers) {
  const Scene s = load_scene_file(kScenes + "/paper-figure1.json");
  ASSERT_EQ(s.spheres.size(), 9u);
  ASSERT_EQ(s.triangles.size(), 2u);
  // The glass sphere: centre (0, 0, 20), radius 4, colour (165, 10, 14), transparency 0.95.
  const Vec4f glass = s.spheres[4];
  EXPECT_EQ(glass.z, 20.0f);
  EXPECT_EQ(glass.w, 4.0f);
  const Material& m = s.materials[s.sphere_material[4]];
  EXPECT_FLOAT_EQ(m.diffuse.x, 165.0f / 255.0f);
  EXPECT_FLOAT_EQ(m.transparency, 0.95f);
  EXPECT_FLOAT_EQ(m.reflectivity, 0.05f);
  EXPECT_FLOAT_EQ(m.glossiness, 0.05f);
  EXPECT_FLOAT_EQ(m.glossy_transparency, 0.02f);
  EXPECT_FLOAT_EQ(m.ior, 1.1f);
  EXPECT_EQ(m.specular.x, 1.0f);
  // The green sphere's shininess is 64, the black one's 32.
  EXPECT_EQ(s.materials[s.sphere_material[7]].shininess, 64.0f);
  EXPECT_EQ(s.materials[s.sphere_material[8]].shininess, 32.0f);
  // Second triangle: (0,4,-40), (10,-4,-40), (-10,-4,-40), ka 1.
  const Vec3u t = s.triangles[1];
  EXPECT_EQ(s.vertices[t.y].x, 10.0f);
  EXPECT_EQ(s.vertices[t.z].z, -40.0f);
  EXPECT_EQ(s.materials[s.triangle_material[1]].ka, 1.0f);
  // Same camera and lights as the benchmark.
  const Scene bench = generate_paper_scene(0, 1);
  EXPECT_EQ(std::memcmp(&s.camera, &bench.camera, sizeof(Camera)), 0);
  ASSERT_EQ(s.lights.size(), 2u);
  EXPECT_EQ(std::memcmp(s.lights.data(), bench.lights.data(), 2 * sizeof(Light)), 0);
}

TEST(SceneFiles, ObjSceneHasItsMeshes) {
  const Scene s = load_scene_file(kScenes + "/obj-tetra.json");
  // A tetrahedron (4 faces) and a cube of 6 quads (12 triangles).
  EXPECT_EQ(s.triangles.size(), 16u);
  EXPECT_EQ(s.vertices.size(), 12u);
  EXPECT_EQ(s.lights.size(), 3u);
  const uint32_t f = s.features();
  EXPECT_TRUE(f & kFeatureTriangles);
  EXPECT_TRUE(f & kFeatureSpotLight);
  EXPECT_TRUE(f & kFeatureRefraction);
  // The cube is scaled by 2 and centred on (1, 1, -1.5): its vertices lie within sqrt(3) of it.
  for (uint32_t v = 4; v < 12; ++v) {
    const Vec3d d = Vec3d(s.vertices[v]) - Vec3d(1, 1, -1.5);
    EXPECT_NEAR(length(d), std::sqrt(3.0), 1e-5);
  }
}

// The command line, when the executable has been built next to the tests.
TEST(SceneFiles, ValidateCommandExitCodes) {
  const std::string raylab = std::string(RAYLAB_BINARY_DIR) + "/raylab";
  if (!std::filesystem::exists(raylab)) GTEST_SKIP() << raylab << " is not built";
  const std::string good = kScenes + "/paper-figure1.json";
  const std::string bad =
      std::string(RAYLAB_SOURCE_DIR) + "/tests/unit/data/scene_many_errors.json";
  auto run = [&](const std::string& args) {
    const int status = std::system((raylab + " " + args + " > /dev/null 2>&1").c_str());
    return WIFEXITED(status) ? WEXITSTATUS(status) : -1;
  };
  EXPECT_EQ(run("scene validate " + good), 0);
  EXPECT_EQ(run("scene validate " + good + " " + bad), 2);
  const std::string out =
      (std::filesystem::temp_directory_path() / "raylab_cli_generate.json").string();
  EXPECT_EQ(run("scene generate --spheres 1000 --seed 1 -o " + out), 0);
  EXPECT_EQ(read_text(out), read_text(kScenes + "/paper-benchmark.json"));
  std::filesystem::remove(out);
}

}  // namespace
}  // namespace raylab
