// Typed field readers of the scene loader: each reads one JSON value as the format wants it (a
// number in a range, a whole number, a vector, a colour, a string) and logs what is wrong with
// it at its JSON path; Fields reads one object and reports the fields nobody asked for. Also the
// conversions the writer checks its output with, so that what it writes reads back bit for bit.
#pragma once

#include <cmath>
#include <cstdint>
#include <cstring>
#include <limits>
#include <optional>
#include <string>
#include <string_view>
#include <utility>
#include <vector>

#include "renderers/core/vec.h"
#include "renderers/scene/scene_json_errors.h"

namespace raylab::scene_json {

// "base[i]".
std::string index_path(const std::string& base, size_t i);

// One JSON object being read: remembers which fields were asked for, so the rest are unknown.
class Fields {
 public:
  Fields(const json& object, std::string path, ErrorLog& log)
      : object_(object), path_(std::move(path)), log_(log) {}

  const json* optional(const char* key) {
    known_.push_back(key);
    auto it = object_.find(key);
    return it == object_.end() ? nullptr : &*it;
  }
  const json* required(const char* key) {
    const json* v = optional(key);
    if (!v) log_.add(path(key), "missing (required)");
    return v;
  }
  bool has(const char* key) const { return object_.contains(key); }
  std::string path(std::string_view key) const {
    return path_.empty() ? std::string(key) : path_ + "." + std::string(key);
  }
  const std::string& path() const { return path_; }

  // Reports every field that was never asked for, with the nearest known name.
  void reject_unknown();

 private:
  const json& object_;
  std::string path_;
  ErrorLog& log_;
  std::vector<std::string> known_;
};

// The fast test for row values: finite and inside the float range (NaN fails it too). Paths for
// messages are only built when it fails, which keeps million-row tables fast.
inline bool fits_float(double v) {
  return std::fabs(v) < 0x1.ffffffp+127;
}

// A number that is finite and fits a float (everything we store is float).
std::optional<double> checked_number(double v, const std::string& path, ErrorLog& log);
std::optional<double> read_number(const json& v, const std::string& path, ErrorLog& log);

// A number in [lo, hi] (or (lo, hi] etc. per the flags), for messages that say the range.
struct Range {
  double lo, hi;
  bool lo_open = false, hi_open = false;
  bool contains(double x) const {
    return (lo_open ? x > lo : x >= lo) && (hi_open ? x < hi : x <= hi);
  }
  std::string describe() const;
};
inline constexpr double kInf = std::numeric_limits<double>::infinity();
inline constexpr Range kNonNegative{0, kInf, false, true};
inline constexpr Range kPositive{0, kInf, true, true};
inline constexpr Range kUnit{0, 1};
inline constexpr Range kAnything{-kInf, kInf, true, true};

// A value in a message: "%.9g".
std::string format_value(double x);

// `v` when it is in `range`; else nullopt, and the error says the range.
std::optional<double> in_range(std::optional<double> v, const Range& range, const std::string& path,
                               ErrorLog& log);

// The optional field `key` as a float in `range`; `*out` keeps its default when absent.
bool read_float_field(Fields& f, const char* key, const Range& range, float* out, ErrorLog& log,
                      bool required = false);
std::optional<double> read_double_field(Fields& f, const char* key, const Range& range,
                                        ErrorLog& log, bool required);
// A whole number in [lo, hi].
std::optional<uint64_t> read_integer(const json& v, const std::string& path, uint64_t lo,
                                     uint64_t hi, ErrorLog& log);
// [x, y, z], each a finite number that fits a float.
std::optional<Vec3d> read_vec3(const json& v, const std::string& path, ErrorLog& log);

inline Vec3f to_float(Vec3d v) {
  return Vec3f(v);
}

// Colours: [r, g, b] in linear [0, 1], or {"color255": [r, g, b]} on the paper's 0-255 scale.
std::optional<Vec3f> read_color(const json& v, const std::string& path, ErrorLog& log);
// The optional colour field `key`; `*out` keeps its default when absent.
bool read_color_field(Fields& f, const char* key, Vec3f* out, ErrorLog& log);
std::optional<std::string> read_string(const json& v, const std::string& path, ErrorLog& log);

// A direction as written, normalised; a vector already unit to float precision is kept bit for
// bit, so saving a loaded scene and loading it again changes nothing.
Vec3d unit_direction(Vec3d v);

// cos(degrees) as a float, as the loader stores a spot light's angles.
float cos_degrees(double degrees);

inline bool bits_equal(float a, float b) {
  return std::memcmp(&a, &b, sizeof a) == 0;
}
inline bool bits_equal(Vec3f a, Vec3f b) {
  return bits_equal(a.x, b.x) && bits_equal(a.y, b.y) && bits_equal(a.z, b.z);
}

}  // namespace raylab::scene_json
