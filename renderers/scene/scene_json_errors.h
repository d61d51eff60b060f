// The scene loader's error text and source positions: every message is one line,
// "FILE: PLACE: message", where PLACE is the JSON path of the offending value
// ("spheres[12].radius") or, for malformed JSON, "line L, column C".
#pragma once

#include <cstddef>
#include <nlohmann/json.hpp>
#include <string>
#include <string_view>
#include <utility>
#include <vector>

namespace raylab::scene_json {

using json = nlohmann::json;

// Control characters of the input (a key "c\nter", say) written as escapes: each error stays one
// line that starts with the file's name.
std::string printable(std::string_view text);

// The errors of one file, in the order found. Every error is counted; the first
// kMaxListedErrors are listed.
class ErrorLog {
 public:
  explicit ErrorLog(std::string file) : file_(std::move(file)) {}

  void add(std::string_view place, const std::string& message);
  // A message that already names its place (from validate_scene).
  void add_plain(const std::string& message);
  size_t count() const { return count_; }
  // The listed errors, and a last line saying how many more there were.
  std::vector<std::string> lines() const;

 private:
  std::string file_;
  std::vector<std::string> lines_;
  size_t count_ = 0;
};

// The lines joined by '\n' (a SceneError's message).
std::string join_lines(const std::vector<std::string>& lines);

// nlohmann counts the bytes it has read, up to the end of the offending token, and hands over
// the text read since the previous token (which may start with that token and whitespace).
// Point at the offending token's first byte.
std::string line_column(const std::string& text, size_t bytes_read, const std::string& token);

// What a message says was found instead: "a number", "an array", "null", ...
const char* type_name(const json& v);

}  // namespace raylab::scene_json
