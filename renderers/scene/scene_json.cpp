// Reading: nlohmann's SAX parser drives our own handler, which builds a DOM for the small parts
// of a file and streams the big row arrays (sphere_array, material_array, vertices, faces)
// straight into flat tables of doubles, so a million-sphere file costs no million JSON nodes.
// (nlohmann's callback parser is no use here: it rescans the parent array after every object,
// quadratic in the array's length.) A walker then checks every field against the format and
// builds the Scene, collecting every error with its JSON path.
//
// Writing: text built by hand with std::to_chars (shortest round-trip digits), no DOM.
#include "renderers/scene/scene_json.h"

#include <algorithm>
#include <cerrno>
#include <charconv>
#include <cmath>
#include <cstdio>
#include <cstring>
#include <filesystem>
#include <limits>
#include <map>
#include <nlohmann/json.hpp>
#include <numbers>
#include <optional>
#include <string_view>
#include <unordered_map>

#include "renderers/edit_distance.h"
#include "renderers/scene/obj_mesh.h"
#include "renderers/scene/validate.h"

namespace raylab {
namespace {

using json = nlohmann::json;

// A file with a million bad radii should not print a million lines.
constexpr size_t kMaxListedErrors = 200;
// Arrays of this many entries or fewer are written as objects, longer ones as rows.
constexpr size_t kMaxObjectEntries = 100;
// Scene files nest a few levels; anything deeper is rejected before it costs memory.
constexpr size_t kMaxNesting = 64;

// ---------------------------------------------------------------------------------------------
// Errors

// Control characters of the input (a key "c\nter", say) written as escapes: each error stays one
// line that starts with the file's name.
std::string printable(std::string_view text) {
  std::string out;
  out.reserve(text.size());
  for (const char c : text) {
    const auto u = static_cast<unsigned char>(c);
    if (c == '\n') {
      out += "\\n";
    } else if (c == '\r') {
      out += "\\r";
    } else if (c == '\t') {
      out += "\\t";
    } else if (u < 0x20 || u == 0x7f) {
      char buf[8];
      std::snprintf(buf, sizeof buf, "\\x%02x", u);
      out += buf;
    } else {
      out += c;
    }
  }
  return out;
}

class ErrorLog {
 public:
  explicit ErrorLog(std::string file) : file_(std::move(file)) {}

  void add(std::string_view place, const std::string& message) {
    ++count_;
    if (lines_.size() < kMaxListedErrors)
      lines_.push_back(file_ + ": " + printable(place.empty() ? "(top level)" : place) + ": " +
                       printable(message));
  }
  // A message that already names its place (from validate_scene).
  void add_plain(const std::string& message) {
    ++count_;
    if (lines_.size() < kMaxListedErrors) lines_.push_back(file_ + ": " + printable(message));
  }
  size_t count() const { return count_; }
  std::vector<std::string> lines() const {
    std::vector<std::string> out = lines_;
    if (count_ > lines_.size())
      out.push_back(file_ + ": ... and " + std::to_string(count_ - lines_.size()) +
                    " more errors (the first " + std::to_string(lines_.size()) + " are listed)");
    return out;
  }

