#include "experiments/spec.h"

#include <algorithm>
#include <cctype>
#include <cmath>
#include <filesystem>
#include <fstream>
#include <set>
#include <sstream>

#include "experiments/environment.h"
#include "experiments/sha256.h"
#include "profiling/metric_catalog.h"
#include "profiling/metrics_collector.h"
#include "renderers/registry.h"

namespace raylab {
namespace {

using nlohmann::json;

// Carries the origin (file name) so every error names the file and the field.
class Parser {
 public:
  explicit Parser(std::string origin) : origin_(std::move(origin)) {}

  [[noreturn]] void fail(const std::string& field, const std::string& message) const {
    throw SpecError(origin_ + ": " + field + ": " + message);
  }

  void check_keys(const json& object, const std::string& field,
                  const std::set<std::string>& allowed) const {
    for (const auto& [key, value] : object.items()) {
      if (allowed.count(key)) continue;
      std::string list;
      for (const auto& a : allowed) list += (list.empty() ? "" : ", ") + a;
      fail(join(field, key), "unknown field (expected one of: " + list + ")");
    }
  }

  static std::string join(const std::string& field, const std::string& key) {
    return field.empty() ? key : field + "." + key;
  }
  static std::string index(const std::string& field, size_t i) {
    return field + "[" + std::to_string(i) + "]";
  }

  std::string string(const json& j, const std::string& field) const {
    if (!j.is_string()) fail(field, "expected a string, got " + std::string(j.type_name()));
    return j.get<std::string>();
  }
  bool boolean(const json& j, const std::string& field) const {
    if (!j.is_boolean()) fail(field, "expected true or false, got " + std::string(j.type_name()));
    return j.get<bool>();
  }
  double number(const json& j, const std::string& field) const {
    if (!j.is_number()) fail(field, "expected a number, got " + std::string(j.type_name()));
    double v = j.get<double>();
    if (!std::isfinite(v)) fail(field, "expected a finite number");
    return v;
  }
  // Integers may be written as 1e6: JSON has one number type.
  int64_t integer(const json& j, const std::string& field, int64_t min, int64_t max) const {
    if (j.is_number_unsigned() || j.is_number_integer()) {
      if (j.is_number_unsigned() && j.get<uint64_t>() > uint64_t(INT64_MAX))
        fail(field, "too large");
      int64_t v = j.get<int64_t>();
      if (v < min || v > max) fail(field, range_message(v, min, max));
      return v;
    }
    double v = number(j, field);
    if (v != std::floor(v)) fail(field, "expected a whole number, got " + j.dump());
    if (v < double(min) || v > double(max)) fail(field, range_message(int64_t(v), min, max));
    return int64_t(v);
  }

  // A list of whole numbers: one value, [values], {"from","to","step"} (linear, inclusive) or
  // {"from","to","per_decade"} (log-spaced, rounded, inclusive).
  std::vector<int64_t> integer_list(const json& j, const std::string& field, int64_t min,
                                    int64_t max) const {
    std::vector<int64_t> out;
    if (j.is_array()) {
      if (j.empty()) fail(field, "empty list");
      for (size_t i = 0; i < j.size(); ++i) out.push_back(integer(j[i], index(field, i), min, max));
    } else if (j.is_object()) {
      check_keys(j, field, {"from", "to", "step", "per_decade"});
      if (!j.contains("from")) fail(join(field, "from"), "missing");
      if (!j.contains("to")) fail(join(field, "to"), "missing");
      int64_t from = integer(j["from"], join(field, "from"), min, max);
      int64_t to = integer(j["to"], join(field, "to"), min, max);
      if (to < from) fail(join(field, "to"), "smaller than from");
      if (j.contains("step") == j.contains("per_decade"))
        fail(field, "give exactly one of step (linear) or per_decade (log-spaced)");
      if (j.contains("step")) {
        int64_t step = integer(j["step"], join(field, "step"), 1, INT64_MAX);
        for (int64_t v = from; v <= to; v += step) out.push_back(v);
      } else {
        int64_t per_decade = integer(j["per_decade"], join(field, "per_decade"), 1, 100);
        if (from < 1) fail(join(field, "from"), "log spacing needs from >= 1");
        double lo = std::log10(double(from)), hi = std::log10(double(to));
        for (int k = 0;; ++k) {
          double e = lo + double(k) / double(per_decade);
          if (e > hi + 1e-9) break;
          int64_t v = int64_t(std::llround(std::pow(10.0, e)));
          if (out.empty() || out.back() != v) out.push_back(v);
        }
        if (out.back() != to) out.push_back(to);
      }
    } else {
      out.push_back(integer(j, field, min, max));
    }
    std::set<int64_t> seen;
    for (int64_t v : out)
      if (!seen.insert(v).second) fail(field, "value " + std::to_string(v) + " appears twice");
    return out;
  }

