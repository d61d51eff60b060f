#include "renderers/scene/scene_json_errors.h"

#include <algorithm>
#include <cstdio>

namespace raylab::scene_json {
namespace {

// A file with a million bad radii should not print a million lines.
constexpr size_t kMaxListedErrors = 200;

}  // namespace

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

void ErrorLog::add(std::string_view place, const std::string& message) {
  ++count_;
  if (lines_.size() < kMaxListedErrors)
    lines_.push_back(file_ + ": " + printable(place.empty() ? "(top level)" : place) + ": " +
                     printable(message));
}

void ErrorLog::add_plain(const std::string& message) {
  ++count_;
  if (lines_.size() < kMaxListedErrors) lines_.push_back(file_ + ": " + printable(message));
}

std::vector<std::string> ErrorLog::lines() const {
  std::vector<std::string> out = lines_;
  if (count_ > lines_.size())
    out.push_back(file_ + ": ... and " + std::to_string(count_ - lines_.size()) +
                  " more errors (the first " + std::to_string(lines_.size()) + " are listed)");
  return out;
}

std::string join_lines(const std::vector<std::string>& lines) {
  std::string out;
  for (const std::string& line : lines) {
    if (!out.empty()) out += '\n';
    out += line;
  }
  return out;
}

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

}  // namespace raylab::scene_json