 private:
  std::string file_;
  std::vector<std::string> lines_;
  size_t count_ = 0;
};

std::string join_lines(const std::vector<std::string>& lines) {
  std::string out;
  for (const std::string& line : lines) {
    if (!out.empty()) out += '\n';
    out += line;
  }
  return out;
}

// nlohmann counts the bytes it has read, up to the end of the offending token, and hands over
// the text read since the previous token (which may start with that token and whitespace).
// Point at the offending token's first byte.
std::string line_column(const std::string& text, size_t bytes_read, const std::string& token) {
  size_t offset = std::min(bytes_read == 0 ? 0 : bytes_read - 1, text.size());
  if (!token.empty() && token.size() <= bytes_read && bytes_read <= text.size() &&
      text.compare(bytes_read - token.size(), token.size(), token) == 0) {
    size_t token_length = token.size();
    const bool whole_string = token.size() >= 2 && token.front() == '"' && token.back() == '"';
    if (!whole_string) {
      const size_t space = token.find_last_of(" \t\r\n");
      if (space != std::string::npos) token_length = token.size() - space - 1;
    }
    if (token_length > 0) offset = bytes_read - token_length;
  }
  size_t line = 1, line_start = 0;
  for (size_t i = 0; i < offset; ++i)
    if (text[i] == '\n') {
      ++line;
      line_start = i + 1;
    }
  return "line " + std::to_string(line) + ", column " + std::to_string(offset - line_start + 1);
}

const char* type_name(const json& v) {
  switch (v.type()) {
    case json::value_t::null:
      return "null";
    case json::value_t::boolean:
      return "a boolean";
    case json::value_t::string:
      return "a string";
    case json::value_t::array:
      return "an array";
    case json::value_t::object:
      return "an object";
    case json::value_t::number_integer:
    case json::value_t::number_unsigned:
    case json::value_t::number_float:
      return "a number";
    default:
      return "an unsupported value";
  }
}

// ---------------------------------------------------------------------------------------------
// Row tables: the compact array forms, streamed by the SAX handler.

struct TableSpec {
  const char* name;
  size_t min_width, max_width;
  const char* columns;  // for messages
};

constexpr TableSpec kTables[] = {
    {"sphere_array", 5, 5, "[x, y, z, radius, material]"},
    {"material_array", 3, 15,
     "[r, g, b, reflectivity, transparency, ka, kd, ks, shininess, ior, glossiness, "
     "glossy_transparency, specular r, specular g, specular b] (3 to 15 of them)"},
    {"vertices", 3, 3, "[x, y, z]"},
    {"faces", 4, 4, "[vertex a, vertex b, vertex c, material]"},
};

struct RowTable {
  const TableSpec* spec = nullptr;
  bool present = false;
  std::vector<double> values;   // the accepted rows, back to back
  std::vector<uint8_t> widths;  // per row; 0 = rejected (its error is logged)
};

using RowTables = std::map<std::string, RowTable, std::less<>>;

// ---------------------------------------------------------------------------------------------
// The SAX handler (the interface nlohmann::json::sax_parse expects).

class SceneSax {
 public:
  SceneSax(const std::string& text, ErrorLog& log, RowTables& tables)
      : text_(text), log_(log), tables_(tables) {}

  json root;
  bool syntax_failed = false;

  bool null() { return scalar(json(nullptr)); }
  bool boolean(bool v) { return scalar(json(v)); }
  bool number_integer(json::number_integer_t v) { return number(double(v), json(v)); }
  bool number_unsigned(json::number_unsigned_t v) { return number(double(v), json(v)); }
  bool number_float(json::number_float_t v, const std::string&) { return number(v, json(v)); }
  bool string(std::string& v) { return scalar(json(std::move(v))); }
  bool binary(json::binary_t&) { return scalar(json(nullptr)); }  // JSON text has none

  bool start_object(size_t) {
    if (table_) return table_container_start(false);
    return open(json::object());
  }
  bool end_object() {
    if (table_) return table_container_end();
    stack_.pop_back();
    return true;
  }
  bool start_array(size_t) {
    if (table_) return table_container_start(true);
    if (stack_.size() == 1 && stack_[0].node->is_object()) {
      auto it = tables_.find(pending_key_);
      if (it != tables_.end()) {
        table_ = &it->second;
        table_->present = true;
        return true;
      }
    }
    return open(json::array());
  }
  bool end_array() {
    if (table_) return table_container_end();
    stack_.pop_back();
    return true;
  }
  bool key(std::string& k) {
    if (table_) return true;  // inside a rejected row; already reported
    const json& object = *stack_.back().node;
    if (object.contains(k))
      log_.add(child_path(k), "duplicate field (a second value would silently replace the first)");
    pending_key_ = std::move(k);
    return true;
  }
  bool parse_error(size_t position, const std::string& last_token,
                   const nlohmann::detail::exception& e) {
    syntax_failed = true;
    // nlohmann's message: "[json.exception.parse_error.101] parse error at line 1, column 5:
    // syntax error ..."; keep what follows the place, which we compute ourselves.
    std::string message = e.what();
    size_t place = message.find("column");
    if (place != std::string::npos) place = message.find(": ", place);
    const bool syntax_error = place != std::string::npos;
    if (syntax_error) {
      message = "malformed JSON: " + message.substr(place + 2);
    } else if (message.rfind("[json.exception.", 0) == 0 &&
               message.find("] ") != std::string::npos) {
      // Other failures (a number that overflows a double) carry no place of their own.
      message = message.substr(message.find("] ") + 2);
      if (message.find("number overflow") != std::string::npos)
        message += " (numbers must be finite)";
    }
    std::string where = line_column(text_, position, last_token);
    // A syntax error's place is its line and column; a bad number's is also its field (the
    // last key read is no help for a missing comma, so it is left out there).
    const std::string path = syntax_error ? "" : path_now();
    if (!path.empty()) where += " (" + path + ")";
    log_.add(where, message);
    return false;
  }

