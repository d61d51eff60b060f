// Loading a scene file: parse_scene_json (the first pass, scene_json_sax.cpp) reads the text,
// then the SceneReader (the second pass, here and in scene_json_objects.cpp) checks every field
// against the format and builds the Scene, collecting every error with its JSON path; last,
// validate_scene checks what the format cannot say field by field.
#include "renderers/scene/scene_json_reader.h"

#include <algorithm>
#include <cerrno>
#include <cmath>
#include <cstdio>
#include <cstring>
#include <exception>
#include <filesystem>
#include <limits>
#include <stdexcept>
#include <vector>

#include "renderers/scene/scene_json.h"
#include "renderers/scene/validate.h"

namespace raylab {
namespace scene_json {
namespace {

// Row columns, in order; a row may stop after any column from the third on.
struct MaterialColumn {
  const char* name;
  Range range;
};

}  // namespace

void SceneReader::read(const json& root, Scene* scene) {
  scene_ = scene;
  if (!root.is_object()) {
    log_.add("", std::string("a scene file must be a JSON object, got ") + type_name(root));
    return;
  }
  Fields top(root, "", log_);
  if (!read_header(top)) return;  // not a scene file of this version: the rest means nothing
  if (const json* name = top.optional("name"))
    if (auto s = read_string(*name, "name", log_)) scene_->name = *s;
  if (const json* d = top.optional("description")) read_string(*d, "description", log_);

  if (const json* camera = top.required("camera")) read_camera(*camera, "camera");
  if (const json* bg = top.optional("background"))
    if (auto c = read_color(*bg, "background", log_)) scene_->background = *c;
  if (const json* ambient = top.optional("ambient")) read_ambient(*ambient, "ambient");

  if (const json* m = top.optional("materials")) read_materials(*m, "materials");
  read_material_rows(top);
  if (const json* lights = top.optional("lights")) read_lights(*lights, "lights");
  if (const json* spheres = top.optional("spheres")) read_spheres(*spheres, "spheres");
  read_sphere_rows(top);
  if (const json* t = top.optional("triangles")) read_triangles(*t, "triangles");
  read_indexed_triangles(top);
  if (const json* meshes = top.optional("meshes")) read_meshes(*meshes, "meshes");
  top.reject_unknown();

  if (object_entries_ == 0)
    log_.add("",
             "the scene has no objects (spheres, sphere_array, triangles, faces and meshes "
             "are all missing or empty)");
}

bool SceneReader::read_header(Fields& top) {
  const json* format = top.required("format");
  const json* version = top.required("version");
  bool ok = format && version;
  if (format) {
    auto s = read_string(*format, "format", log_);
    if (s && *s != "raylab-scene") {
      log_.add("format", "must be \"raylab-scene\" (got \"" + *s + "\")");
      ok = false;
    }
    ok = ok && s;
  }
  if (version) {
    auto v = read_integer(*version, "version", 0, std::numeric_limits<uint32_t>::max(), log_);
    if (v && *v != uint64_t(kSceneFormatVersion)) {
      log_.add("version", "unsupported version " + std::to_string(*v) + " (this build reads " +
                              std::to_string(kSceneFormatVersion) + ")");
      ok = false;
    }
    ok = ok && v;
  }
  return ok;
}

bool SceneReader::expect_object(const json& v, const std::string& path) {
  if (v.is_object()) return true;
  log_.add(path, std::string("expected an object, got ") + type_name(v));
  return false;
}

bool SceneReader::expect_array(const json& v, const std::string& path) {
  if (v.is_array()) return true;
  log_.add(path, std::string("expected an array, got ") + type_name(v));
  return false;
}

const RowTable& SceneReader::table(Fields& top, const char* name) {
  const RowTable& t = tables_.find(name)->second;
  if (const json* v = top.optional(name)) {
    // The SAX handler took the rows and left an empty array; anything else is wrong here.
    if (!v->is_array() || !t.present)
      log_.add(name, std::string("expected an array of rows ") + t.spec->columns + ", got " +
                         type_name(*v));
  }
  return t;
}

void SceneReader::read_camera(const json& v, const std::string& path) {
  if (!expect_object(v, path)) return;
  Fields f(v, path, log_);
  std::optional<Vec3d> position;
  if (const json* p = f.required("position")) position = read_vec3(*p, f.path("position"), log_);
  float fov = 30.0f;
  bool ok = read_float_field(f, "fov", {0, 180, true, true}, &fov, log_);
  uint32_t size[2] = {1280, 720};
  const char* size_keys[2] = {"width", "height"};
  for (int i = 0; i < 2; ++i)
    if (const json* s = f.optional(size_keys[i])) {
      auto n = read_integer(*s, f.path(size_keys[i]), 1, kMaxImageSide, log_);
      if (n)
        size[i] = uint32_t(*n);
      else
        ok = false;
    }
  const json* rotation = f.optional("rotation");
  const json* look_at = f.optional("look_at");
  const json* up = f.optional("up");
  const json* basis = f.optional("basis");
  const int forms = (rotation != nullptr) + (look_at != nullptr) + (basis != nullptr);
  if (forms != 1) {
    log_.add(path, forms == 0 ? "needs an orientation: \"rotation\" (pitch, yaw), \"look_at\" "
                                "or \"basis\""
                              : "give only one of \"rotation\", \"look_at\" and \"basis\"");
    ok = false;
  }
  if (up && !look_at) {
    log_.add(f.path("up"), "only goes with \"look_at\"");
    ok = false;
  }
  f.reject_unknown();
  if (!position) ok = false;
  Camera camera;
  if (rotation && expect_object(*rotation, f.path("rotation"))) {
    Fields r(*rotation, f.path("rotation"), log_);
    float pitch = 0, yaw = 0;
    bool angles_ok = read_float_field(r, "pitch", kAnything, &pitch, log_) &
                     read_float_field(r, "yaw", kAnything, &yaw, log_);
    r.reject_unknown();
    if (ok && angles_ok)
      camera = camera_from_euler(to_float(*position), pitch, yaw, fov, size[0], size[1]);
    ok = ok && angles_ok;
  } else if (rotation) {
    ok = false;
  }
  if (look_at) {
    auto target = read_vec3(*look_at, f.path("look_at"), log_);
    std::optional<Vec3d> up_hint = Vec3d{0, 1, 0};
    if (up) up_hint = read_vec3(*up, f.path("up"), log_);
    if (target && up_hint && position) {
      const Vec3f p = to_float(*position), t = to_float(*target), u = to_float(*up_hint);
      if (bits_equal(p, t) || (p.x == t.x && p.y == t.y && p.z == t.z)) {
        log_.add(f.path("look_at"), "equals the camera position: no view direction");
        ok = false;
      } else if (!(length(cross(Vec3d(u), Vec3d(t) - Vec3d(p))) >
                   1e-9 * length(Vec3d(u)) * length(Vec3d(t) - Vec3d(p)))) {
        log_.add(f.path("up"), "is zero or parallel to the view direction");
        ok = false;
      } else if (ok) {
        try {
          camera = camera_look_at(p, t, u, fov, size[0], size[1]);
        } catch (const std::invalid_argument& e) {
          log_.add(f.path("look_at"), e.what());
          ok = false;
        }
      }
    } else {
      ok = false;
    }
  }
  if (basis && expect_object(*basis, f.path("basis"))) {
    Fields b(*basis, f.path("basis"), log_);
    std::optional<Vec3d> axis[3];
    const char* names[3] = {"forward", "up", "right"};
    for (int i = 0; i < 3; ++i)
      if (const json* a = b.required(names[i])) axis[i] = read_vec3(*a, b.path(names[i]), log_);
    b.reject_unknown();
    if (axis[0] && axis[1] && axis[2]) {
      const Vec3d fw = *axis[0], upv = *axis[1], rt = *axis[2];
      bool unit = true;
      for (int i = 0; i < 3; ++i)
        if (!(std::fabs(length(*axis[i]) - 1) < 1e-5)) {
          log_.add(b.path(names[i]), "must be a unit vector");
          unit = false;
        }
      if (unit && !(std::fabs(dot(fw, upv)) < 1e-5 && std::fabs(dot(fw, rt)) < 1e-5 &&
                    std::fabs(dot(upv, rt)) < 1e-5 && length(cross(upv, fw) - rt) < 1e-4)) {
        log_.add(b.path(), "must be orthonormal with right = up x forward");
        unit = false;
      }
      if (unit && ok) {
        camera.position = to_float(*position);
        camera.forward = to_float(fw);
        camera.up = to_float(upv);
        camera.right = to_float(rt);
        camera.vfov_degrees = fov;
        camera.width = size[0];
        camera.height = size[1];
      }
      ok = ok && unit;
    } else {
      ok = false;
    }
  } else if (basis) {
    ok = false;
  }
  if (ok) scene_->camera = camera;
}

void SceneReader::read_ambient(const json& v, const std::string& path) {
  if (!expect_object(v, path)) return;
  Fields f(v, path, log_);
  Vec3f color{1, 1, 1};
  float intensity = 1;
  bool ok = read_color_field(f, "color", &color, log_) &
            read_float_field(f, "intensity", kNonNegative, &intensity, log_);
  f.reject_unknown();
  if (!ok) return;
  const Vec3d a = Vec3d(color) * double(intensity);
  if (!(std::max({a.x, a.y, a.z}) < 0x1.ffffffp+127)) {
    log_.add(path, "colour times intensity is too large for a float");
    return;
  }
  scene_->ambient = to_float(a);
}

void SceneReader::read_materials(const json& v, const std::string& path) {
  if (!expect_array(v, path)) return;
  for (size_t i = 0; i < v.size(); ++i) {
    const std::string p = index_path(path, i);
    const uint32_t index = uint32_t(scene_->materials.size());
    scene_->materials.push_back(Material{});  // keeps indices stable when one is bad
    if (!expect_object(v[i], p)) continue;
    Fields f(v[i], p, log_);
    Material m;
    if (const json* name = f.optional("name"))
      if (auto s = read_string(*name, f.path("name"), log_)) {
        if (s->empty())
          log_.add(f.path("name"), "must not be empty");
        else if (!material_names_.emplace(*s, index).second)
          log_.add(f.path("name"), "\"" + *s + "\" is already the name of material " +
                                       std::to_string(material_names_[*s]));
      }
    read_color_field(f, "diffuse", &m.diffuse, log_);
    read_color_field(f, "specular", &m.specular, log_);
    read_float_field(f, "ka", kNonNegative, &m.ka, log_);
    read_float_field(f, "kd", kNonNegative, &m.kd, log_);
    read_float_field(f, "ks", kNonNegative, &m.ks, log_);
    read_float_field(f, "shininess", kNonNegative, &m.shininess, log_);
    read_float_field(f, "reflectivity", kUnit, &m.reflectivity, log_);
    read_float_field(f, "transparency", kUnit, &m.transparency, log_);
    read_float_field(f, "ior", kPositive, &m.ior, log_);
    read_float_field(f, "glossiness", kNonNegative, &m.glossiness, log_);
    read_float_field(f, "glossy_transparency", kNonNegative, &m.glossy_transparency, log_);
    f.reject_unknown();
    scene_->materials[index] = m;
  }
}

void SceneReader::read_material_rows(Fields& top) {
  const RowTable& t = table(top, "material_array");
  static const MaterialColumn kColumns[15] = {{"r", kUnit},
                                              {"g", kUnit},
                                              {"b", kUnit},
                                              {"reflectivity", kUnit},
                                              {"transparency", kUnit},
                                              {"ka", kNonNegative},
                                              {"kd", kNonNegative},
                                              {"ks", kNonNegative},
                                              {"shininess", kNonNegative},
                                              {"ior", kPositive},
                                              {"glossiness", kNonNegative},
                                              {"glossy_transparency", kNonNegative},
                                              {"specular r", kUnit},
                                              {"specular g", kUnit},
                                              {"specular b", kUnit}};
  size_t offset = 0;
  for (size_t row = 0; row < t.widths.size(); ++row) {
    const size_t width = t.widths[row];
    const double* v = t.values.data() + offset;
    offset += width;
    Material m;
    float column[15] = {m.diffuse.x,    m.diffuse.y,  m.diffuse.z,  m.reflectivity,
                        m.transparency, m.ka,         m.kd,         m.ks,
                        m.shininess,    m.ior,        m.glossiness, m.glossy_transparency,
                        m.specular.x,   m.specular.y, m.specular.z};
    for (size_t c = 0; c < width; ++c) {
      const Range& range = kColumns[c].range;
      if (fits_float(v[c]) && range.contains(v[c]) && (!range.lo_open || float(v[c]) > 0)) {
        column[c] = float(v[c]);
        continue;
      }
      const std::string p = index_path(index_path("material_array", row), c);
      auto x = in_range(checked_number(v[c], p, log_), kColumns[c].range, p, log_);
      if (!x) continue;
      if (kColumns[c].range.lo_open && !(float(*x) > 0)) {
        log_.add(p, std::string(kColumns[c].name) + " must be > 0");
        continue;
      }
      column[c] = float(*x);
    }
    m.diffuse = {column[0], column[1], column[2]};
    m.reflectivity = column[3];
    m.transparency = column[4];
    m.ka = column[5];
    m.kd = column[6];
    m.ks = column[7];
    m.shininess = column[8];
    m.ior = column[9];
    m.glossiness = column[10];
    m.glossy_transparency = column[11];
    m.specular = {column[12], column[13], column[14]};
    scene_->materials.push_back(m);
  }
}

// A material by index or by name.
std::optional<uint32_t> SceneReader::read_material_ref(const json& v, const std::string& path) {
  if (v.is_string()) {
    const std::string name = v.get<std::string>();
    auto it = material_names_.find(name);
    if (it != material_names_.end()) return it->second;
    std::string known;
    size_t listed = 0;
    for (const auto& [n, index] : material_names_) {
      if (listed++ == 10) {
        known += ", ...";
        break;
      }
      known += (known.empty() ? "" : ", ") + n;
    }
    log_.add(path, "no material named \"" + name + "\"" +
                       (known.empty() ? " (no material has a name)" : " (named: " + known + ")"));
    return std::nullopt;
  }
  if (!v.is_number()) {
    log_.add(path, std::string("expected a material index or name, got ") + type_name(v));
    return std::nullopt;
  }
  return material_index(v.get<double>(), path);
}

std::optional<uint32_t> SceneReader::material_index(double x, const std::string& path) {
  const size_t count = scene_->materials.size();
  if (!(x >= 0 && x == std::floor(x) && x < double(count))) {
    log_.add(path, "material index " + format_value(x) + " is not one of the " +
                       std::to_string(count) + " materials (0 to " +
                       (count == 0 ? std::string("none") : std::to_string(count - 1)) + ")");
    return std::nullopt;
  }
  return uint32_t(x);
}

void SceneReader::read_lights(const json& v, const std::string& path) {
  if (!expect_array(v, path)) return;
  for (size_t i = 0; i < v.size(); ++i) {
    const std::string p = index_path(path, i);
    if (!expect_object(v[i], p)) continue;
    Fields f(v[i], p, log_);
    Light light;
    bool ok = true;
    std::string type;
    if (const json* t = f.required("type")) {
      auto s = read_string(*t, f.path("type"), log_);
      if (s) type = *s;
      ok = bool(s);
    } else {
      ok = false;
    }
    ok &= read_float_field(f, "intensity", kNonNegative, &light.intensity, log_);
    ok &= read_color_field(f, "color", &light.color, log_);
    auto vec_field = [&](const char* key, bool required) -> std::optional<Vec3d> {
      const json* x = required ? f.required(key) : f.optional(key);
      if (!x) return std::nullopt;
      return read_vec3(*x, f.path(key), log_);
    };
    auto direction_field = [&](const char* key, bool required) -> std::optional<Vec3d> {
      auto d = vec_field(key, required);
      if (d && !(length(*d) > 0)) {
        log_.add(f.path(key), "must not be the zero vector");
        return std::nullopt;
      }
      return d;
    };
    if (type == "point") {
      light.kind = LightKind::Point;
      auto position = vec_field("position", true);
      if (position) light.position = to_float(*position);
      ok &= bool(position);
    } else if (type == "directional") {
      light.kind = LightKind::Directional;
      auto d = direction_field("direction", true);
      if (d) light.direction = to_float(unit_direction(*d));
      ok &= bool(d);
    } else if (type == "spot") {
      light.kind = LightKind::Spot;
      auto position = vec_field("position", true);
      auto d = direction_field("direction", true);
      auto angle = read_double_field(f, "angle", {0, 180, true, true}, log_, true);
      // The inner angle defaults to the outer one (no falloff band). Plain values, not an
      // optional copy, which g++ 12 misreads as maybe-uninitialized.
      bool inner_ok = angle.has_value();
      double inner_degrees = angle.value_or(0.0);
      if (f.has("falloff_start")) {
        const auto start =
            read_double_field(f, "falloff_start", {0, 180, false, true}, log_, false);
        inner_ok = start.has_value();
        inner_degrees = start.value_or(0.0);
        if (start && angle && *start > *angle) {
          log_.add(f.path("falloff_start"),
                   "must not exceed angle (" + format_value(*angle) + " degrees)");
          inner_ok = false;
        }
      } else {
        f.optional("falloff_start");
      }
      if (position) light.position = to_float(*position);
      if (d) light.direction = to_float(unit_direction(*d));
      if (angle) light.cos_outer = cos_degrees(*angle);
      if (inner_ok) light.cos_inner = cos_degrees(inner_degrees);
      ok &= position && d && angle && inner_ok;
    } else if (type == "area") {
      light.kind = LightKind::Area;
      ok &= read_area_light(f, &light);
    } else if (!type.empty()) {
      log_.add(
          f.path("type"),
          "unknown light type \"" + type + "\" (known: point, directional, spot, area" +
              (type == "ambient" ? "; ambient light is the top-level \"ambient\" field)" : ")"));
      ok = false;
    }
    // Fields of an unknown type would all look unknown: its type error says enough.
    const bool known_type =
        type == "point" || type == "directional" || type == "spot" || type == "area";
    if (known_type) f.reject_unknown();
    if (ok) scene_->lights.push_back(light);
  }
}

bool SceneReader::read_area_light(Fields& f, Light* light) {
  bool ok = true;
  if (const json* c = f.required("center")) {
    auto center = read_vec3(*c, f.path("center"), log_);
    if (center) light->position = to_float(*center);
    ok &= bool(center);
  } else {
    ok = false;
  }
  if (const json* s = f.optional("samples")) {
    auto n = read_integer(*s, f.path("samples"), 1, kMaxAreaLightSamples, log_);
    if (n) light->samples = uint32_t(*n);
    ok &= bool(n);
  }
  const bool axis_form = f.has("u_axis") || f.has("v_axis");
  std::optional<Vec3d> u, v;
  if (axis_form) {
    // Edge vectors given directly (what save_scene_file writes when it must).
    if (const json* x = f.required("u_axis")) u = read_vec3(*x, f.path("u_axis"), log_);
    if (const json* x = f.required("v_axis")) v = read_vec3(*x, f.path("v_axis"), log_);
  } else {
    auto width = read_double_field(f, "width", kPositive, log_, true);
    auto height = read_double_field(f, "height", kPositive, log_, true);
    std::optional<Vec3d> u_dir = Vec3d{1, 0, 0}, v_dir = Vec3d{0, 1, 0};
    if (const json* x = f.optional("u_dir")) u_dir = read_vec3(*x, f.path("u_dir"), log_);
    if (const json* x = f.optional("v_dir")) v_dir = read_vec3(*x, f.path("v_dir"), log_);
    for (auto [dir, key] : {std::pair{&u_dir, "u_dir"}, std::pair{&v_dir, "v_dir"}})
      if (*dir && !(length(**dir) > 0)) {
        log_.add(f.path(key), "must not be the zero vector");
        dir->reset();
      }
    if (width && height && u_dir && v_dir) {
      u = unit_direction(*u_dir) * *width;
      v = unit_direction(*v_dir) * *height;
    }
  }
  if (!u || !v) return false;
  const Vec3f uf = to_float(*u), vf = to_float(*v);
  const double area = length(cross(Vec3d(uf), Vec3d(vf)));
  if (!(area > 1e-12 * length(Vec3d(uf)) * length(Vec3d(vf))) || !std::isfinite(area)) {
    log_.add(f.path(axis_form ? "v_axis" : "v_dir"),
             "is zero, parallel to the other edge or too large: the rectangle has no area");
    return false;
  }
  light->u_axis = uf;
  light->v_axis = vf;
  return ok;
}

}  // namespace scene_json

namespace {

using scene_json::ErrorLog;
using scene_json::join_lines;
using scene_json::json;
using scene_json::RowTables;
using scene_json::SceneReader;

// Parses and builds; returns the errors (empty = the scene is good).
std::vector<std::string> parse_scene(const std::string& text, const std::string& label,
                                     const std::string& base_dir, Scene* scene) {
  ErrorLog log(label);
  RowTables tables;
  json root;
  if (!scene_json::parse_scene_json(text, log, &tables, &root)) return log.lines();
  try {
    SceneReader reader(log, tables, base_dir);
    reader.read(root, scene);
  } catch (const std::exception& e) {
    log.add("", std::string("internal error while reading the scene: ") + e.what());
  }
  if (log.count() == 0) {
    for (const std::string& e : validate_scene(*scene)) log.add_plain(e);
  }
  return log.lines();
}

std::string read_whole_file(const std::string& path, std::vector<std::string>* errors) {
  std::string text;
  std::FILE* file = std::fopen(path.c_str(), "rb");
  if (!file) {
    errors->push_back(path + ": cannot open: " + std::strerror(errno));
    return text;
  }
  char buffer[1 << 16];
  size_t got;
  while ((got = std::fread(buffer, 1, sizeof buffer, file)) > 0) text.append(buffer, got);
  if (std::ferror(file)) errors->push_back(path + ": cannot read: " + std::strerror(errno));
  std::fclose(file);
  return text;
}

std::string folder_of(const std::string& path) {
  std::filesystem::path parent = std::filesystem::path(path).parent_path();
  return parent.empty() ? std::string(".") : parent.string();
}

std::vector<std::string> load_file(const std::string& path, Scene* scene) {
  std::vector<std::string> errors;
  const std::string text = read_whole_file(path, &errors);
  if (!errors.empty()) return errors;
  scene->name = std::filesystem::path(path).stem().string();
  return parse_scene(text, path, folder_of(path), scene);
}

}  // namespace

Scene load_scene_text(const std::string& text, const std::string& file_label,
                      const std::string& base_dir) {
  Scene scene;
  scene.name = std::filesystem::path(file_label).stem().string();
  std::vector<std::string> errors = parse_scene(text, file_label, base_dir, &scene);
  if (!errors.empty()) throw SceneError(join_lines(errors));
  return scene;
}

Scene load_scene_file(const std::string& path) {
  Scene scene;
  std::vector<std::string> errors = load_file(path, &scene);
  if (!errors.empty()) throw SceneError(join_lines(errors));
  return scene;
}

std::vector<std::string> validate_scene_file(const std::string& path) {
  Scene scene;
  return load_file(path, &scene);
}

}  // namespace raylab
