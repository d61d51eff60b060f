#include "renderers/scene/scene_json_fields.h"

#include <algorithm>
#include <cstdio>
#include <numbers>

#include "renderers/edit_distance.h"

namespace raylab::scene_json {

std::string index_path(const std::string& base, size_t i) {
  return base + "[" + std::to_string(i) + "]";
}

void Fields::reject_unknown() {
  for (auto it = object_.begin(); it != object_.end(); ++it) {
    const std::string& key = it.key();
    if (std::find(known_.begin(), known_.end(), key) != known_.end()) continue;
    std::string message = "unknown field";
    size_t best = 3;
    std::string suggestion;
    for (const std::string& k : known_) {
      size_t d = edit_distance(key, k);
      if (d < best) {
        best = d;
        suggestion = k;
      }
    }
    if (!suggestion.empty()) message += " (did you mean \"" + suggestion + "\"?)";
    log_.add(path(key), message);
  }
}

std::optional<double> checked_number(double v, const std::string& path, ErrorLog& log) {
  if (!std::isfinite(v)) {
    log.add(path, "must be a finite number (got an infinite value)");
    return std::nullopt;
  }
  // Doubles from 2^128 - 2^103 on round to infinity as floats.
  if (std::fabs(v) >= 0x1.ffffffp+127) {
    log.add(path, "is too large for a 32-bit float");
    return std::nullopt;
  }
  return v;
}

std::optional<double> read_number(const json& v, const std::string& path, ErrorLog& log) {
  if (!v.is_number()) {
    log.add(path, std::string("expected a number, got ") + type_name(v));
    return std::nullopt;
  }
  return checked_number(v.get<double>(), path, log);
}

std::string Range::describe() const {
  auto num = [](double x) {
    if (std::isinf(x)) return std::string(x > 0 ? "inf" : "-inf");
    char buf[32];
    std::snprintf(buf, sizeof buf, "%g", x);
    return std::string(buf);
  };
  if (std::isinf(hi)) return std::string(lo_open ? "> " : ">= ") + num(lo);
  return std::string(lo_open ? "in (" : "in [") + num(lo) + ", " + num(hi) + (hi_open ? ")" : "]");
}

std::string format_value(double x) {
  char buf[32];
  std::snprintf(buf, sizeof buf, "%.9g", x);
  return buf;
}

std::optional<double> in_range(std::optional<double> v, const Range& range, const std::string& path,
                               ErrorLog& log) {
  if (!v) return v;
  if (!range.contains(*v)) {
    log.add(path, "must be " + range.describe() + " (got " + format_value(*v) + ")");
    return std::nullopt;
  }
  return v;
}

bool read_float_field(Fields& f, const char* key, const Range& range, float* out, ErrorLog& log,
                      bool required) {
  const json* v = required ? f.required(key) : f.optional(key);
  if (!v) return !required;
  auto x = in_range(read_number(*v, f.path(key), log), range, f.path(key), log);
  if (!x) return false;
  // Positive numbers below the float range would become 0; the range check must see that.
  if (range.lo_open && float(*x) <= range.lo) {
    log.add(f.path(key), "must be " + range.describe() + " (got " + format_value(*x) +
                             ", which is 0 as a float)");
    return false;
  }
  *out = float(*x);
  return true;
}

std::optional<double> read_double_field(Fields& f, const char* key, const Range& range,
                                        ErrorLog& log, bool required) {
  const json* v = required ? f.required(key) : f.optional(key);
  if (!v) return std::nullopt;
  return in_range(read_number(*v, f.path(key), log), range, f.path(key), log);
}

std::optional<uint64_t> read_integer(const json& v, const std::string& path, uint64_t lo,
                                     uint64_t hi, ErrorLog& log) {
  auto x = read_number(v, path, log);
  if (!x) return std::nullopt;
  if (*x != std::floor(*x)) {
    log.add(path, "must be a whole number (got " + format_value(*x) + ")");
    return std::nullopt;
  }
  if (*x < double(lo) || *x > double(hi)) {
    log.add(path, "must be in [" + std::to_string(lo) + ", " + std::to_string(hi) + "] (got " +
                      format_value(*x) + ")");
    return std::nullopt;
  }
  return uint64_t(*x);
}

std::optional<Vec3d> read_vec3(const json& v, const std::string& path, ErrorLog& log) {
  if (!v.is_array() || v.size() != 3) {
    log.add(path, std::string("expected an array of 3 numbers, got ") +
                      (v.is_array() ? "an array of " + std::to_string(v.size()) : type_name(v)));
    return std::nullopt;
  }
  double c[3];
  bool ok = true;
  for (size_t i = 0; i < 3; ++i) {
    auto x = read_number(v[i], index_path(path, i), log);
    if (x)
      c[i] = *x;
    else
      ok = false;
  }
  if (!ok) return std::nullopt;
  return Vec3d{c[0], c[1], c[2]};
}

std::optional<Vec3f> read_color(const json& v, const std::string& path, ErrorLog& log) {
  if (v.is_object()) {
    Fields f(v, path, log);
    const json* c = f.required("color255");
    f.reject_unknown();
    if (!c) return std::nullopt;
    auto rgb = read_vec3(*c, f.path("color255"), log);
    if (!rgb) return std::nullopt;
    const double channel[3] = {rgb->x, rgb->y, rgb->z};
    for (size_t i = 0; i < 3; ++i)
      if (!(channel[i] >= 0 && channel[i] <= 255)) {
        log.add(index_path(f.path("color255"), i),
                "must be in [0, 255] (got " + format_value(channel[i]) + ")");
        return std::nullopt;
      }
    return Vec3f(float(rgb->x / 255.0), float(rgb->y / 255.0), float(rgb->z / 255.0));
  }
  if (!v.is_array()) {
    log.add(path, std::string("expected a colour [r, g, b] or {\"color255\": [r, g, b]}, got ") +
                      type_name(v));
    return std::nullopt;
  }
  auto rgb = read_vec3(v, path, log);
  if (!rgb) return std::nullopt;
  const double channel[3] = {rgb->x, rgb->y, rgb->z};
  for (size_t i = 0; i < 3; ++i)
    if (!(channel[i] >= 0 && channel[i] <= 1)) {
      std::string hint = channel[i] > 1 && channel[i] <= 255
                             ? "; for the paper's 0-255 values write {\"color255\": [r, g, b]}"
                             : "";
      log.add(index_path(path, i),
              "colour channels must be in [0, 1] (got " + format_value(channel[i]) + ")" + hint);
      return std::nullopt;
    }
  return to_float(*rgb);
}

bool read_color_field(Fields& f, const char* key, Vec3f* out, ErrorLog& log) {
  const json* v = f.optional(key);
  if (!v) return true;
  auto c = read_color(*v, f.path(key), log);
  if (c) *out = *c;
  return bool(c);
}

std::optional<std::string> read_string(const json& v, const std::string& path, ErrorLog& log) {
  if (!v.is_string()) {
    log.add(path, std::string("expected a string, got ") + type_name(v));
    return std::nullopt;
  }
  return v.get<std::string>();
}

Vec3d unit_direction(Vec3d v) {
  const double len2 = dot(v, v);
  if (std::fabs(len2 - 1.0) <= 1e-6) return v;
  return v / std::sqrt(len2);
}

float cos_degrees(double degrees) {
  return float(std::cos(degrees * (std::numbers::pi / 180.0)));
}

}  // namespace raylab::scene_json
