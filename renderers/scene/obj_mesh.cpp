#include "renderers/scene/obj_mesh.h"

#include <tiny_obj_loader.h>

#include <cctype>
#include <cerrno>
#include <cfloat>
#include <cmath>
#include <cstdio>
#include <cstdlib>
#include <cstring>
#include <sstream>

#include "renderers/gcc_restrict_false_positive.h"

namespace raylab {
namespace {

// A vertex coordinate as written, when it is not a finite number that fits a float: tinyobj
// reads "nan" (and anything else it cannot parse) as 0 without a word, and an overflow such as
// "1e39" as infinity.
struct BadCoordinate {
  int line = 0;
  size_t vertex = 0;  // 0-based
  std::string message;
};

// Where the "v" and "f" statements are, found the way tinyobjloader tokenises lines, because
// tinyobjloader itself keeps no line numbers for faces.
struct StatementLines {
  std::vector<int> vertex_lines;
  std::vector<BadCoordinate> bad_coordinates;
  std::vector<int> face_lines;        // faces with three or more vertices, as tinyobj keeps
  std::vector<int> short_face_lines;  // faces with fewer: tinyobj drops them silently
};

// A decimal number as tinyobj reads one: [+-] digits [. digits] [(e|E) [+-] digits], with at
// least one digit before the exponent. Anything else ("nan", "inf", "0x1p3", "1,5") it does not
// parse.
bool is_decimal_number(const std::string& token) {
  size_t i = 0, n = token.size();
  if (i < n && (token[i] == '+' || token[i] == '-')) ++i;
  size_t digits = 0;
  while (i < n && std::isdigit(static_cast<unsigned char>(token[i]))) ++i, ++digits;
  if (i < n && token[i] == '.') {
    ++i;
    while (i < n && std::isdigit(static_cast<unsigned char>(token[i]))) ++i, ++digits;
  }
  if (digits == 0) return false;
  if (i < n && (token[i] == 'e' || token[i] == 'E')) {
    ++i;
    if (i < n && (token[i] == '+' || token[i] == '-')) ++i;
    size_t exponent = 0;
    while (i < n && std::isdigit(static_cast<unsigned char>(token[i]))) ++i, ++exponent;
    if (exponent == 0) return false;
  }
  return i == n;
}

// The problem with a "v" statement's x, y, z tokens, or "" when they are three finite numbers
// that fit a float (as the JSON loader requires of every number).
std::string check_coordinates(const std::vector<std::string>& tokens) {
  if (tokens.size() < 3)
    return "has " + std::to_string(tokens.size()) + " coordinate" +
           (tokens.size() == 1 ? "" : "s") + ", expected x y z";
  for (size_t k = 0; k < 3; ++k) {
    RAYLAB_IGNORE_GCC_RESTRICT_BEGIN  // "x" + std::string: GCC 12's false -Wrestrict
    const std::string shown = "'" + tokens[k].substr(0, 40) + "'";
    RAYLAB_IGNORE_GCC_RESTRICT_END
    const char* axis = k == 0 ? "x" : (k == 1 ? "y" : "z");
    if (!is_decimal_number(tokens[k])) {
      const double v = std::strtod(tokens[k].c_str(), nullptr);
      const bool special = std::isnan(v) || std::isinf(v);
      return std::string(axis) + " = " + shown +
             (special ? " is not a finite number (coordinates must be finite)"
                      : " is not a number");
    }
    const double v = std::strtod(tokens[k].c_str(), nullptr);
    if (!std::isfinite(v) || std::fabs(v) > double(FLT_MAX))
      return std::string(axis) + " = " + shown + " is too large for a 32-bit float";
  }
  return "";
}

StatementLines find_statement_lines(const std::string& text) {
  StatementLines out;
  int line = 1;
  size_t i = 0;
  const size_t n = text.size();
  while (i < n) {
    size_t end = i;
    while (end < n && text[end] != '\n' && text[end] != '\r') ++end;
    // One line is [i, end); tinyobj stops a line at an embedded NUL as well.
    size_t p = i;
    while (p < end && (text[p] == ' ' || text[p] == '\t')) ++p;
    auto is_space = [&](size_t k) { return k < end && (text[k] == ' ' || text[k] == '\t'); };
    if (p < end && text[p] == 'v' && is_space(p + 1)) {
      std::vector<std::string> tokens;
      size_t k = p + 1;
      while (k < end && text[k] != '\0' && tokens.size() < 3) {
        while (k < end && (text[k] == ' ' || text[k] == '\t')) ++k;
        if (k >= end || text[k] == '\0') break;
        const size_t start = k;
        while (k < end && text[k] != ' ' && text[k] != '\t' && text[k] != '\0') ++k;
        tokens.push_back(text.substr(start, k - start));
      }
      const std::string problem = check_coordinates(tokens);
      if (!problem.empty()) out.bad_coordinates.push_back({line, out.vertex_lines.size(), problem});
      out.vertex_lines.push_back(line);
    }
    if (p < end && text[p] == 'f' && is_space(p + 1)) {
      int tokens = 0;
      size_t k = p + 1;
      while (k < end && text[k] != '\0') {
        while (k < end && (text[k] == ' ' || text[k] == '\t')) ++k;
        if (k >= end || text[k] == '\0') break;
        ++tokens;
        while (k < end && text[k] != ' ' && text[k] != '\t' && text[k] != '\0') ++k;
      }
      (tokens >= 3 ? out.face_lines : out.short_face_lines).push_back(line);
    }
    // "\r\n" is one line break; a lone "\r" or "\n" is one too.
    if (end < n && text[end] == '\r' && end + 1 < n && text[end + 1] == '\n') ++end;
    i = end + 1;
    ++line;
  }
  return out;
}

std::string first_lines(const std::string& s, size_t max_lines) {
  std::string out;
  size_t lines = 0, start = 0;
  while (start < s.size() && lines < max_lines) {
    size_t end = s.find('\n', start);
    if (end == std::string::npos) end = s.size();
    std::string line = s.substr(start, end - start);
    if (!line.empty()) {
      if (!out.empty()) out += "; ";
      out += line;
      ++lines;
    }
    start = end + 1;
  }
  return out;
}

}  // namespace

ObjMesh parse_obj_mesh(const std::string& text, const std::string& shown_path) {
  ObjMesh mesh;
  auto error = [&](int line, const std::string& message) {
    RAYLAB_IGNORE_GCC_RESTRICT_BEGIN  // "x" + std::string: GCC 12's false -Wrestrict
    mesh.errors.push_back(shown_path + (line > 0 ? ":" + std::to_string(line) : "") + ": " +
                          message);
    RAYLAB_IGNORE_GCC_RESTRICT_END
  };
  const StatementLines lines = find_statement_lines(text);

  tinyobj::attrib_t attrib;
  std::vector<tinyobj::shape_t> shapes;
  std::vector<tinyobj::material_t> materials;
  std::string warn, err;
  bool ok = false;
  try {
    std::istringstream stream(text);
    // No material reader: "mtllib" is ignored (the scene file gives the material), and no
    // triangulation: tinyobj's reads vertex positions through unchecked indices.
    ok = tinyobj::LoadObj(&attrib, &shapes, &materials, &warn, &err, &stream, nullptr,
                          /*triangulate=*/false, /*default_vcols_fallback=*/false);
  } catch (const std::exception& e) {
    err = e.what();
  } catch (...) {
    err = "unknown failure in the OBJ parser";
  }
  if (!ok) {
    error(0, "cannot parse OBJ: " +
                 (err.empty() ? std::string("unknown error") : first_lines(err, 3)));
    return mesh;
  }

  const size_t vertex_count = attrib.vertices.size() / 3;
  const bool vertex_lines_known = lines.vertex_lines.size() == vertex_count;
  for (const BadCoordinate& bad : lines.bad_coordinates)
    error(bad.line, "vertex " + std::to_string(bad.vertex + 1) + ": " + bad.message);
  mesh.positions.reserve(vertex_count);
  for (size_t v = 0; v < vertex_count; ++v) {
    Vec3d p{attrib.vertices[3 * v], attrib.vertices[3 * v + 1], attrib.vertices[3 * v + 2]};
    if (!lines.bad_coordinates.empty()) {
      mesh.positions.push_back(p);
      continue;  // reported above, with the text as written
    }
    if (!std::isfinite(p.x) || !std::isfinite(p.y) || !std::isfinite(p.z))
      error(vertex_lines_known ? lines.vertex_lines[v] : 0,
            "vertex " + std::to_string(v + 1) + " has a NaN or infinite coordinate");
    mesh.positions.push_back(p);
  }
  for (int line : lines.short_face_lines) error(line, "face has fewer than 3 vertices");

  size_t face_total = 0;
  for (const auto& shape : shapes) face_total += shape.mesh.num_face_vertices.size();
  const bool face_lines_known = lines.face_lines.size() == face_total;
  size_t face_number = 0;
  for (const auto& shape : shapes) {
    size_t offset = 0;
    for (size_t f = 0; f < shape.mesh.num_face_vertices.size(); ++f, ++face_number) {
      const size_t corners = shape.mesh.num_face_vertices[f];
      const int line = face_lines_known ? int(lines.face_lines[face_number]) : 0;
      const std::string face_name =
          face_lines_known ? "face" : "face " + std::to_string(face_number + 1);
      if (offset + corners > shape.mesh.indices.size()) {
        error(line, face_name + " is truncated");
        break;
      }
      std::vector<uint32_t> corner_index(corners);
      bool in_range = true;
      for (size_t c = 0; c < corners; ++c) {
        int index = shape.mesh.indices[offset + c].vertex_index;  // 0-based, relative resolved
        if (index < 0 || size_t(index) >= vertex_count) {
          error(
              line,
              face_name + " vertex index " +
                  (index < 0 ? std::string("before the first vertex") : std::to_string(index + 1)) +
                  " is out of range (the file has " + std::to_string(vertex_count) + " vertices)");
          in_range = false;
          break;
        }
        corner_index[c] = uint32_t(index);
      }
      offset += corners;
      if (!in_range || corners < 3) continue;
      for (size_t c = 1; c + 1 < corners; ++c) {
        mesh.triangles.push_back({corner_index[0], corner_index[c], corner_index[c + 1]});
        mesh.triangle_line.push_back(line);
      }
    }
  }
  if (mesh.triangles.empty() && mesh.errors.empty()) error(0, "has no faces");
  return mesh;
}

ObjMesh read_obj_mesh(const std::string& file_path, const std::string& shown_path) {
  std::FILE* file = std::fopen(file_path.c_str(), "rb");
  if (!file) {
    ObjMesh mesh;
    mesh.errors.push_back(shown_path + ": cannot open OBJ file " + file_path + ": " +
                          std::strerror(errno));
    return mesh;
  }
  std::string text;
  char buffer[1 << 16];
  size_t got;
  while ((got = std::fread(buffer, 1, sizeof buffer, file)) > 0) text.append(buffer, got);
  const bool failed = std::ferror(file);
  std::fclose(file);
  if (failed) {
    ObjMesh mesh;
    mesh.errors.push_back(shown_path + ": cannot read OBJ file " + file_path);
    return mesh;
  }
  return parse_obj_mesh(text, shown_path);
}

}  // namespace raylab
