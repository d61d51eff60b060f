// One test per class of scene-file error: each checks that loading fails with a SceneError whose
// message names the file and the place (JSON path, or line and column).
#include <gtest/gtest.h>

#include <nlohmann/json.hpp>
#include <string>

#include "renderers/scene/obj_mesh.h"
#include "renderers/scene/scene_json.h"

namespace raylab {
namespace {

using nlohmann::json;

const std::string kData = std::string(RAYLAB_SOURCE_DIR) + "/tests/unit/data";

// A valid scene that each test breaks in one place.
json minimal_scene() {
  return json::parse(R"({
    "format": "raylab-scene", "version": 1,
    "camera": {"position": [0, 0, -5], "look_at": [0, 0, 0], "fov": 40, "width": 64, "height": 48},
    "materials": [{"name": "m", "diffuse": [0.5, 0.5, 0.5]}],
    "lights": [{"type": "point", "position": [0, 5, -5]}],
    "spheres": [{"center": [0, 0, 0], "radius": 1, "material": "m"}]
  })");
}

// The error text of loading `text`, or "" when it loads.
std::string text_error(const std::string& text, const std::string& base_dir = kData) {
  try {
    load_scene_text(text, "test.json", base_dir);
  } catch (const SceneError& e) {
    return e.what();
  }
  return "";
}
std::string load_error(const json& scene) {
  return text_error(scene.dump(2));
}

#define EXPECT_HAS(haystack, needle)                               \
  EXPECT_NE(std::string(haystack).find(needle), std::string::npos) \
      << "expected to find\n  " << (needle) << "\nin\n  " << (haystack)

TEST(SceneErrors, MinimalSceneLoads) {
  EXPECT_EQ(load_error(minimal_scene()), "");
}

TEST(SceneErrors, MalformedJsonGivesLineAndColumn) {
  const std::string text =
      "{\n  \"format\": \"raylab-scene\",\n  \"version\": 1,\n  \"camera\": ,\n}";
  const std::string e = text_error(text);
  EXPECT_HAS(e, "test.json: line 4, column 13: malformed JSON");
}

TEST(SceneErrors, MalformedJsonFileNamesTheFile) {
  const std::string path = kData + "/scene_malformed.json";
  const std::vector<std::string> errors = validate_scene_file(path);
  ASSERT_EQ(errors.size(), 1u);
  // Line 8: {"center": [0, 0, 0] "radius": ...  -- the unexpected string starts at column 26.
  EXPECT_HAS(errors[0], path + ": line 8, column 26: malformed JSON");
}

TEST(SceneErrors, TruncatedJson) {
  const std::string text = minimal_scene().dump(2);
  const std::string e = text_error(text.substr(0, text.size() / 2));
  EXPECT_HAS(e, "test.json: line ");
  EXPECT_HAS(e, "malformed JSON");
}

TEST(SceneErrors, UnknownFieldNamesPathAndSuggests) {
  json s = minimal_scene();
  s["spheres"][0]["raduis"] = 2;
  const std::string e = load_error(s);
  EXPECT_HAS(e, "test.json: spheres[0].raduis: unknown field (did you mean \"radius\"?)");
}

TEST(SceneErrors, UnknownTopLevelField) {
  json s = minimal_scene();
  s["sphere"] = json::array();
  EXPECT_HAS(load_error(s), "test.json: sphere: unknown field");
}

TEST(SceneErrors, MissingField) {
  json s = minimal_scene();
  for (int i = 0; i < 13; ++i) s["spheres"].push_back(s["spheres"][0]);
  s["spheres"][12].erase("radius");
  EXPECT_HAS(load_error(s), "test.json: spheres[12].radius: missing (required)");
}

TEST(SceneErrors, MissingCameraAndFormat) {
  json s = minimal_scene();
  s.erase("camera");
  EXPECT_HAS(load_error(s), "test.json: camera: missing (required)");
  json t = minimal_scene();
  t.erase("format");
  EXPECT_HAS(load_error(t), "test.json: format: missing (required)");
}

TEST(SceneErrors, WrongTypes) {
  json s = minimal_scene();
  s["spheres"][0]["radius"] = "1";
  s["spheres"][0]["center"] = json::array({0, 0});
  s["materials"][0]["ka"] = true;
  s["lights"] = json::object();
  const std::string e = load_error(s);
  EXPECT_HAS(e, "test.json: spheres[0].radius: expected a number, got a string");
  EXPECT_HAS(e, "test.json: spheres[0].center: expected an array of 3 numbers, got an array of 2");
  EXPECT_HAS(e, "test.json: materials[0].ka: expected a number, got a boolean");
  EXPECT_HAS(e, "test.json: lights: expected an array, got an object");
}

TEST(SceneErrors, TopLevelNotAnObject) {
  EXPECT_HAS(text_error("[1, 2, 3]"), "test.json: (top level): a scene file must be a JSON object");
}

TEST(SceneErrors, InfiniteNumbersAnywhere) {
  // JSON has no NaN literal (that is a syntax error); an overflowing number is the way in.
  json s = minimal_scene();
  std::string text = s.dump();
  const std::string needle = "\"radius\":1";
  text.replace(text.find(needle), needle.size(), "\"radius\":1e999");
  // nlohmann refuses a number that overflows a double; the message still names the field.
  EXPECT_HAS(text_error(text),
             "(spheres[0].radius): number overflow parsing '1e999' (numbers must be finite)");

  std::string camera = s.dump();
  const std::string pos = "\"position\":[0,0,-5]";
  camera.replace(camera.find(pos), pos.size(), "\"position\":[0,-1e400,-5]");
  EXPECT_HAS(text_error(camera), "(camera.position[1]): number overflow");

  std::string rows = s.dump();
  rows.insert(rows.size() - 1, ",\"sphere_array\":[[0,0,0,1,0],[0,0,1e999,1,0]]");
  EXPECT_HAS(text_error(rows), "(sphere_array[1][2]): number overflow");

  // Finite as a double, infinite as a float.
  json big = minimal_scene();
  big["lights"][0]["intensity"] = 1e300;
  EXPECT_HAS(load_error(big), "test.json: lights[0].intensity: is too large for a 32-bit float");
}

TEST(SceneErrors, NanLiteralIsMalformed) {
  std::string text = minimal_scene().dump();
  const std::string needle = "\"radius\":1";
  text.replace(text.find(needle), needle.size(), "\"radius\":NaN");
  EXPECT_HAS(text_error(text), "test.json: line 1, column ");
}

TEST(SceneErrors, NegativeAndZeroRadius) {
  json s = minimal_scene();
  s["spheres"].push_back(s["spheres"][0]);
  s["spheres"][0]["radius"] = -1;
  s["spheres"][1]["radius"] = 0;
  const std::string e = load_error(s);
  EXPECT_HAS(e, "test.json: spheres[0].radius: must be > 0 (got -1)");
  EXPECT_HAS(e, "test.json: spheres[1].radius: must be > 0 (got 0)");
}

TEST(SceneErrors, RadiusThatUnderflowsFloat) {
  json s = minimal_scene();
  s["spheres"][0]["radius"] = 1e-60;
  EXPECT_HAS(load_error(s), "test.json: spheres[0].radius: must be > 0");
}

TEST(SceneErrors, SphereArrayRows) {
  json s = minimal_scene();
  s["sphere_array"] =
      json::parse(R"([[0,0,0,1,0], [0,0,0,-2,0], [0,0,0,1], [0,0,0,1,7], [0,"x",0,1,0]])");
  const std::string e = load_error(s);
  EXPECT_HAS(e, "test.json: sphere_array[1][3]: radius must be > 0 (got -2)");
  EXPECT_HAS(e, "test.json: sphere_array[2]: expected a row [x, y, z, radius, material], got 4");
  EXPECT_HAS(e, "test.json: sphere_array[3][4]: material index 7 is not one of the 1 materials");
  EXPECT_HAS(e, "test.json: sphere_array[4][1]: expected a number, got a string");
}

TEST(SceneErrors, ZeroAreaTriangleIsRejected) {
  json s = minimal_scene();
  s["triangles"] = json::parse(R"([
    {"vertices": [[0,0,0], [1,0,0], [0,1,0]], "material": 0},
    {"vertices": [[0,0,0], [1,1,1], [2,2,2]], "material": 0},
    {"vertices": [[3,3,3], [3,3,3], [3,3,3]], "material": 0}])");
  const std::string e = load_error(s);
  EXPECT_EQ(e.find("triangles[0]"), std::string::npos) << e;
  EXPECT_HAS(e, "test.json: triangles[1].vertices: triangle has zero area");
  EXPECT_HAS(e, "test.json: triangles[2].vertices: triangle has zero area");
}

