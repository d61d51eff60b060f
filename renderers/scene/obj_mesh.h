// Wavefront OBJ meshes for scene files, read with tinyobjloader and checked face by face so that
// every problem names the file and the line it is on.
#pragma once

#include <array>
#include <cstdint>
#include <string>
#include <vector>

#include "renderers/core/vec.h"

namespace raylab {

struct ObjMesh {
  std::vector<Vec3d> positions;                    // as written in the file
  std::vector<std::array<uint32_t, 3>> triangles;  // polygons fan-triangulated, in file order
  std::vector<int> triangle_line;                  // the 1-based line of each triangle's face
  // Problems, each "SHOWN_PATH:LINE: message" (or "SHOWN_PATH: message"). When non-empty, the
  // mesh must not be used.
  std::vector<std::string> errors;
};

// Reads `file_path`; messages name it as `shown_path` (the path as the scene file wrote it).
// Never throws for bad content: a missing file, a parse failure, an index out of range, a face
// with fewer than three vertices or a mesh without faces all end up in `errors`.
ObjMesh read_obj_mesh(const std::string& file_path, const std::string& shown_path);

// As read_obj_mesh, for OBJ text already in memory.
ObjMesh parse_obj_mesh(const std::string& text, const std::string& shown_path);

}  // namespace raylab