  std::vector<std::string> string_list(const json& j, const std::string& field) const {
    std::vector<std::string> out;
    if (j.is_array()) {
      if (j.empty()) fail(field, "empty list");
      for (size_t i = 0; i < j.size(); ++i) out.push_back(string(j[i], index(field, i)));
    } else {
      out.push_back(string(j, field));
    }
    std::set<std::string> seen;
    for (const auto& v : out) {
      if (v.empty()) fail(field, "empty name");
      if (!seen.insert(v).second) fail(field, "'" + v + "' appears twice");
    }
    return out;
  }

  const std::string& origin() const { return origin_; }

 private:
  static std::string range_message(int64_t v, int64_t min, int64_t max) {
    return std::to_string(v) + " is out of range [" + std::to_string(min) + ", " +
           std::to_string(max) + "]";
  }
  std::string origin_;
};

bool valid_name(const std::string& name) {
  if (name.empty()) return false;
  for (char c : name)
    if (!(std::isalnum(static_cast<unsigned char>(c)) || c == '-' || c == '_' || c == '.'))
      return false;
  return true;
}

constexpr int64_t kMaxSpheres = 100'000'000;
constexpr int64_t kMaxPixels = 16384;

std::vector<uint32_t> to_u32(const std::vector<int64_t>& v) {
  return std::vector<uint32_t>(v.begin(), v.end());
}

SceneSpec parse_scene(const Parser& p, const json& j, const std::string& field) {
  if (!j.is_object()) p.fail(field, "expected an object with \"file\" or \"generator\"");
  p.check_keys(j, field, {"name", "file", "generator", "spheres", "seed"});
  SceneSpec s;
  if (j.contains("file") == j.contains("generator"))
    p.fail(field, "give exactly one of \"file\" (a scene file) or \"generator\"");
  if (j.contains("file")) {
    s.file = p.string(j["file"], Parser::join(field, "file"));
    if (s.file.empty()) p.fail(Parser::join(field, "file"), "empty path");
    if (j.contains("spheres"))
      p.fail(Parser::join(field, "spheres"), "only a generated scene has a sphere count");
    if (j.contains("seed"))
      p.fail(Parser::join(field, "seed"), "only a generated scene has a seed");
    s.name = std::filesystem::path(s.file).stem().string();
  } else {
    s.generator = p.string(j["generator"], Parser::join(field, "generator"));
    if (s.generator != "paper-random")
      p.fail(Parser::join(field, "generator"),
             "unknown generator '" + s.generator + "' (known: paper-random)");
    if (j.contains("spheres"))
      s.spheres =
          to_u32(p.integer_list(j["spheres"], Parser::join(field, "spheres"), 0, kMaxSpheres));
    if (j.contains("seed"))
      s.scene_seed = uint64_t(p.integer(j["seed"], Parser::join(field, "seed"), 0, INT64_MAX));
    s.name = s.generator;
  }
  if (j.contains("name")) s.name = p.string(j["name"], Parser::join(field, "name"));
  if (!valid_name(s.name))
    p.fail(Parser::join(field, "name"),
           "'" + s.name + "' is not a valid name (letters, digits, '-', '_', '.')");
  return s;
}

Resolution parse_resolution(const Parser& p, const json& j, const std::string& field) {
  Resolution r;
  if (j.is_string()) {
    std::string text = j.get<std::string>();
    unsigned w = 0, h = 0;
    char x = 0, extra = 0;
    std::istringstream in(text);
    if (!(in >> w >> x >> h) || (x != 'x' && x != 'X') || (in >> extra))
      p.fail(field, "expected \"WIDTHxHEIGHT\" such as \"1280x720\", got \"" + text + "\"");
    r = {w, h};
  } else if (j.is_object()) {
    p.check_keys(j, field, {"width", "height"});
    if (!j.contains("width") || !j.contains("height")) p.fail(field, "needs width and height");
    r.width = uint32_t(p.integer(j["width"], Parser::join(field, "width"), 1, kMaxPixels));
    r.height = uint32_t(p.integer(j["height"], Parser::join(field, "height"), 1, kMaxPixels));
  } else {
    p.fail(field, "expected \"WIDTHxHEIGHT\" or {\"width\", \"height\"}");
  }
  if (r.width < 1 || r.height < 1 || r.width > kMaxPixels || r.height > kMaxPixels)
    p.fail(field, "width and height must be in [1, " + std::to_string(kMaxPixels) + "]");
  return r;
}

void parse_axes(const Parser& p, const json& j, ExperimentSpec& spec) {
  const std::string field = "axes";
  if (!j.is_object()) p.fail(field, "expected an object of axis -> values");
  p.check_keys(j, field, {"variant", "spheres", "resolution", "spp", "depth", "seed", "threads"});
  SweepAxes& a = spec.axes;
  if (!j.contains("variant")) p.fail("axes.variant", "missing: which variants to run");
  a.variants = p.string_list(j["variant"], "axes.variant");
  if (j.contains("spheres"))
    a.spheres = to_u32(p.integer_list(j["spheres"], "axes.spheres", 0, kMaxSpheres));
  if (j.contains("resolution")) {
    const json& r = j["resolution"];
    if (r.is_array()) {
      if (r.empty()) p.fail("axes.resolution", "empty list");
      for (size_t i = 0; i < r.size(); ++i)
        a.resolutions.push_back(parse_resolution(p, r[i], Parser::index("axes.resolution", i)));
    } else {
      a.resolutions.push_back(parse_resolution(p, r, "axes.resolution"));
    }
    std::set<std::pair<uint32_t, uint32_t>> seen;
    for (const Resolution& res : a.resolutions)
      if (!seen.insert({res.width, res.height}).second)
        p.fail("axes.resolution",
               std::to_string(res.width) + "x" + std::to_string(res.height) + " appears twice");
  } else {
    a.resolutions = {{1280, 720}};  // the paper's
  }
  a.spp = j.contains("spp") ? to_u32(p.integer_list(j["spp"], "axes.spp", 1, 1 << 20))
                            : std::vector<uint32_t>{1};
  a.depth = j.contains("depth") ? to_u32(p.integer_list(j["depth"], "axes.depth", 1, 64))
                                : std::vector<uint32_t>{5};
  if (j.contains("seed")) {
    for (int64_t s : p.integer_list(j["seed"], "axes.seed", 0, INT64_MAX))
      a.seeds.push_back(uint64_t(s));
  } else {
    a.seeds = {1};
  }
  if (j.contains("threads"))
    for (int64_t t : p.integer_list(j["threads"], "axes.threads", 0, 4096))
      a.threads.push_back(int(t));
}

void parse_filters(const Parser& p, const json& j, const std::string& field,
                   std::vector<json>& out) {
  json list = j.is_array() ? j : json::array({j});
  const auto& names = point_param_names();
  std::set<std::string> allowed(names.begin(), names.end());
  for (size_t i = 0; i < list.size(); ++i) {
    std::string f = j.is_array() ? Parser::index(field, i) : field;
    const json& filter = list[i];
    if (!filter.is_object() || filter.empty())
      p.fail(f, "expected an object of parameter -> value, [values] or {\"min\", \"max\"}");
    p.check_keys(filter, f, allowed);
    for (const auto& [key, value] : filter.items()) {
      std::string kf = Parser::join(f, key);
      auto check_scalar = [&](const json& v, const std::string& vf) {
        if (!v.is_string() && !v.is_number())
          p.fail(vf, "expected a string or a number, got " + std::string(v.type_name()));
      };
      if (value.is_array()) {
        if (value.empty()) p.fail(kf, "empty list");
        for (size_t k = 0; k < value.size(); ++k) check_scalar(value[k], Parser::index(kf, k));
      } else if (value.is_object()) {
        p.check_keys(value, kf, {"min", "max"});
        if (value.empty()) p.fail(kf, "give min, max or both");
        for (const auto& [bound, b] : value.items()) p.number(b, Parser::join(kf, bound));
      } else {
        check_scalar(value, kf);
      }
    }
    out.push_back(filter);
  }
}

void parse_repetitions(const Parser& p, const json& j, StoppingRule& rule) {
  const std::string field = "repetitions";
  if (j.is_number()) {
    // A fixed count: one warm-up, then exactly N runs.
    int n = int(p.integer(j, field, 1, 1'000'000));
    rule = StoppingRule{1, n, n, 0, 1e300, 1e300};
    return;
  }
  if (!j.is_object()) p.fail(field, "expected an object (or a fixed run count)");
  p.check_keys(j, field,
               {"warmup_runs", "min_runs", "max_runs", "min_time_s", "target_rel_noise",
                "max_time_s", "interleave"});
  auto get_int = [&](const char* key, int& target, int64_t min) {
    if (j.contains(key)) target = int(p.integer(j[key], Parser::join(field, key), min, 1'000'000));
  };
  auto get_num = [&](const char* key, double& target) {
    if (!j.contains(key)) return;
    target = p.number(j[key], Parser::join(field, key));
    if (target < 0) p.fail(Parser::join(field, key), "must not be negative");
  };
  get_int("warmup_runs", rule.warmup_runs, 0);
  get_int("min_runs", rule.min_runs, 1);
  get_int("max_runs", rule.max_runs, 1);
  get_num("min_time_s", rule.min_time_s);
  get_num("target_rel_noise", rule.target_rel_noise);
  get_num("max_time_s", rule.max_time_s);
  if (j.contains("interleave")) {
    if (!j["interleave"].is_boolean())
      p.fail(Parser::join(field, "interleave"), "expected true or false");
    rule.interleave = j["interleave"].get<bool>();
  }
  if (rule.max_runs < rule.min_runs)
    p.fail("repetitions.max_runs", "smaller than min_runs (" + std::to_string(rule.min_runs) + ")");
  if (rule.max_time_s <= 0) p.fail("repetitions.max_time_s", "must be positive");
}

void parse_metrics(const Parser& p, const json& j, ExperimentSpec& spec) {
  if (j.is_array()) {
    std::string joined;
    for (size_t i = 0; i < j.size(); ++i)
      joined += (i ? "," : "") + p.string(j[i], Parser::index("metrics", i));
    spec.metrics_spec = joined;
  } else {
    spec.metrics_spec = p.string(j, "metrics");
  }
  if (spec.metrics_spec.empty() || spec.metrics_spec == "none") {
    spec.metrics_spec = "none";
    return;
  }
  // "source" is no metric of the range profiler: it asks for a source-level profile per point.
  std::string rest;
  for (size_t start = 0; start <= spec.metrics_spec.size();) {
    size_t comma = spec.metrics_spec.find(',', start);
    if (comma == std::string::npos) comma = spec.metrics_spec.size();
    std::string entry = spec.metrics_spec.substr(start, comma - start);
    entry.erase(0, entry.find_first_not_of(" \t"));
    entry.erase(entry.find_last_not_of(" \t") + 1);
    if (entry == "source")
      spec.source_profile = true;
    else if (!entry.empty())
      rest += (rest.empty() ? "" : ",") + entry;
    start = comma + 1;
  }
  if (rest.empty()) return;
  try {
    spec.metrics = expand_metric_list(rest);
  } catch (const std::invalid_argument& e) {
    p.fail("metrics", e.what());
  }
}

void parse_references(const Parser& p, const json& j, ReferenceSpec& r) {
  const std::string field = "references";
  if (j.is_boolean()) {
    r.same_seed = r.converged = j.get<bool>();
    return;
  }
  if (!j.is_object()) p.fail(field, "expected an object (or true/false)");
  p.check_keys(j, field, {"same_seed", "converged", "variant"});
  if (j.contains("same_seed")) r.same_seed = p.boolean(j["same_seed"], "references.same_seed");
  if (j.contains("variant")) {
    r.variant = p.string(j["variant"], "references.variant");
    if (r.variant.empty()) p.fail("references.variant", "empty name");
  }
  if (j.contains("converged")) {
    const json& c = j["converged"];
    if (c.is_boolean()) {
      r.converged = c.get<bool>();
    } else if (c.is_object()) {
      p.check_keys(c, "references.converged", {"spp", "seed", "variant"});
      if (c.contains("variant"))
        r.converged_variant = p.string(c["variant"], "references.converged.variant");
      r.converged = true;
      if (c.contains("spp"))
        r.converged_spp = uint32_t(p.integer(c["spp"], "references.converged.spp", 1, 1 << 20));
      if (c.contains("seed"))
        r.converged_seed =
            uint64_t(p.integer(c["seed"], "references.converged.seed", 0, INT64_MAX));
    } else {
      p.fail("references.converged", "expected true, false or {\"spp\", \"seed\", \"variant\"}");
    }
  }
}

void parse_images(const Parser& p, const json& j, ImageSpec& images) {
  if (j.is_boolean()) {
    images.keep = j.get<bool>();
    return;
  }
  if (!j.is_object()) p.fail("images", "expected an object (or true/false)");
  p.check_keys(j, "images", {"keep", "format"});
  if (j.contains("keep")) images.keep = p.boolean(j["keep"], "images.keep");
  if (j.contains("format")) {
    images.format = p.string(j["format"], "images.format");
    if (images.format != "pfm" && images.format != "png" && images.format != "ppm")
      p.fail("images.format", "'" + images.format + "' is not one of pfm, png, ppm");
  }
}

}  // namespace

const std::vector<std::string>& point_param_names() {
  static const std::vector<std::string> names = {"scene", "spheres", "variant", "width",  "height",
                                                 "spp",   "depth",   "seed",    "threads"};
  return names;
}

ExperimentSpec parse_spec(const std::string& text, const std::string& origin) {
  Parser p(origin);
  json doc;
  try {
    doc = json::parse(text, nullptr, true, /*ignore_comments=*/true);
  } catch (const json::exception& e) {  // parse_error, and out_of_range for a number like 1e999
    throw SpecError(origin + ": not valid JSON: " + e.what());
  }
  if (!doc.is_object()) p.fail("(top level)", "expected an object");
  p.check_keys(doc, "",
               {"name", "description", "notes", "scenes", "axes", "exclude", "only", "repetitions",
                "metrics", "metrics_cache_control", "references", "images", "baseline"});
  ExperimentSpec spec;
  spec.document = doc;
  spec.sha256 = sha256_hex(text);
  if (!doc.contains("name")) p.fail("name", "missing");
  spec.name = p.string(doc["name"], "name");
  if (!valid_name(spec.name))
    p.fail("name", "'" + spec.name + "' is not a valid name (letters, digits, '-', '_', '.')");
  if (doc.contains("description")) spec.description = p.string(doc["description"], "description");

  if (!doc.contains("scenes")) p.fail("scenes", "missing: which scenes to render");
  const json& scenes = doc["scenes"];
  if (scenes.is_array()) {
    if (scenes.empty()) p.fail("scenes", "empty list");
    for (size_t i = 0; i < scenes.size(); ++i)
      spec.scenes.push_back(parse_scene(p, scenes[i], Parser::index("scenes", i)));
  } else {
    spec.scenes.push_back(parse_scene(p, scenes, "scenes"));
  }
  std::set<std::string> scene_names;
  for (size_t i = 0; i < spec.scenes.size(); ++i)
    if (!scene_names.insert(spec.scenes[i].name).second)
      p.fail((scenes.is_array() ? Parser::index("scenes", i) : std::string("scenes")) + ".name",
             "'" + spec.scenes[i].name + "' names two scenes; give each a distinct \"name\"");

  if (!doc.contains("axes")) p.fail("axes", "missing: at least axes.variant");
  parse_axes(p, doc["axes"], spec);
  for (size_t i = 0; i < spec.scenes.size(); ++i)
    if (spec.scenes[i].generated() && spec.scenes[i].spheres.empty() && spec.axes.spheres.empty())
      p.fail((scenes.is_array() ? Parser::index("scenes", i) : std::string("scenes")) + ".spheres",
             "a generated scene needs a sphere count: give scenes[].spheres or axes.spheres");

  if (doc.contains("baseline")) {
    // Read by the reports only (speed-ups are against it); checked here so a typo fails early.
    spec.baseline = p.string(doc["baseline"], "baseline");
    const auto& vs = spec.axes.variants;
    if (std::find(vs.begin(), vs.end(), spec.baseline) == vs.end())
      p.fail("baseline", "'" + spec.baseline + "' is not one of axes.variant");
  }
  if (doc.contains("exclude")) parse_filters(p, doc["exclude"], "exclude", spec.exclude);
  if (doc.contains("only")) parse_filters(p, doc["only"], "only", spec.only);
  if (doc.contains("repetitions")) parse_repetitions(p, doc["repetitions"], spec.repetitions);
  if (doc.contains("metrics")) parse_metrics(p, doc["metrics"], spec);
  if (doc.contains("metrics_cache_control")) {
    spec.metrics_cache_control = p.string(doc["metrics_cache_control"], "metrics_cache_control");
    try {
      parse_cache_control(spec.metrics_cache_control);
    } catch (const std::invalid_argument& e) {
      p.fail("metrics_cache_control", e.what());
    }
  }
  if (doc.contains("references")) parse_references(p, doc["references"], spec.references);
  if (doc.contains("images")) parse_images(p, doc["images"], spec.images);
  return spec;
}

void check_variant_names(const ExperimentSpec& spec) {
  Parser p(spec.path.empty() ? "spec" : spec.path);
  auto check = [&](const std::string& name, const std::string& field) {
    if (find_known_variant(name)) return;
    std::string message = "unknown variant '" + name + "'";
    std::vector<std::string> near = similar_variant_names(name);
    if (!near.empty()) {
      std::string list;
      for (const std::string& n : near) list += (list.empty() ? "" : " or ") + n;
      message += " (did you mean " + list + "?)";
    }
    std::string known;
    for (const KnownVariant& v : known_variants())
      known += (known.empty() ? "" : ", ") + std::string(v.name);
    p.fail(field, message + "; known variants: " + known);
  };
  const json& written = spec.document.value(json::json_pointer("/axes/variant"), json());
  for (size_t i = 0; i < spec.axes.variants.size(); ++i)
    check(spec.axes.variants[i],
          written.is_array() ? Parser::index("axes.variant", i) : std::string("axes.variant"));
  check(spec.references.variant, "references.variant");
  if (!spec.references.converged_variant.empty())
    check(spec.references.converged_variant, "references.converged.variant");
}

ExperimentSpec load_spec_file(const std::string& path) {
  std::ifstream in(path, std::ios::binary);
  if (!in) throw SpecError(path + ": cannot read the spec file");
  std::stringstream text;
  text << in.rdbuf();
  ExperimentSpec spec = parse_spec(text.str(), path);
  spec.path = path;
  return spec;
}

std::string resolve_scene_path(const std::string& file, const std::string& spec_path) {
  namespace fs = std::filesystem;
  fs::path given(file);
  if (given.is_absolute() || fs::exists(given)) return file;
  if (!spec_path.empty()) {
    fs::path beside = fs::path(spec_path).parent_path() / given;
    if (fs::exists(beside)) return beside.string();
  }
  fs::path in_source = fs::path(source_dir()) / given;
  if (fs::exists(in_source)) return in_source.string();
  return file;  // let the loader say it is missing
}

}  // namespace raylab