TEST(SceneErrors, IndexedFaces) {
  json s = minimal_scene();
  s["vertices"] = json::parse("[[0,0,0], [1,0,0], [0,1,0], [2,0,0]]");
  s["faces"] = json::parse("[[0,1,2,0], [0,1,3,0], [0,1,9,0]]");
  const std::string e = load_error(s);
  EXPECT_HAS(e, "test.json: faces[1]: face has zero area");
  EXPECT_HAS(e, "test.json: faces[2][2]: vertex index 9 is not one of the 4 vertices");
}

TEST(SceneErrors, ObjIndexOutOfRangeNamesFileAndLine) {
  json s = minimal_scene();
  s["meshes"] = json::parse(R"([{"obj": "scene_obj_bad_index.obj", "material": "m"}])");
  EXPECT_HAS(load_error(s),
             "test.json: meshes[0].obj: scene_obj_bad_index.obj:6: face vertex index 4 is out of "
             "range (the file has 3 vertices)");
}

TEST(SceneErrors, ObjZeroAreaFaceNamesFileAndLine) {
  json s = minimal_scene();
  s["meshes"] = json::parse(R"([{"obj": "scene_obj_zero_area.obj", "material": "m"}])");
  EXPECT_HAS(load_error(s),
             "test.json: meshes[0].obj: scene_obj_zero_area.obj:7: face has zero area");
}

