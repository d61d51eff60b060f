#include "renderers/scene/scene_json_sax.h"

#include <exception>
#include <utility>

#include "renderers/gcc_restrict_false_positive.h"

namespace raylab::scene_json {
namespace {

// Scene files nest a few levels; anything deeper is rejected before it costs memory.
constexpr size_t kMaxNesting = 64;

constexpr TableSpec kTables[] = {
    {"sphere_array", 5, 5, "[x, y, z, radius, material]"},
    {"material_array", 3, 15,
     "[r, g, b, reflectivity, transparency, ka, kd, ks, shininess, ior, glossiness, "
     "glossy_transparency, specular r, specular g, specular b] (3 to 15 of them)"},
    {"vertices", 3, 3, "[x, y, z]"},
    {"faces", 4, 4, "[vertex a, vertex b, vertex c, material]"},
};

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
      RAYLAB_IGNORE_GCC_RESTRICT_BEGIN  // "x" + std::string: GCC 12's false -Wrestrict
      if (step) *step = "[" + std::to_string(parent.size()) + "]";
      RAYLAB_IGNORE_GCC_RESTRICT_END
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

}  // namespace

bool parse_scene_json(const std::string& text, ErrorLog& log, RowTables* tables, json* root) {
  for (const TableSpec& spec : kTables) (*tables)[spec.name].spec = &spec;
  SceneSax sax(text, log, *tables);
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
    return false;
  }
  *root = std::move(sax.root);
  return true;
}

}  // namespace raylab::scene_json
