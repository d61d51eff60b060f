// The scene reader's objects: spheres (objects and rows), triangles (objects, and faces over a
// vertex table) and OBJ meshes with their transforms. Every object is counted, good or bad, so
// that a scene whose objects are all wrong does not also say it has none.
#include "renderers/scene/scene_json_reader.h"

#include <algorithm>
#include <array>
#include <cmath>
#include <filesystem>
#include <numbers>
#include <vector>

#include "renderers/gcc_restrict_false_positive.h"
#include "renderers/scene/validate.h"

namespace raylab::scene_json {

void SceneReader::read_spheres(const json& v, const std::string& path) {
  if (!expect_array(v, path)) return;
  object_entries_ += v.size();
  for (size_t i = 0; i < v.size(); ++i) {
    const std::string p = index_path(path, i);
    if (!expect_object(v[i], p)) continue;
    Fields f(v[i], p, log_);
    std::optional<Vec3d> center;
    if (const json* c = f.required("center")) center = read_vec3(*c, f.path("center"), log_);
    float radius = 0;
    bool ok = read_float_field(f, "radius", kPositive, &radius, log_, true);
    std::optional<uint32_t> material;
    if (const json* m = f.required("material"))
      material = read_material_ref(*m, f.path("material"));
    f.reject_unknown();
    if (ok && center && material) scene_->add_sphere(to_float(*center), radius, *material);
  }
}

void SceneReader::read_sphere_rows(Fields& top) {
  const RowTable& t = table(top, "sphere_array");
  object_entries_ += t.widths.size();
  size_t offset = 0;
  for (size_t row = 0; row < t.widths.size(); ++row) {
    const size_t width = t.widths[row];
    const double* v = t.values.data() + offset;
    offset += width;
    if (width != 5) continue;
    if (fits_float(v[0]) && fits_float(v[1]) && fits_float(v[2]) && fits_float(v[3]) &&
        float(v[3]) > 0 && v[4] >= 0 && v[4] < double(scene_->materials.size()) &&
        v[4] == std::floor(v[4])) {
      scene_->add_sphere({float(v[0]), float(v[1]), float(v[2])}, float(v[3]), uint32_t(v[4]));
      continue;
    }
    const std::string p = index_path("sphere_array", row);
    bool ok = true;
    for (size_t c = 0; c < 4; ++c) ok &= bool(checked_number(v[c], index_path(p, c), log_));
    if (!ok) continue;
    const float radius = float(v[3]);
    if (!(radius > 0)) {
      log_.add(index_path(p, 3), "radius must be > 0 (got " + format_value(v[3]) + ")");
      continue;
    }
    auto material = material_index(v[4], index_path(p, 4));
    if (!material) continue;
    scene_->add_sphere({float(v[0]), float(v[1]), float(v[2])}, radius, *material);
  }
}

void SceneReader::add_checked_triangle(const Vec3f corner[3], uint32_t material,
                                       const std::string& place, const std::string& what) {
  if (triangle_is_degenerate(corner[0], corner[1], corner[2])) {
    log_.add(place, what + " has zero area (its vertices coincide or are collinear)");
    return;
  }
  const uint32_t a = scene_->add_vertex(corner[0]);
  const uint32_t b = scene_->add_vertex(corner[1]);
  const uint32_t c = scene_->add_vertex(corner[2]);
  scene_->add_triangle(a, b, c, material);
}

void SceneReader::read_triangles(const json& v, const std::string& path) {
  if (!expect_array(v, path)) return;
  object_entries_ += v.size();
  for (size_t i = 0; i < v.size(); ++i) {
    const std::string p = index_path(path, i);
    if (!expect_object(v[i], p)) continue;
    Fields f(v[i], p, log_);
    bool ok = true;
    Vec3f corner[3];
    if (const json* vs = f.required("vertices")) {
      if (!vs->is_array() || vs->size() != 3) {
        log_.add(f.path("vertices"),
                 std::string("expected 3 vertices [[x, y, z], [x, y, z], [x, y, z]], got ") +
                     (vs->is_array() ? std::to_string(vs->size()) : type_name(*vs)));
        ok = false;
      } else {
        for (size_t k = 0; k < 3; ++k) {
          auto c = read_vec3((*vs)[k], index_path(f.path("vertices"), k), log_);
          if (c)
            corner[k] = to_float(*c);
          else
            ok = false;
        }
      }
    } else {
      ok = false;
    }
    std::optional<uint32_t> material;
    if (const json* m = f.required("material"))
      material = read_material_ref(*m, f.path("material"));
    f.reject_unknown();
    if (ok && material) add_checked_triangle(corner, *material, f.path("vertices"), "triangle");
  }
}

void SceneReader::read_indexed_triangles(Fields& top) {
  const RowTable& vt = table(top, "vertices");
  const RowTable& ft = table(top, "faces");
  if (vt.present != ft.present) {
    log_.add(vt.present ? "faces" : "vertices",
             vt.present ? "missing: \"vertices\" needs \"faces\""
                        : "missing: \"faces\" index into a top-level \"vertices\" array");
    return;
  }
  object_entries_ += ft.widths.size();
  // Every row keeps its index (a rejected one as an unusable entry), so face indices stay right.
  std::vector<Vec3f> positions;
  positions.reserve(vt.widths.size());
  std::vector<bool> usable(vt.widths.size(), false);
  size_t offset = 0;
  for (size_t row = 0; row < vt.widths.size(); ++row) {
    const double* v = vt.values.data() + offset;
    offset += vt.widths[row];
    positions.push_back({0, 0, 0});
    if (vt.widths[row] != 3) continue;
    if (fits_float(v[0]) && fits_float(v[1]) && fits_float(v[2])) {
      positions.back() = {float(v[0]), float(v[1]), float(v[2])};
      usable[row] = true;
      continue;
    }
    const std::string p = index_path("vertices", row);
    bool ok = true;
    for (size_t c = 0; c < 3; ++c) ok &= bool(checked_number(v[c], index_path(p, c), log_));
    if (!ok) continue;
    positions.back() = {float(v[0]), float(v[1]), float(v[2])};
    usable[row] = true;
  }
  const uint32_t base = uint32_t(scene_->vertices.size());
  // Only vertices some good face uses would be needed, but keeping all of them keeps a saved
  // scene's vertex array identical on load.
  for (const Vec3f& p : positions) scene_->add_vertex(p);
  offset = 0;
  for (size_t row = 0; row < ft.widths.size(); ++row) {
    const double* v = ft.values.data() + offset;
    offset += ft.widths[row];
    if (ft.widths[row] != 4) continue;
    auto p = [&] { return index_path("faces", row); };
    uint32_t corner[3];
    bool ok = true;
    for (size_t c = 0; c < 3; ++c) {
      const double x = v[c];
      if (!(x >= 0 && x == std::floor(x) && x < double(positions.size()))) {
        log_.add(index_path(p(), c), "vertex index " + format_value(x) + " is not one of the " +
                                         std::to_string(positions.size()) + " vertices");
        ok = false;
        continue;
      }
      corner[c] = uint32_t(x);
      ok &= bool(usable[corner[c]]);
    }
    std::optional<uint32_t> material;
    if (v[3] >= 0 && v[3] < double(scene_->materials.size()) && v[3] == std::floor(v[3]))
      material = uint32_t(v[3]);
    else
      material = material_index(v[3], index_path(p(), 3));
    if (!ok || !material) continue;
    if (triangle_is_degenerate(positions[corner[0]], positions[corner[1]], positions[corner[2]])) {
      log_.add(p(), "face has zero area (its vertices coincide or are collinear)");
      continue;
    }
    scene_->add_triangle(base + corner[0], base + corner[1], base + corner[2], *material);
  }
}

void SceneReader::read_meshes(const json& v, const std::string& path) {
  if (!expect_array(v, path)) return;
  object_entries_ += v.size();
  for (size_t i = 0; i < v.size(); ++i) {
    const std::string p = index_path(path, i);
    if (!expect_object(v[i], p)) continue;
    Fields f(v[i], p, log_);
    std::optional<std::string> obj;
    if (const json* o = f.required("obj")) obj = read_string(*o, f.path("obj"), log_);
    if (obj && obj->empty()) {
      log_.add(f.path("obj"), "must not be empty");
      obj.reset();
    }
    std::optional<uint32_t> material;
    if (const json* m = f.required("material"))
      material = read_material_ref(*m, f.path("material"));
    std::optional<Transform> transform = Transform{};
    if (const json* t = f.optional("transform"))
      transform = read_transform(*t, f.path("transform"));
    f.reject_unknown();
    if (!obj) continue;
    std::filesystem::path file(*obj);
    if (file.is_relative()) file = std::filesystem::path(base_dir_) / file;
    const ObjMesh mesh = read_obj_mesh(file.string(), *obj);
    for (const std::string& e : mesh.errors) log_.add(f.path("obj"), e);
    if (!mesh.errors.empty() || !material || !transform) continue;
    add_mesh(mesh, *transform, *material, f.path("obj"), *obj);
  }
}

std::optional<SceneReader::Transform> SceneReader::read_transform(const json& v,
                                                                  const std::string& path) {
  if (!expect_object(v, path)) return std::nullopt;
  Fields f(v, path, log_);
  Transform t;
  bool ok = true;
  if (const json* x = f.optional("translate")) {
    auto tr = read_vec3(*x, f.path("translate"), log_);
    if (tr) t.translate = *tr;
    ok &= bool(tr);
  }
  if (const json* x = f.optional("scale")) {
    std::optional<Vec3d> s;
    if (x->is_number()) {
      if (auto k = read_number(*x, f.path("scale"), log_)) s = Vec3d(*k);
    } else {
      s = read_vec3(*x, f.path("scale"), log_);
    }
    if (s && (s->x == 0 || s->y == 0 || s->z == 0)) {
      log_.add(f.path("scale"), "must not be zero (it would flatten every face)");
      s.reset();
    }
    if (s) t.scale = *s;
    ok &= bool(s);
  }
  const char* rotations[3] = {"rotate_x", "rotate_y", "rotate_z"};
  for (int axis = 0; axis < 3; ++axis)
    if (const json* x = f.optional(rotations[axis])) {
      auto deg = read_number(*x, f.path(rotations[axis]), log_);
      if (deg) t.rotate_degrees[axis] = *deg;
      ok &= bool(deg);
    }
  f.reject_unknown();
  if (!ok) return std::nullopt;
  return t;
}

Vec3d SceneReader::apply(const Transform& t, Vec3d p) {
  p = p * t.scale;
  for (int axis = 0; axis < 3; ++axis) {
    if (t.rotate_degrees[axis] == 0) continue;
    const double a = t.rotate_degrees[axis] * (std::numbers::pi / 180.0);
    const double c = std::cos(a), s = std::sin(a);
    if (axis == 0) p = {p.x, c * p.y - s * p.z, s * p.y + c * p.z};
    if (axis == 1) p = {c * p.x + s * p.z, p.y, -s * p.x + c * p.z};
    if (axis == 2) p = {c * p.x - s * p.y, s * p.x + c * p.y, p.z};
  }
  return p + t.translate;
}

void SceneReader::add_mesh(const ObjMesh& mesh, const Transform& t, uint32_t material,
                           const std::string& place, const std::string& shown) {
  std::vector<Vec3f> positions;
  positions.reserve(mesh.positions.size());
  for (size_t i = 0; i < mesh.positions.size(); ++i) {
    const Vec3d p = apply(t, mesh.positions[i]);
    const double biggest = std::max({std::fabs(p.x), std::fabs(p.y), std::fabs(p.z)});
    if (!(biggest < 0x1.ffffffp+127)) {
      log_.add(place, shown + ": vertex " + std::to_string(i + 1) +
                          " is too large for a float after the transform");
      return;
    }
    positions.push_back(to_float(p));
  }
  const uint32_t base = uint32_t(scene_->vertices.size());
  std::vector<std::array<uint32_t, 3>> kept;
  kept.reserve(mesh.triangles.size());
  for (size_t k = 0; k < mesh.triangles.size(); ++k) {
    const auto& tri = mesh.triangles[k];
    if (triangle_is_degenerate(positions[tri[0]], positions[tri[1]], positions[tri[2]])) {
      const int line = mesh.triangle_line[k];
      RAYLAB_IGNORE_GCC_RESTRICT_BEGIN  // "x" + std::string: GCC 12's false -Wrestrict
      log_.add(place,
               shown + (line > 0 ? ":" + std::to_string(line) : "") +
                   ": face has zero area (its vertices coincide or are collinear" +
                   (t.scale.x == 1 && t.scale.y == 1 && t.scale.z == 1 ? ")"
                                                                       : ", after the transform)"));
      RAYLAB_IGNORE_GCC_RESTRICT_END
      continue;
    }
    kept.push_back(tri);
  }
  for (const Vec3f& p : positions) scene_->add_vertex(p);
  for (const auto& tri : kept)
    scene_->add_triangle(base + tri[0], base + tri[1], base + tri[2], material);
}

}  // namespace raylab::scene_json
