// The JSON scene format (scenes/README.md documents every field): load with full validation,
// save so that a load gives back bit-identical arrays.
//
// Every problem in a file is collected, not just the first: a SceneError's message holds one
// error per line, each starting with "FILE: " and then the JSON path of the offending value
// (e.g. "spheres[12].radius") or, for malformed JSON, "line L, column C".
//
// The code, one job a file: scene_json_errors (error text and source positions),
// scene_json_fields (typed field readers), scene_json_sax (the streaming parse, row arrays into
// flat tables), scene_json_reader and scene_json_objects (the walker that checks every field and
// builds the Scene), scene_json_writer (the writer). Only this header is for the rest of raylab.
#pragma once

#include <stdexcept>
#include <string>
#include <vector>

#include "renderers/scene/scene.h"

namespace raylab {

class SceneError : public std::runtime_error {
 public:
  using std::runtime_error::runtime_error;
};

// The version this build reads and writes ("version" in a scene file).
inline constexpr int kSceneFormatVersion = 1;

// Reads, validates and builds a scene. Mesh paths are relative to the file's folder. Throws
// SceneError listing every error found.
Scene load_scene_file(const std::string& path);

// The errors load_scene_file would report, one per entry; empty means the file is valid.
std::vector<std::string> validate_scene_file(const std::string& path);

// As load_scene_file, for text already in memory: `file_label` starts every message and
// `base_dir` resolves mesh paths. Used by tests and the fuzz test.
Scene load_scene_text(const std::string& text, const std::string& file_label,
                      const std::string& base_dir);

// Writes the scene. Floats are written so that they parse back to the same bits; large arrays
// use the compact row forms (sphere_array, material_array, vertices + faces). Throws SceneError
// when the file cannot be written.
void save_scene_file(const Scene& scene, const std::string& path);

// The text save_scene_file writes.
std::string scene_to_json_text(const Scene& scene);

}  // namespace raylab