// tinyobjloader reads "nan" (and anything else it cannot parse) as 0 without a word, and
// "1e39" as infinity; the loader reads the text itself, as the JSON loader does its numbers.
TEST(SceneErrors, ObjNonFiniteCoordinatesNameFileAndLine) {
  json s = minimal_scene();
  s["meshes"] = json::parse(R"([{"obj": "scene_obj_non_finite.obj", "material": "m"}])");
  const std::string e = load_error(s);
  const std::string at = "test.json: meshes[0].obj: scene_obj_non_finite.obj:";
  EXPECT_HAS(e, at + "2: vertex 1: x = 'nan' is not a finite number (coordinates must be finite)");
  EXPECT_HAS(e, at + "3: vertex 2: y = 'inf' is not a finite number");
  EXPECT_HAS(e, at + "4: vertex 3: z = '1e39' is too large for a 32-bit float");
  EXPECT_HAS(e, at + "6: vertex 5: x = '-Infinity' is not a finite number");
  EXPECT_HAS(e, at + "7: vertex 6: has 2 coordinates, expected x y z");
  EXPECT_HAS(e, at + "8: vertex 7: y = 'abc' is not a number");
  EXPECT_EQ(e.find(":5: vertex 4"), std::string::npos) << e;
  EXPECT_EQ(e.find(":9: vertex 8"), std::string::npos) << e;
}

TEST(SceneErrors, ObjNanCoordinateInMemory) {
  const ObjMesh mesh = parse_obj_mesh("v nan 1 0\nv 1 0 0\nv 0 0 1\nf 1 2 3\n", "x.obj");
  ASSERT_EQ(mesh.errors.size(), 1u);
  EXPECT_EQ(mesh.errors[0],
            "x.obj:1: vertex 1: x = 'nan' is not a finite number (coordinates must be finite)");
  // Finite numbers of every written form still load.
  const ObjMesh ok =
      parse_obj_mesh("v -1.5e-3 +2 3.\nv .5 0 1E+2\nv 0 1e-50 -0\nf 1 2 3\n", "y.obj");
  EXPECT_TRUE(ok.errors.empty()) << ok.errors[0];
}

TEST(SceneErrors, ObjMissingFile) {
  json s = minimal_scene();
  s["meshes"] = json::parse(R"([{"obj": "meshes/not-there.obj", "material": "m"}])");
  const std::string e = load_error(s);
  EXPECT_HAS(e, "test.json: meshes[0].obj: meshes/not-there.obj: cannot open OBJ file");
  EXPECT_HAS(e, "No such file");
}

TEST(SceneErrors, ObjZeroScale) {
  json s = minimal_scene();
  s["meshes"] = json::parse(
      R"([{"obj": "scene_obj_bad_index.obj", "material": "m", "transform": {"scale": [1, 0, 1]}}])");
  EXPECT_HAS(load_error(s), "test.json: meshes[0].transform.scale: must not be zero");
}

