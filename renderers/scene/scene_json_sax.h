// The scene loader's first pass: nlohmann's SAX parser drives our own handler, which builds a DOM
// for the small parts of a file and streams the big row arrays (sphere_array, material_array,
// vertices, faces) straight into flat tables of doubles, so a million-sphere file costs no
// million JSON nodes. (nlohmann's callback parser is no use here: it rescans the parent array
// after every object, quadratic in the array's length.)
#pragma once

#include <cstddef>
#include <cstdint>
#include <functional>
#include <map>
#include <string>
#include <vector>

#include "renderers/scene/scene_json_errors.h"

namespace raylab::scene_json {

// Row tables: the compact array forms, streamed by the SAX handler.

struct TableSpec {
  const char* name;
  size_t min_width, max_width;
  const char* columns;  // for messages
};

struct RowTable {
  const TableSpec* spec = nullptr;
  bool present = false;
  std::vector<double> values;   // the accepted rows, back to back
  std::vector<uint8_t> widths;  // per row; 0 = rejected (its error is logged)
};

using RowTables = std::map<std::string, RowTable, std::less<>>;

// Parses `text` into `*root`, with the row arrays' rows in `*tables` (one entry per row form,
// `present` when the file has it) and an empty array in their place in the DOM. False when the
// text is not JSON (or nests too deep for a scene): the errors are in `log`, and there is
// nothing more to read.
bool parse_scene_json(const std::string& text, ErrorLog& log, RowTables* tables, json* root);

}  // namespace raylab::scene_json