 private:
  // An open object or array and its step from the parent ("key" or "[3]"); full paths are
  // only put together for messages, so deep nesting costs no quadratic string building.
  struct Open {
    json* node;
    std::string step;
  };

  std::string current_path() const {
    std::string path;
    // Very deep paths are shortened in the middle; no scene needs them.
    const size_t n = stack_.size();
    for (size_t i = 1; i < n; ++i) {
      if (n > 24 && i == 9) {
        path += "...";
        i = n - 9;
      }
      const std::string& step = stack_[i].step;
      if (!path.empty() && step[0] != '[') path += '.';
      path += step;
    }
    return path;
  }
  // The JSON path of the value being read now (for syntax errors).
  std::string path_now() const {
    if (table_) return in_row_ ? row_path() + "[" + std::to_string(column_) + "]" : row_path();
    if (stack_.empty()) return "";
    const json& top = *stack_.back().node;
    if (top.is_array()) return current_path() + "[" + std::to_string(top.size()) + "]";
    return pending_key_.empty() ? current_path() : child_path(pending_key_);
  }
  std::string child_path(const std::string& key) const {
    std::string base = current_path();
    return base.empty() ? key : base + "." + key;
  }

  json* insert(json&& value, std::string* step) {
    if (stack_.empty()) {
      root = std::move(value);
      return &root;
    }
    json& parent = *stack_.back().node;
    if (parent.is_array()) {
      if (step) *step = "[" + std::to_string(parent.size()) + "]";
      parent.push_back(std::move(value));
      return &parent.back();
    }
    if (step) *step = pending_key_;
    json& slot = parent[pending_key_];
    slot = std::move(value);
    return &slot;
  }
  // False (which stops the parse) past a nesting depth no scene needs: it bounds memory and
  // time for hostile input.
  bool open(json&& container) {
    if (stack_.size() >= kMaxNesting) {
      log_.add(current_path(),
               "nested deeper than " + std::to_string(kMaxNesting) + " levels: not a scene file");
      syntax_failed = true;
      return false;
    }
    std::string step;
    json* node = insert(std::move(container), &step);
    stack_.push_back({node, std::move(step)});
    return true;
  }
  bool scalar(json&& value) {
    if (table_) return table_value(false, 0, type_name(value));
    insert(std::move(value), nullptr);
    return true;
  }
  bool number(double value, json&& as_json) {
    if (table_) return table_value(true, value, "a number");
    insert(std::move(as_json), nullptr);
    return true;
  }

  // --- table mode: depth 0 = between rows, 1 = inside a row; skip_ > 0 inside rejected parts.
  std::string row_path() const {
    return std::string(table_->spec->name) + "[" + std::to_string(table_->widths.size()) + "]";
  }
  void reject_row() {
    table_->values.resize(row_start_);
    table_->widths.push_back(0);
    in_row_ = false;
  }
  bool table_value(bool is_number, double value, const char* what) {
    if (skip_ > 0) return true;
    if (!in_row_) {
      log_.add(row_path(),
               std::string("expected a row ") + table_->spec->columns + ", got " + what);
      row_start_ = table_->values.size();
      reject_row();
      return true;
    }
    if (is_number) {
      table_->values.push_back(value);
    } else if (row_ok_) {
      log_.add(row_path() + "[" + std::to_string(column_) + "]",
               std::string("expected a number, got ") + what);
      row_ok_ = false;
    }
    ++column_;
    return true;
  }
  bool table_container_start(bool is_array) {
    if (skip_ > 0) {
      ++skip_;
      return true;
    }
    if (!in_row_) {
      row_start_ = table_->values.size();
      if (is_array) {
        in_row_ = true;
        row_ok_ = true;
        column_ = 0;
      } else {
        log_.add(row_path(),
                 std::string("expected a row ") + table_->spec->columns + ", got an object");
        reject_row();
        skip_ = 1;
      }
      return true;
    }
    if (row_ok_)
      log_.add(row_path() + "[" + std::to_string(column_) + "]",
               std::string("expected a number, got ") + (is_array ? "an array" : "an object"));
    row_ok_ = false;
    ++column_;
    skip_ = 1;
    return true;
  }
  bool table_container_end() {
    if (skip_ > 0) {
      --skip_;
      return true;
    }
    if (in_row_) {
      const TableSpec& spec = *table_->spec;
      if (row_ok_ && (column_ < spec.min_width || column_ > spec.max_width)) {
        log_.add(row_path(), "expected a row " + std::string(spec.columns) + ", got " +
                                 std::to_string(column_) + " numbers");
        row_ok_ = false;
      }
      if (row_ok_) {
        table_->widths.push_back(uint8_t(column_));
        in_row_ = false;
      } else {
        reject_row();
      }
      return true;
    }
    // The table itself ends: leave an empty array in the DOM to say the field was there.
    table_ = nullptr;
    insert(json::array(), nullptr);
    return true;
  }