TEST(SceneErrors, EmptyScene) {
  json s = minimal_scene();
  s.erase("spheres");
  EXPECT_HAS(load_error(s), "test.json: (top level): the scene has no objects");
  s["spheres"] = json::array();
  EXPECT_HAS(load_error(s), "the scene has no objects");
}

TEST(SceneErrors, CameraLookAtEqualsPosition) {
  json s = minimal_scene();
  s["camera"]["look_at"] = json::array({0, 0, -5});
  EXPECT_HAS(load_error(s), "test.json: camera.look_at: equals the camera position");
}

TEST(SceneErrors, CameraUpParallelToView) {
  json s = minimal_scene();
  s["camera"]["up"] = json::array({0, 0, 1});
  EXPECT_HAS(load_error(s), "test.json: camera.up: is zero or parallel to the view direction");
}

TEST(SceneErrors, CameraFieldOfView) {
  for (double fov : {0.0, 180.0, -10.0, 400.0}) {
    json s = minimal_scene();
    s["camera"]["fov"] = fov;
    EXPECT_HAS(load_error(s), "test.json: camera.fov: must be in (0, 180)");
  }
}

TEST(SceneErrors, CameraResolution) {
  json s = minimal_scene();
  s["camera"]["width"] = 0;
  s["camera"]["height"] = 12.5;
  const std::string e = load_error(s);
  EXPECT_HAS(e, "test.json: camera.width: must be in [1, 32768] (got 0)");
  EXPECT_HAS(e, "test.json: camera.height: must be a whole number (got 12.5)");
}

TEST(SceneErrors, CameraNeedsExactlyOneOrientation) {
  json s = minimal_scene();
  s["camera"]["rotation"] = {{"pitch", 10}};
  EXPECT_HAS(load_error(s), "test.json: camera: give only one of");
  json t = minimal_scene();
  t["camera"].erase("look_at");
  EXPECT_HAS(load_error(t), "test.json: camera: needs an orientation");
}

TEST(SceneErrors, UnsupportedVersionAndFormat) {
  json s = minimal_scene();
  s["version"] = 2;
  EXPECT_HAS(load_error(s), "test.json: version: unsupported version 2 (this build reads 1)");
  json t = minimal_scene();
  t["format"] = "pbrt";
  EXPECT_HAS(load_error(t), "test.json: format: must be \"raylab-scene\"");
}

TEST(SceneErrors, DuplicateField) {
  std::string text = minimal_scene().dump();
  text.replace(text.find("\"radius\":1"), 10, "\"radius\":1,\"radius\":2");
  EXPECT_HAS(text_error(text), "test.json: spheres[0].radius: duplicate field");
}

TEST(SceneErrors, MaterialReferences) {
  json s = minimal_scene();
  s["spheres"][0]["material"] = "glass";
  EXPECT_HAS(load_error(s),
             "test.json: spheres[0].material: no material named \"glass\" (named: m)");
  s["spheres"][0]["material"] = 3;
  EXPECT_HAS(load_error(s), "test.json: spheres[0].material: material index 3 is not one of the 1");
  json t = minimal_scene();
  t["materials"].push_back({{"name", "m"}});
  EXPECT_HAS(load_error(t),
             "test.json: materials[1].name: \"m\" is already the name of material 0");
}

TEST(SceneErrors, ColoursOnTheWrongScale) {
  json s = minimal_scene();
  s["materials"][0]["diffuse"] = json::array({165, 10, 14});
  EXPECT_HAS(load_error(s),
             "test.json: materials[0].diffuse[0]: colour channels must be in [0, 1] "
             "(got 165); for the paper's 0-255 values write {\"color255\"");
  json t = minimal_scene();
  t["materials"][0]["diffuse"] = {{"color255", {300, 0, 0}}};
  EXPECT_HAS(load_error(t), "test.json: materials[0].diffuse.color255[0]: must be in [0, 255]");
}

