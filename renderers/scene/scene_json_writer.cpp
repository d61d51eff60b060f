// Writing a scene file: text built by hand with std::to_chars (shortest round-trip digits), no
// DOM, in forms that load back to bit-identical arrays: each form is checked against what the
// reader would compute from it (the same conversions, scene_json_fields.h) before it is chosen.
#include "renderers/scene/scene_json.h"

#include <algorithm>
#include <cerrno>
#include <charconv>
#include <cmath>
#include <cstdio>
#include <cstdlib>
#include <cstring>
#include <numbers>
#include <optional>
#include <string>
#include <string_view>
#include <vector>

#include "renderers/scene/scene_json_errors.h"
#include "renderers/scene/scene_json_fields.h"
#include "renderers/scene/validate.h"

namespace raylab {
namespace {

using scene_json::bits_equal;
using scene_json::cos_degrees;
using scene_json::join_lines;
using scene_json::json;
using scene_json::unit_direction;

// Arrays of this many entries or fewer are written as objects, longer ones as rows.
constexpr size_t kMaxObjectEntries = 100;

class Writer {
 public:
  std::string out;

  Writer& raw(std::string_view s) {
    out.append(s);
    return *this;
  }
  // Shortest digits that parse back to the same float, through double as nlohmann reads them.
  // Shortest digits are exact for float parsing but, for one float in 2^31 (7.038531e-26),
  // the double in between rounds the other way; then 9 digits, always exact (their error is
  // far below half a float ulp). -0 keeps its sign as "-0.0": a bare "-0" is an integer.
  Writer& f(float v) {
    if (v == 0 && std::signbit(v)) return raw("-0.0");
    char buf[32];
    auto r = std::to_chars(buf, buf + sizeof buf, v);
    double back = 0;
    std::from_chars(buf, r.ptr, back);
    if (!bits_equal(float(back), v))
      r = std::to_chars(buf, buf + sizeof buf, v, std::chars_format::general, 9);
    out.append(buf, r.ptr);
    return *this;
  }
  Writer& d(double v) {
    if (v == 0 && std::signbit(v)) return raw("-0.0");
    char buf[40];
    auto r = std::to_chars(buf, buf + sizeof buf, v);
    out.append(buf, r.ptr);
    return *this;
  }
  Writer& u(uint64_t v) {
    char buf[24];
    auto r = std::to_chars(buf, buf + sizeof buf, v);
    out.append(buf, r.ptr);
    return *this;
  }
  Writer& vec(Vec3f v) { return raw("[").f(v.x).raw(", ").f(v.y).raw(", ").f(v.z).raw("]"); }
  Writer& vec(Vec3d v) { return raw("[").d(v.x).raw(", ").d(v.y).raw(", ").d(v.z).raw("]"); }
  Writer& str(const std::string& s) {
    return raw(json(s).dump(-1, ' ', false, json::error_handler_t::replace));
  }
};

bool same_camera(const Camera& a, const Camera& b) {
  return bits_equal(a.position, b.position) && bits_equal(a.forward, b.forward) &&
         bits_equal(a.up, b.up) && bits_equal(a.right, b.right) &&
         bits_equal(a.vfov_degrees, b.vfov_degrees) && a.width == b.width && a.height == b.height;
}

// The shortest decimal (as a float) of `value` for which `reproduces` holds, or nullopt.
template <typename Check>
std::optional<float> shortest_float_reproducing(double value, Check reproduces) {
  for (int digits = 1; digits <= 9; ++digits) {
    char buf[40];
    std::snprintf(buf, sizeof buf, "%.*g", digits, value);
    const float candidate = float(std::strtod(buf, nullptr));
    if (reproduces(candidate)) return candidate;
  }
  return std::nullopt;
}
template <typename Check>
std::optional<double> shortest_double_reproducing(double value, Check reproduces) {
  for (int digits = 1; digits <= 17; ++digits) {
    char buf[40];
    std::snprintf(buf, sizeof buf, "%.*g", digits, value);
    const double candidate = std::strtod(buf, nullptr);
    if (reproduces(candidate)) return candidate;
  }
  return std::nullopt;
}

void write_camera(Writer& w, const Camera& c) {
  w.raw("  \"camera\": {\"position\": ").vec(c.position);
  const Vec3d fw(c.forward);
  const double pitch = std::asin(std::clamp(-fw.y, -1.0, 1.0)) * 180.0 / std::numbers::pi;
  const double yaw = std::atan2(fw.x, fw.z) * 180.0 / std::numbers::pi;
  auto euler = [&](float p, float y) {
    return camera_from_euler(c.position, p, y, c.vfov_degrees, c.width, c.height);
  };
  std::optional<float> best_pitch, best_yaw;
  // Try pitch and yaw with growing precision together; both must reproduce every bit.
  for (int digits = 1; digits <= 9 && !best_pitch; ++digits) {
    char buf[40];
    std::snprintf(buf, sizeof buf, "%.*g", digits, pitch);
    const float p = float(std::strtod(buf, nullptr));
    std::snprintf(buf, sizeof buf, "%.*g", digits, yaw);
    const float y = float(std::strtod(buf, nullptr));
    if (same_camera(euler(p, y), c)) {
      best_pitch = p;
      best_yaw = y;
    }
  }
  if (best_pitch) {
    w.raw(", \"rotation\": {\"pitch\": ").f(*best_pitch).raw(", \"yaw\": ").f(*best_yaw).raw("}");
  } else {
    const Vec3f target = c.position + c.forward;
    bool look_at_ok = false;
    try {
      look_at_ok = same_camera(
          camera_look_at(c.position, target, c.up, c.vfov_degrees, c.width, c.height), c);
    } catch (const std::exception&) {
    }
    if (look_at_ok)
      w.raw(", \"look_at\": ").vec(target).raw(", \"up\": ").vec(c.up);
    else
      w.raw(", \"basis\": {\"forward\": ")
          .vec(c.forward)
          .raw(", \"up\": ")
          .vec(c.up)
          .raw(", \"right\": ")
          .vec(c.right)
          .raw("}");
  }
  w.raw(", \"fov\": ").f(c.vfov_degrees).raw(", \"width\": ").u(c.width);
  w.raw(", \"height\": ").u(c.height).raw("},\n");
}

void write_light(Writer& w, const Light& l) {
  w.raw("    {\"type\": ");
  switch (l.kind) {
    case LightKind::Point:
      w.raw("\"point\", \"position\": ").vec(l.position);
      break;
    case LightKind::Directional:
      w.raw("\"directional\", \"direction\": ").vec(l.direction);
      break;
    case LightKind::Spot: {
      w.raw("\"spot\", \"position\": ").vec(l.position).raw(", \"direction\": ").vec(l.direction);
      auto angle_of = [](float cosine) {
        return std::acos(std::clamp(double(cosine), -1.0, 1.0)) * 180.0 / std::numbers::pi;
      };
      auto write_angle = [&](const char* key, float cosine) {
        const double a = angle_of(cosine);
        auto best =
            shortest_double_reproducing(a, [&](double x) { return cos_degrees(x) == cosine; });
        w.raw(", \"").raw(key).raw("\": ").d(best ? *best : a);
      };
      write_angle("angle", l.cos_outer);
      if (!bits_equal(l.cos_inner, l.cos_outer)) write_angle("falloff_start", l.cos_inner);
      break;
    }
    case LightKind::Area: {
      w.raw("\"area\", \"center\": ").vec(l.position);
      const Vec3d u(l.u_axis), v(l.v_axis);
      const double width = length(u), height = length(v);
      const Vec3d u_dir = u / width, v_dir = v / height;
      // What the loader computes from width, height and the directions.
      const bool reproduces = bits_equal(Vec3f(unit_direction(u_dir) * width), l.u_axis) &&
                              bits_equal(Vec3f(unit_direction(v_dir) * height), l.v_axis);
      if (reproduces) {
        w.raw(", \"width\": ").d(width).raw(", \"height\": ").d(height);
        w.raw(", \"u_dir\": ").vec(u_dir).raw(", \"v_dir\": ").vec(v_dir);
      } else {
        w.raw(", \"u_axis\": ").vec(l.u_axis).raw(", \"v_axis\": ").vec(l.v_axis);
      }
      w.raw(", \"samples\": ").u(l.samples);
      break;
    }
  }
  w.raw(", \"intensity\": ").f(l.intensity).raw(", \"color\": ").vec(l.color).raw("}");
}

void write_material_object(Writer& w, const Material& m) {
  w.raw("    {\"diffuse\": ").vec(m.diffuse).raw(", \"specular\": ").vec(m.specular);
  w.raw(", \"ka\": ").f(m.ka).raw(", \"kd\": ").f(m.kd).raw(", \"ks\": ").f(m.ks);
  w.raw(", \"shininess\": ").f(m.shininess).raw(", \"reflectivity\": ").f(m.reflectivity);
  w.raw(", \"transparency\": ").f(m.transparency).raw(", \"ior\": ").f(m.ior);
  w.raw(", \"glossiness\": ").f(m.glossiness);
  w.raw(", \"glossy_transparency\": ").f(m.glossy_transparency).raw("}");
}

void write_material_row(Writer& w, const Material& m) {
  const float column[15] = {m.diffuse.x,    m.diffuse.y,  m.diffuse.z,  m.reflectivity,
                            m.transparency, m.ka,         m.kd,         m.ks,
                            m.shininess,    m.ior,        m.glossiness, m.glossy_transparency,
                            m.specular.x,   m.specular.y, m.specular.z};
  static const Material kDefault{};
  const float defaults[15] = {
      kDefault.diffuse.x,    kDefault.diffuse.y,  kDefault.diffuse.z,  kDefault.reflectivity,
      kDefault.transparency, kDefault.ka,         kDefault.kd,         kDefault.ks,
      kDefault.shininess,    kDefault.ior,        kDefault.glossiness, kDefault.glossy_transparency,
      kDefault.specular.x,   kDefault.specular.y, kDefault.specular.z};
  // Trailing columns equal to the defaults are left out: a generated sphere's material is its
  // colour and reflectivity.
  size_t width = 15;
  while (width > 3 && bits_equal(column[width - 1], defaults[width - 1])) --width;
  w.raw("    [");
  for (size_t c = 0; c < width; ++c) {
    if (c) w.raw(",");
    w.f(column[c]);
  }
  w.raw("]");
}

template <typename Item>
void write_list(Writer& w, const char* key, size_t count, Item item, bool last = false) {
  w.raw("  \"").raw(key).raw("\": [\n");
  for (size_t i = 0; i < count; ++i) {
    item(i);
    w.raw(i + 1 < count ? ",\n" : "\n");
  }
  w.raw(last ? "  ]\n" : "  ],\n");
}

}  // namespace

std::string scene_to_json_text(const Scene& s) {
  std::vector<std::string> problems = validate_scene(s);
  if (!problems.empty()) throw SceneError("cannot save an invalid scene:\n" + join_lines(problems));
  Writer w;
  w.out.reserve(256 + s.spheres.size() * 64 + s.materials.size() * 48 + s.vertices.size() * 40 +
                s.triangles.size() * 32);
  w.raw("{\n  \"format\": \"raylab-scene\",\n  \"version\": ").u(kSceneFormatVersion);
  w.raw(",\n  \"name\": ").str(s.name).raw(",\n");
  write_camera(w, s.camera);
  w.raw("  \"background\": ").vec(s.background).raw(",\n");
  // ambient = colour * intensity; a power of two scales a bright ambient into [0, 1] exactly.
  float scale = 1;
  while (std::max({s.ambient.x, s.ambient.y, s.ambient.z}) / scale > 1) scale *= 2;
  w.raw("  \"ambient\": {\"color\": ").vec(s.ambient / scale).raw(", \"intensity\": ").f(scale);
  w.raw("},\n");
  write_list(w, "lights", s.lights.size(), [&](size_t i) { write_light(w, s.lights[i]); });

  const bool has_triangles = !s.triangles.empty();
  if (s.materials.size() <= kMaxObjectEntries)
    write_list(w, "materials", s.materials.size(),
               [&](size_t i) { write_material_object(w, s.materials[i]); });
  else
    write_list(w, "material_array", s.materials.size(),
               [&](size_t i) { write_material_row(w, s.materials[i]); });

  const bool last_is_spheres = !has_triangles;
  if (s.spheres.size() <= kMaxObjectEntries)
    write_list(
        w, "spheres", s.spheres.size(),
        [&](size_t i) {
          const Vec4f& sp = s.spheres[i];
          w.raw("    {\"center\": ").vec(Vec3f{sp.x, sp.y, sp.z}).raw(", \"radius\": ").f(sp.w);
          w.raw(", \"material\": ").u(s.sphere_material[i]).raw("}");
        },
        last_is_spheres);
  else
    write_list(
        w, "sphere_array", s.spheres.size(),
        [&](size_t i) {
          const Vec4f& sp = s.spheres[i];
          w.raw("    [").f(sp.x).raw(",").f(sp.y).raw(",").f(sp.z).raw(",").f(sp.w).raw(",");
          w.u(s.sphere_material[i]).raw("]");
        },
        last_is_spheres);

  if (has_triangles) {
    // Triangles that own their three vertices, in order, read back the same from the
    // "triangles" form; anything else (shared vertices, meshes) goes out indexed.
    bool soup = s.vertices.size() == 3 * s.triangles.size();
    for (size_t i = 0; soup && i < s.triangles.size(); ++i)
      soup = s.triangles[i].x == 3 * i && s.triangles[i].y == 3 * i + 1 &&
             s.triangles[i].z == 3 * i + 2;
    if (soup && s.triangles.size() <= kMaxObjectEntries) {
      write_list(
          w, "triangles", s.triangles.size(),
          [&](size_t i) {
            w.raw("    {\"vertices\": [").vec(s.vertices[3 * i]).raw(", ");
            w.vec(s.vertices[3 * i + 1]).raw(", ").vec(s.vertices[3 * i + 2]);
            w.raw("], \"material\": ").u(s.triangle_material[i]).raw("}");
          },
          true);
    } else {
      write_list(w, "vertices", s.vertices.size(), [&](size_t i) {
        const Vec3f& v = s.vertices[i];
        w.raw("    [").f(v.x).raw(",").f(v.y).raw(",").f(v.z).raw("]");
      });
      write_list(
          w, "faces", s.triangles.size(),
          [&](size_t i) {
            const Vec3u& t = s.triangles[i];
            w.raw("    [").u(t.x).raw(",").u(t.y).raw(",").u(t.z).raw(",");
            w.u(s.triangle_material[i]).raw("]");
          },
          true);
    }
  }
  w.raw("}\n");
  return std::move(w.out);
}

void save_scene_file(const Scene& scene, const std::string& path) {
  const std::string text = scene_to_json_text(scene);
  std::FILE* file = std::fopen(path.c_str(), "wb");
  if (!file) throw SceneError(path + ": cannot write: " + std::strerror(errno));
  const bool written = std::fwrite(text.data(), 1, text.size(), file) == text.size();
  const bool closed = std::fclose(file) == 0;
  if (!written || !closed) throw SceneError(path + ": cannot write: " + std::strerror(errno));
}

}  // namespace raylab