  const std::string& text_;
  ErrorLog& log_;
  RowTables& tables_;
  std::vector<Open> stack_;
  std::string pending_key_;

  RowTable* table_ = nullptr;
  bool in_row_ = false, row_ok_ = false;
  size_t column_ = 0, row_start_ = 0;
  int skip_ = 0;
};

// ---------------------------------------------------------------------------------------------
// Field access with paths

std::string index_path(const std::string& base, size_t i) {
  return base + "[" + std::to_string(i) + "]";
}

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
  void reject_unknown() {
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

 private:
  const json& object_;
  std::string path_;
  ErrorLog& log_;
  std::vector<std::string> known_;
};

// A number that is finite and fits a float (everything we store is float).
// The fast test for row values: finite and inside the float range (NaN fails it too). Paths for
// messages are only built when it fails, which keeps million-row tables fast.
bool fits_float(double v) {
  return std::fabs(v) < 0x1.ffffffp+127;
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

// A number in [lo, hi] (or (lo, hi] etc. per the flags), for messages that say the range.
struct Range {
  double lo, hi;
  bool lo_open = false, hi_open = false;
  bool contains(double x) const {
    return (lo_open ? x > lo : x >= lo) && (hi_open ? x < hi : x <= hi);
  }
  std::string describe() const {
    auto num = [](double x) {
      if (std::isinf(x)) return std::string(x > 0 ? "inf" : "-inf");
      char buf[32];
      std::snprintf(buf, sizeof buf, "%g", x);
      return std::string(buf);
    };
    if (std::isinf(hi)) return std::string(lo_open ? "> " : ">= ") + num(lo);
    return std::string(lo_open ? "in (" : "in [") + num(lo) + ", " + num(hi) +
           (hi_open ? ")" : "]");
  }
};
constexpr double kInf = std::numeric_limits<double>::infinity();
const Range kNonNegative{0, kInf, false, true};
const Range kPositive{0, kInf, true, true};
const Range kUnit{0, 1};
const Range kAnything{-kInf, kInf, true, true};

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

// The optional field `key` as a float in `range`; `*out` keeps its default when absent.
bool read_float_field(Fields& f, const char* key, const Range& range, float* out, ErrorLog& log,
                      bool required = false) {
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

Vec3f to_float(Vec3d v) {
  return Vec3f(v);
}

// Colours: [r, g, b] in linear [0, 1], or {"color255": [r, g, b]} on the paper's 0-255 scale.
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

// A direction as written, normalised; a vector already unit to float precision is kept bit for
// bit, so saving a loaded scene and loading it again changes nothing.
Vec3d unit_direction(Vec3d v) {
  const double len2 = dot(v, v);
  if (std::fabs(len2 - 1.0) <= 1e-6) return v;
  return v / std::sqrt(len2);
}

float cos_degrees(double degrees) {
  return float(std::cos(degrees * (std::numbers::pi / 180.0)));
}

bool bits_equal(float a, float b) {
  return std::memcmp(&a, &b, sizeof a) == 0;
}
bool bits_equal(Vec3f a, Vec3f b) {
  return bits_equal(a.x, b.x) && bits_equal(a.y, b.y) && bits_equal(a.z, b.z);
}

// ---------------------------------------------------------------------------------------------
// The walker: JSON -> Scene, every error logged with its path.

class SceneReader {
 public:
  SceneReader(ErrorLog& log, RowTables& tables, std::string base_dir)
      : log_(log), tables_(tables), base_dir_(std::move(base_dir)) {}

  void read(const json& root, Scene* scene) {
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

 private:
  bool read_header(Fields& top) {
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

  bool expect_object(const json& v, const std::string& path) {
    if (v.is_object()) return true;
    log_.add(path, std::string("expected an object, got ") + type_name(v));
    return false;
  }
  bool expect_array(const json& v, const std::string& path) {
    if (v.is_array()) return true;
    log_.add(path, std::string("expected an array, got ") + type_name(v));
    return false;
  }

  void read_camera(const json& v, const std::string& path) {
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

  void read_ambient(const json& v, const std::string& path) {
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

  // --- materials

  void read_materials(const json& v, const std::string& path) {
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

  // Row columns, in order; a row may stop after any column from the third on.
  struct MaterialColumn {
    const char* name;
    Range range;
  };

  void read_material_rows(Fields& top) {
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
  std::optional<uint32_t> read_material_ref(const json& v, const std::string& path) {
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

  std::optional<uint32_t> material_index(double x, const std::string& path) {
    const size_t count = scene_->materials.size();
    if (!(x >= 0 && x == std::floor(x) && x < double(count))) {
      log_.add(path, "material index " + format_value(x) + " is not one of the " +
                         std::to_string(count) + " materials (0 to " +
                         (count == 0 ? std::string("none") : std::to_string(count - 1)) + ")");
      return std::nullopt;
    }
    return uint32_t(x);
  }

  // --- lights

  void read_lights(const json& v, const std::string& path) {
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

  bool read_area_light(Fields& f, Light* light) {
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

  // --- objects

  void read_spheres(const json& v, const std::string& path) {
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

  const RowTable& table(Fields& top, const char* name) {
    const RowTable& t = tables_.find(name)->second;
    if (const json* v = top.optional(name)) {
      // The SAX handler took the rows and left an empty array; anything else is wrong here.
      if (!v->is_array() || !t.present)
        log_.add(name, std::string("expected an array of rows ") + t.spec->columns + ", got " +
                           type_name(*v));
    }
    return t;
  }

  void read_sphere_rows(Fields& top) {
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

  void add_checked_triangle(const Vec3f corner[3], uint32_t material, const std::string& place,
                            const std::string& what) {
    if (triangle_is_degenerate(corner[0], corner[1], corner[2])) {
      log_.add(place, what + " has zero area (its vertices coincide or are collinear)");
      return;
    }
    const uint32_t a = scene_->add_vertex(corner[0]);
    const uint32_t b = scene_->add_vertex(corner[1]);
    const uint32_t c = scene_->add_vertex(corner[2]);
    scene_->add_triangle(a, b, c, material);
  }

  void read_triangles(const json& v, const std::string& path) {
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

  void read_indexed_triangles(Fields& top) {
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
      if (triangle_is_degenerate(positions[corner[0]], positions[corner[1]],
                                 positions[corner[2]])) {
        log_.add(p(), "face has zero area (its vertices coincide or are collinear)");
        continue;
      }
      scene_->add_triangle(base + corner[0], base + corner[1], base + corner[2], *material);
    }
  }

  struct Transform {
    Vec3d translate{0, 0, 0};
    Vec3d scale{1, 1, 1};
    double rotate_degrees[3] = {0, 0, 0};  // about x, then y, then z
  };

  void read_meshes(const json& v, const std::string& path) {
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

  std::optional<Transform> read_transform(const json& v, const std::string& path) {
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

  static Vec3d apply(const Transform& t, Vec3d p) {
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

  void add_mesh(const ObjMesh& mesh, const Transform& t, uint32_t material,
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
        log_.add(place, shown + (line > 0 ? ":" + std::to_string(line) : "") +
                            ": face has zero area (its vertices coincide or are collinear" +
                            (t.scale.x == 1 && t.scale.y == 1 && t.scale.z == 1
                                 ? ")"
                                 : ", after the transform)"));
        continue;
      }
      kept.push_back(tri);
    }
    for (const Vec3f& p : positions) scene_->add_vertex(p);
    for (const auto& tri : kept)
      scene_->add_triangle(base + tri[0], base + tri[1], base + tri[2], material);
  }

  ErrorLog& log_;
  RowTables& tables_;
  std::string base_dir_;
  Scene* scene_ = nullptr;
  std::unordered_map<std::string, uint32_t> material_names_;
  size_t object_entries_ = 0;
};

// Parses and builds; returns the errors (empty = the scene is good).
std::vector<std::string> parse_scene(const std::string& text, const std::string& label,
                                     const std::string& base_dir, Scene* scene) {
  ErrorLog log(label);
  RowTables tables;
  for (const TableSpec& spec : kTables) tables[spec.name].spec = &spec;
  SceneSax sax(text, log, tables);
  bool parsed = false;
  try {
    parsed = json::sax_parse(text, &sax, json::input_format_t::json, /*strict=*/true,
                             /*ignore_comments=*/false);
  } catch (const std::exception& e) {
    // sax_parse reports through parse_error; this is the net for anything else it throws.
    if (!sax.syntax_failed) log.add("", std::string("cannot parse: ") + e.what());
    parsed = false;
  }
  if (!parsed || sax.syntax_failed) {
    if (log.count() == 0) log.add("", "malformed JSON");
    return log.lines();
  }
  try {
    SceneReader reader(log, tables, base_dir);
    reader.read(sax.root, scene);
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

// ---------------------------------------------------------------------------------------------
// Writing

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
