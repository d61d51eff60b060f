// What each loader promises for any input, as one function per loader that the libFuzzer
// targets (tests/fuzz/*_fuzzer.cpp, scripts/fuzz.sh) and the unit tests' replay of the crashes
// they found (tests/unit/fuzz_regressions_test.cpp) both call. Each returns an empty string
// when the promise held, else what broke; a memory error or a hang is the sanitizers' and
// libFuzzer's to catch.
//   scene JSON:  loads a scene that passes validate_scene and holds only finite floats, or throws
//                a SceneError whose every line names the file;
//   OBJ:         never throws; either errors, each naming the file, or triangles whose indices
//                are in range, one line number per triangle, and finite positions;
//   results:     reads a results document or JSON lines file, or throws std::runtime_error
//                naming the file; records are objects with a string id, ids unique.
#pragma once

#include <cmath>
#include <exception>
#include <fstream>
#include <set>
#include <string>

#include "experiments/results_writer.h"
#include "renderers/scene/obj_mesh.h"
#include "renderers/scene/scene_json.h"
#include "renderers/scene/validate.h"

namespace raylab::fuzz {

// Every line of `message` starts with `prefix`.
inline bool every_line_names(const std::string& message, const std::string& prefix) {
  size_t at = 0;
  while (at < message.size()) {
    if (message.compare(at, prefix.size(), prefix) != 0) return false;
    const size_t end = message.find('\n', at);
    if (end == std::string::npos) break;
    at = end + 1;
  }
  return !message.empty();
}

inline bool finite(const Vec3f& v) {
  return std::isfinite(v.x) && std::isfinite(v.y) && std::isfinite(v.z);
}

// `base_dir` resolves the scene's mesh paths (the fuzzers use scenes/, so seeds find their OBJ
// files).
inline std::string check_scene_json(const std::string& text, const std::string& base_dir) {
  try {
    const Scene scene = load_scene_text(text, "fuzz.json", base_dir);
    const std::vector<std::string> problems = validate_scene(scene);
    if (!problems.empty()) return "loaded a scene that fails validation: " + problems[0];
    for (const Vec4f& s : scene.spheres)
      if (!std::isfinite(s.x) || !std::isfinite(s.y) || !std::isfinite(s.z) || !std::isfinite(s.w))
        return "loaded a sphere with a non-finite number";
    for (const Vec3f& v : scene.vertices)
      if (!finite(v)) return "loaded a vertex with a non-finite coordinate";
    for (const Light& l : scene.lights)
      if (!finite(l.position) || !finite(l.direction) || !finite(l.color) ||
          !std::isfinite(l.intensity))
        return "loaded a light with a non-finite number";
    return "";
  } catch (const SceneError& e) {
    if (!every_line_names(e.what(), "fuzz.json: "))
      return std::string("a SceneError line does not name the file: ") + e.what();
    return "";
  } catch (const std::exception& e) {
    return std::string("threw something other than SceneError: ") + e.what();
  } catch (...) {
    return "threw a non-exception";
  }
}

inline std::string check_obj(const std::string& text) {
  try {
    const ObjMesh mesh = parse_obj_mesh(text, "fuzz.obj");
    if (!mesh.errors.empty()) {
      for (const std::string& e : mesh.errors)
        if (e.rfind("fuzz.obj", 0) != 0) return "an error does not name the file: " + e;
      return "";
    }
    if (mesh.triangles.empty()) return "no errors and no triangles";
    if (mesh.triangle_line.size() != mesh.triangles.size())
      return "one line number per triangle is missing";
    for (const auto& t : mesh.triangles)
      for (uint32_t v : t)
        if (v >= mesh.positions.size()) return "a triangle index is out of range";
    for (const Vec3d& p : mesh.positions)
      if (!std::isfinite(p.x) || !std::isfinite(p.y) || !std::isfinite(p.z))
        return "a position is not finite";
    return "";
  } catch (const std::exception& e) {
    return std::string("parse_obj_mesh threw: ") + e.what();
  } catch (...) {
    return "parse_obj_mesh threw a non-exception";
  }
}

// One document and one JSON lines reading of the same text.
inline std::string check_results(const std::string& text) {
  for (const bool jsonl : {false, true}) {
    const std::string shown = jsonl ? "fuzz.json.jsonl" : "fuzz.json";
    try {
      const ResultsFile file =
          jsonl ? parse_results_jsonl(text, shown) : parse_results_document(text, shown);
      if (!file.header.is_object()) return shown + ": the header is not an object";
      std::set<std::string> ids;
      for (const nlohmann::json& r : file.records) {
        if (!r.is_object()) return shown + ": a record is not an object";
        const auto id = r.find("id");
        if (id == r.end() || !id->is_string()) return shown + ": a record has no string id";
        if (!ids.insert(id->get<std::string>()).second) return shown + ": a duplicate id";
      }
    } catch (const std::runtime_error& e) {
      if (std::string(e.what()).rfind(shown + ": ", 0) != 0)
        return shown + ": the error does not name the file: " + e.what();
    } catch (const std::exception& e) {
      return shown + ": threw something other than std::runtime_error: " + e.what();
    } catch (...) {
      return shown + ": threw a non-exception";
    }
  }
  return "";
}

}  // namespace raylab::fuzz
