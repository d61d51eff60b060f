// The scene loader's second pass: a walker checks every field of the parsed file against the
// format (scenes/README.md) and builds the Scene, logging every error with its JSON path. Its
// members are defined in scene_json_reader.cpp (the file, camera, ambient, materials, lights)
// and scene_json_objects.cpp (spheres, triangles, meshes).
#pragma once

#include <cstddef>
#include <cstdint>
#include <optional>
#include <string>
#include <unordered_map>
#include <utility>

#include "renderers/core/vec.h"
#include "renderers/scene/obj_mesh.h"
#include "renderers/scene/scene.h"
#include "renderers/scene/scene_json_errors.h"
#include "renderers/scene/scene_json_fields.h"
#include "renderers/scene/scene_json_sax.h"

namespace raylab::scene_json {

class SceneReader {
 public:
  SceneReader(ErrorLog& log, RowTables& tables, std::string base_dir)
      : log_(log), tables_(tables), base_dir_(std::move(base_dir)) {}

  // The whole file (parse_scene_json's DOM and row tables) into *scene.
  void read(const json& root, Scene* scene);

 private:
  // scene_json_reader.cpp
  bool read_header(Fields& top);
  bool expect_object(const json& v, const std::string& path);
  bool expect_array(const json& v, const std::string& path);
  // The row table `name`, checking what the DOM holds in its place.
  const RowTable& table(Fields& top, const char* name);
  void read_camera(const json& v, const std::string& path);
  void read_ambient(const json& v, const std::string& path);
  void read_materials(const json& v, const std::string& path);
  void read_material_rows(Fields& top);
  // A material by index or by name.
  std::optional<uint32_t> read_material_ref(const json& v, const std::string& path);
  std::optional<uint32_t> material_index(double x, const std::string& path);
  void read_lights(const json& v, const std::string& path);
  bool read_area_light(Fields& f, Light* light);

  // scene_json_objects.cpp
  void read_spheres(const json& v, const std::string& path);
  void read_sphere_rows(Fields& top);
  void add_checked_triangle(const Vec3f corner[3], uint32_t material, const std::string& place,
                            const std::string& what);
  void read_triangles(const json& v, const std::string& path);
  void read_indexed_triangles(Fields& top);
  struct Transform {
    Vec3d translate{0, 0, 0};
    Vec3d scale{1, 1, 1};
    double rotate_degrees[3] = {0, 0, 0};  // about x, then y, then z
  };
  void read_meshes(const json& v, const std::string& path);
  std::optional<Transform> read_transform(const json& v, const std::string& path);
  static Vec3d apply(const Transform& t, Vec3d p);
  void add_mesh(const ObjMesh& mesh, const Transform& t, uint32_t material,
                const std::string& place, const std::string& shown);

  ErrorLog& log_;
  RowTables& tables_;
  std::string base_dir_;
  Scene* scene_ = nullptr;
  std::unordered_map<std::string, uint32_t> material_names_;
  size_t object_entries_ = 0;
};

}  // namespace raylab::scene_json