TEST(SceneErrors, Lights) {
  json s = minimal_scene();
  s["lights"] = json::parse(R"([
    {"type": "ambient"},
    {"type": "spot", "position": [0,0,0], "direction": [0,0,0], "angle": 30, "falloff_start": 40},
    {"type": "area", "center": [0,0,0], "width": 1, "height": 1, "u_dir": [1,0,0], "v_dir": [2,0,0]},
    {"type": "area", "center": [0,0,0], "width": 1, "height": 1, "samples": 0},
    {"type": "point"}])");
  const std::string e = load_error(s);
  EXPECT_HAS(e, "test.json: lights[0].type: unknown light type \"ambient\"");
  EXPECT_HAS(e, "test.json: lights[1].direction: must not be the zero vector");
  EXPECT_HAS(e, "test.json: lights[1].falloff_start: must not exceed angle");
  EXPECT_HAS(e, "test.json: lights[2].v_dir: is zero, parallel to the other edge");
  EXPECT_HAS(e, "test.json: lights[3].samples: must be in [1, 64] (got 0)");
  EXPECT_HAS(e, "test.json: lights[4].position: missing (required)");
}

TEST(SceneErrors, EveryErrorInAFileIsListed) {
  const std::string path = kData + "/scene_many_errors.json";
  const std::vector<std::string> errors = validate_scene_file(path);
  const char* expected[] = {"camera.fov:",
                            "camera.width:",
                            "camera.look_at:",
                            "materials[0].diffuse[0]:",
                            "materials[0].reflectivity:",
                            "lights[0].width:",
                            "spheres[0].radius:",
                            "spheres[1].radius: missing",
                            "spheres[1].material:",
                            "spheres[1].raduis:",
                            "triangles[0].vertices:",
                            "meshes[0].obj:",
                            "meshes[1].obj: scene_obj_bad_index.obj:6:",
                            "meshes[2].obj: scene_obj_zero_area.obj:7:"};
  for (const char* place : expected) {
    bool found = false;
    for (const std::string& e : errors) {
      EXPECT_EQ(e.rfind(path + ": ", 0), 0u) << e;
      found = found || e.find(std::string(": ") + place) != std::string::npos;
    }
    EXPECT_TRUE(found) << "no error names " << place;
  }
  EXPECT_EQ(errors.size(), std::size(expected));
}

TEST(SceneErrors, MissingSceneFile) {
  const std::vector<std::string> errors = validate_scene_file(kData + "/no-such-scene.json");
  ASSERT_EQ(errors.size(), 1u);
  EXPECT_HAS(errors[0], "no-such-scene.json: cannot open");
  EXPECT_THROW(load_scene_file(kData + "/no-such-scene.json"), SceneError);
}

TEST(SceneErrors, ManyErrorsAreCapped) {
  json s = minimal_scene();
  json rows = json::array();
  for (int i = 0; i < 1000; ++i) rows.push_back({0, 0, 0, -1, 0});
  s["sphere_array"] = rows;
  const std::string e = load_error(s);
  EXPECT_HAS(e, "sphere_array[199][3]");
  EXPECT_EQ(e.find("sphere_array[200][3]"), std::string::npos);
  EXPECT_HAS(e, "... and 800 more errors");
}

}  // namespace
}  // namespace raylab

namespace raylab {
namespace {

TEST(SceneErrors, DeepNestingIsRejectedQuickly) {
  const size_t depth = 200000;
  const std::string arrays = "{\"a\": " + std::string(depth, '[') + std::string(depth, ']') + "}";
  EXPECT_HAS(text_error(arrays), "nested deeper than 64 levels");
  std::string objects;
  for (size_t i = 0; i < depth; ++i) objects += "{\"camera\":";
  EXPECT_HAS(text_error(objects), "test.json: camera.camera.camera");
  // Inside a row table the nesting is skipped, not stored.
  EXPECT_HAS(
      text_error("{\"sphere_array\": [" + std::string(depth, '[') + std::string(depth, ']') + "]}"),
      "sphere_array[0][0]: expected a number, got an array");
}

}  // namespace
}  // namespace raylab

namespace raylab {
namespace {

// A key with a control character in it (the fuzzer's "c\nter"): the error quotes it escaped, so
// it stays one line naming the file.
TEST(SceneErrors, ControlCharactersInKeysAreEscaped) {
  json scene = minimal_scene();
  scene["spheres"][0]["c\nter\x01"] = 1;
  const std::string e = load_error(scene);
  EXPECT_HAS(e, "test.json: spheres[0].c\\nter\\x01: unknown field");
  EXPECT_EQ(e.find("ter\x01"), std::string::npos) << e;
  for (size_t at = 0; at < e.size();) {
    EXPECT_EQ(e.compare(at, 11, "test.json: "), 0) << e;
    const size_t end = e.find('\n', at);
    if (end == std::string::npos) break;
    at = end + 1;
  }
}

}  // namespace
}  // namespace raylab
