#include "profiling/source_profile.h"

#include <algorithm>
#include <cmath>
#include <cstdio>
#include <filesystem>
#include <fstream>
#include <set>
#include <stdexcept>
#include <tuple>

#include "profiling/activity_trace.h"
#include "renderers/scene/scene.h"

namespace raylab {
namespace {

constexpr const char* kInst = "smsp__sass_inst_executed";
constexpr const char* kThreadInst = "smsp__sass_thread_inst_executed";
constexpr const char* kPredOn = "smsp__sass_thread_inst_executed_pred_on";
constexpr const char* kDivergent = "smsp__sass_branch_targets_threads_divergent";
constexpr const char* kUniform = "smsp__sass_branch_targets_threads_uniform";
constexpr const char* kGlobalRequests = "smsp__sass_inst_executed_op_global";
constexpr const char* kSectors = "smsp__sass_sectors_mem_global";
constexpr const char* kSectorsIdeal = "smsp__sass_sectors_mem_global_ideal";
constexpr const char* kShared = "smsp__sass_l1tex_pipe_lsu_wavefronts_mem_shared";
constexpr const char* kSharedIdeal = "smsp__sass_l1tex_pipe_lsu_wavefronts_mem_shared_ideal";

std::optional<uint64_t> counter(const std::map<std::string, uint64_t>& c, const char* name) {
  auto it = c.find(name);
  if (it == c.end()) return std::nullopt;
  return it->second;
}

std::optional<double> ratio(std::optional<uint64_t> num, std::optional<uint64_t> den) {
  if (!num || !den || *den == 0) return std::nullopt;
  return double(*num) / double(*den);
}

template <class Map>
void add_into(Map& into, const Map& from) {
  for (const auto& [k, v] : from) into[k] += v;
}

nlohmann::json optional_json(const std::optional<double>& v) {
  return v ? nlohmann::json(*v) : nlohmann::json(nullptr);
}

nlohmann::json line_json(const LineProfile& l, const KernelSourceProfile& k) {
  const LineFigures f = line_figures(l, k);
  nlohmann::json stalls = nlohmann::json::object();
  for (const auto& [reason, n] : l.stalls)
    if (n) stalls[reason] = n;
  return {{"file", l.file},
          {"line", l.line},
          {"code", l.code ? nlohmann::json(*l.code) : nlohmann::json(nullptr)},
          {"pcs", l.pcs},
          {"pc_offsets", l.pc_offsets},
          {"pc_inst_executed", l.pc_inst},
          {"pc_thread_inst_executed", l.pc_thread_inst},
          {"counters", l.counters},
          {"derived",
           {{"inst_share", optional_json(f.inst_share)},
            {"threads_per_inst", optional_json(f.threads_per_inst)},
            {"pred_on_threads_per_inst", optional_json(f.pred_on_threads_per_inst)},
            {"divergent_branch_targets", f.divergent_branch_targets
                                             ? nlohmann::json(*f.divergent_branch_targets)
                                             : nlohmann::json(nullptr)},
            {"divergent_share", optional_json(f.divergent_share)},
            {"sectors_per_request", optional_json(f.sectors_per_request)},
            {"ideal_sectors_per_request", optional_json(f.ideal_sectors_per_request)},
            {"shared_wavefronts_per_ideal", optional_json(f.shared_wavefronts_per_ideal)}}},
          {"samples", l.samples},
          {"sample_share", optional_json(f.sample_share)},
          {"stalls", stalls}};
}

// Field access that names what is missing.
const nlohmann::json& field(const nlohmann::json& j, const char* name, const std::string& where) {
  if (!j.is_object() || !j.contains(name))
    throw std::runtime_error(where + ": missing field '" + name + "'");
  return j.at(name);
}

template <class T>
T get_field(const nlohmann::json& j, const char* name, const std::string& where) {
  try {
    return field(j, name, where).get<T>();
  } catch (const nlohmann::json::exception&) {
    throw std::runtime_error(where + ": field '" + name + "' has the wrong type");
  }
}

LineProfile line_from_json(const nlohmann::json& j, const std::string& where) {
  LineProfile l;
  l.file = get_field<std::string>(j, "file", where);
  l.line = get_field<uint32_t>(j, "line", where);
  if (j.contains("code") && j["code"].is_string()) l.code = j["code"].get<std::string>();
  l.pcs = get_field<uint32_t>(j, "pcs", where);
  if (j.contains("pc_offsets")) {  // profiles before the advisor have none
    l.pc_offsets = get_field<std::vector<uint64_t>>(j, "pc_offsets", where);
    if (j.contains("pc_inst_executed"))
      l.pc_inst = get_field<std::vector<uint64_t>>(j, "pc_inst_executed", where);
    if (j.contains("pc_thread_inst_executed"))
      l.pc_thread_inst = get_field<std::vector<uint64_t>>(j, "pc_thread_inst_executed", where);
  }
  l.counters = get_field<std::map<std::string, uint64_t>>(j, "counters", where);
  l.samples = get_field<uint64_t>(j, "samples", where);
  if (j.contains("stalls"))
    l.stalls = get_field<std::map<std::string, uint64_t>>(j, "stalls", where);
  return l;
}

std::string shorten(std::string s, size_t width) {
  const size_t first = s.find_first_not_of(" \t");
  s = first == std::string::npos ? "" : s.substr(first);
  if (s.size() > width) s = s.substr(0, width - 3) + "...";
  return s;
}

std::string pct(const std::optional<double>& v) {
  if (!v) return "-";
  char buf[32];
  std::snprintf(buf, sizeof buf, "%.1f%%", *v * 100);
  return buf;
}

}  // namespace

const std::vector<std::string>& source_sass_metrics() {
  static const std::vector<std::string> names = {
      kInst, kThreadInst, kPredOn, kDivergent, kUniform, kGlobalRequests, kSectors, kSectorsIdeal,
      kShared, kSharedIdeal,
      // What the advisor's causes read (docs/advisor.md), where the chip's SASS API has them:
      // fp64 work and conversions (threads), the local memory of spills and stacks, global and
      // shared traffic by direction (warp instructions).
      "smsp__sass_thread_inst_executed_op_dadd_pred_on",
      "smsp__sass_thread_inst_executed_op_dmul_pred_on",
      "smsp__sass_thread_inst_executed_op_dfma_pred_on",
      "smsp__sass_thread_inst_executed_op_conversion_pred_on",
      "smsp__sass_inst_executed_op_local_ld", "smsp__sass_inst_executed_op_local_st",
      "smsp__sass_inst_executed_op_global_ld", "smsp__sass_inst_executed_op_global_st",
      "smsp__sass_inst_executed_op_global_red", "smsp__sass_inst_executed_op_global_atom",
      "smsp__sass_inst_executed_op_shared_ld", "smsp__sass_inst_executed_op_shared_st",
      "smsp__sass_sectors_mem_local", "smsp__sass_sectors_mem_global_op_ld",
      "smsp__sass_sectors_mem_global_op_st"};
  return names;
}

LineFigures line_figures(const LineProfile& l, const KernelSourceProfile& k) {
  LineFigures f;
  f.inst_share = ratio(counter(l.counters, kInst), counter(k.totals, kInst));
  f.threads_per_inst = ratio(counter(l.counters, kThreadInst), counter(l.counters, kInst));
  f.pred_on_threads_per_inst = ratio(counter(l.counters, kPredOn), counter(l.counters, kInst));
  f.divergent_branch_targets = counter(l.counters, kDivergent);
  const auto div = counter(l.counters, kDivergent), uni = counter(l.counters, kUniform);
  if (div && uni) f.divergent_share = ratio(div, *div + *uni);
  f.sectors_per_request =
      ratio(counter(l.counters, kSectors), counter(l.counters, kGlobalRequests));
  f.ideal_sectors_per_request =
      ratio(counter(l.counters, kSectorsIdeal), counter(l.counters, kGlobalRequests));
  f.shared_wavefronts_per_ideal =
      ratio(counter(l.counters, kShared), counter(l.counters, kSharedIdeal));
  f.sample_share = ratio(l.samples, k.samples);
  return f;
}

std::string normalise_source_path(const std::string& dir, const std::string& file,
                                  const std::string& root) {
  namespace fs = std::filesystem;
  fs::path p(file);
  if (p.is_relative() && !dir.empty()) p = fs::path(dir) / p;
  p = p.lexically_normal();
  if (!root.empty()) {
    const fs::path r = fs::path(root).lexically_normal();
    const fs::path rel = p.lexically_relative(r);
    if (!rel.empty() && *rel.begin() != "..") return rel.generic_string();
  }
  return p.generic_string();
}

std::optional<std::string> SourceFileCache::line(const std::string& file, uint32_t line) {
  auto it = files_.find(file);
  if (it == files_.end()) {
    std::filesystem::path p(file);
    if (p.is_relative() && !root_.empty()) p = std::filesystem::path(root_) / p;
    std::ifstream in(p);
    std::optional<std::vector<std::string>> lines;
    if (in) {
      lines.emplace();
      for (std::string s; std::getline(in, s);) lines->push_back(s);
    }
    it = files_.emplace(file, std::move(lines)).first;
  }
  if (!it->second || line == 0 || line > it->second->size()) return std::nullopt;
  return (*it->second)[line - 1];
}

std::vector<KernelSourceProfile> aggregate_by_line(
    const std::vector<PcRecord>& records, const LineResolver& resolve,
    const std::string& source_root,
    const std::function<std::optional<std::string>(const std::string&, uint32_t)>& read_code) {
  struct Building {
    KernelSourceProfile k;
    std::set<uint64_t> pcs;
    // Per line: its profile and, per PC, its warp and thread instructions.
    std::map<std::pair<std::string, uint32_t>,
             std::pair<LineProfile, std::map<uint64_t, std::pair<uint64_t, uint64_t>>>>
        lines;
    std::set<uint64_t> unattributed_pcs;
  };
  // One kernel per (cubin, function): a function name alone may repeat across modules.
  std::map<std::pair<uint64_t, std::string>, Building> kernels;
  for (const PcRecord& r : records) {
    Building& b = kernels[{r.cubin_crc, r.function}];
    if (b.k.function.empty()) {
      b.k.function = r.function;
      b.k.name = short_kernel_name(r.function);
      b.k.cubin_crc = r.cubin_crc;
    }
    b.pcs.insert(r.pc_offset);
    add_into(b.k.totals, r.counters);
    b.k.samples += r.samples;
    add_into(b.k.stalls, r.stalls);
    SourceLocation loc = resolve(r);
    LineProfile* target;
    if (loc.file.empty() || loc.line == 0) {
      target = &b.k.unattributed;
      b.unattributed_pcs.insert(r.pc_offset);
    } else {
      const std::string file = normalise_source_path("", loc.file, source_root);
      auto& entry = b.lines[{file, loc.line}];
      entry.first.file = file;
      entry.first.line = loc.line;
      auto& pc = entry.second[r.pc_offset];
      pc.first += counter(r.counters, kInst).value_or(0);
      pc.second += counter(r.counters, kThreadInst).value_or(0);
      target = &entry.first;
      b.k.has_line_info = true;
    }
    add_into(target->counters, r.counters);
    target->samples += r.samples;
    add_into(target->stalls, r.stalls);
  }
  std::vector<KernelSourceProfile> out;
  for (auto& [key, b] : kernels) {
    b.k.instructions = static_cast<uint32_t>(b.pcs.size());
    b.k.unattributed.pcs = static_cast<uint32_t>(b.unattributed_pcs.size());
    // Every line reports every counter the kernel has, zeros included, so per-line sums and
    // tables need no special case for a counter a line never touched.
    for (auto& [where, entry] : b.lines) {
      entry.first.pcs = static_cast<uint32_t>(entry.second.size());
      for (const auto& [pc, inst] : entry.second) {
        entry.first.pc_offsets.push_back(pc);
        entry.first.pc_inst.push_back(inst.first);
        entry.first.pc_thread_inst.push_back(inst.second);
      }
      for (const auto& [name, total] : b.k.totals) entry.first.counters.try_emplace(name, 0);
      if (read_code) entry.first.code = read_code(entry.first.file, entry.first.line);
      b.k.lines.push_back(std::move(entry.first));
    }
    out.push_back(std::move(b.k));
  }
  std::stable_sort(out.begin(), out.end(), [](const auto& x, const auto& y) {
    const uint64_t xi = counter(x.totals, kInst).value_or(0),
                   yi = counter(y.totals, kInst).value_or(0);
    return std::tie(xi, x.samples) > std::tie(yi, y.samples);
  });
  return out;
}

nlohmann::json to_json(const KernelSourceProfile& k) {
  nlohmann::json lines = nlohmann::json::array();
  for (const LineProfile& l : k.lines) lines.push_back(line_json(l, k));
  nlohmann::json totals = k.totals;
  totals["samples"] = k.samples;
  nlohmann::json stalls = nlohmann::json::object();
  for (const auto& [reason, n] : k.stalls)
    if (n) stalls[reason] = n;
  nlohmann::json un_stalls = nlohmann::json::object();
  for (const auto& [reason, n] : k.unattributed.stalls)
    if (n) un_stalls[reason] = n;
  return {{"name", k.name},
          {"function", k.function},
          {"cubin_crc", k.cubin_crc},
          {"has_line_info", k.has_line_info},
          {"instructions", k.instructions},
          {"totals", totals},
          {"stalls", stalls},
          {"lines", lines},
          {"unattributed",
           {{"pcs", k.unattributed.pcs},
            {"counters", k.unattributed.counters},
            {"samples", k.unattributed.samples},
            {"stalls", un_stalls}}}};
}

KernelSourceProfile kernel_source_profile_from_json(const nlohmann::json& j) {
  KernelSourceProfile k;
  k.name = get_field<std::string>(j, "name", "kernel");
  const std::string where = "kernel " + k.name;
  k.function = get_field<std::string>(j, "function", where);
  k.cubin_crc = get_field<uint64_t>(j, "cubin_crc", where);
  k.has_line_info = get_field<bool>(j, "has_line_info", where);
  k.instructions = get_field<uint32_t>(j, "instructions", where);
  k.totals = get_field<std::map<std::string, uint64_t>>(j, "totals", where);
  if (auto it = k.totals.find("samples"); it != k.totals.end()) {
    k.samples = it->second;
    k.totals.erase(it);
  }
  k.stalls = get_field<std::map<std::string, uint64_t>>(j, "stalls", where);
  const nlohmann::json& lines = field(j, "lines", where);
  if (!lines.is_array()) throw std::runtime_error(where + ": field 'lines' is not an array");
  for (size_t i = 0; i < lines.size(); ++i)
    k.lines.push_back(line_from_json(lines[i], where + ", lines[" + std::to_string(i) + "]"));
  const nlohmann::json& un = field(j, "unattributed", where);
  k.unattributed.pcs = get_field<uint32_t>(un, "pcs", where + ", unattributed");
  k.unattributed.counters =
      get_field<std::map<std::string, uint64_t>>(un, "counters", where + ", unattributed");
  k.unattributed.samples = get_field<uint64_t>(un, "samples", where + ", unattributed");
  if (un.contains("stalls"))
    k.unattributed.stalls =
        get_field<std::map<std::string, uint64_t>>(un, "stalls", where + ", unattributed");
  return k;
}

void check_source_profile_doc(const nlohmann::json& doc, const std::string& what) {
  if (!doc.is_object() || doc.value("schema", "") != "raylab-source-profile")
    throw std::runtime_error(what +
                             ": not a raylab source profile (schema is not "
                             "'raylab-source-profile'; write one with raylab profile --source "
                             "--json FILE)");
  if (doc.value("schema_version", 0) != 1)
    throw std::runtime_error(what + ": source profile schema_version " +
                             doc.value("schema_version", nlohmann::json(nullptr)).dump() +
                             " is not 1");
  if (!doc.contains("kernels") || !doc["kernels"].is_array())
    throw std::runtime_error(what + ": missing field 'kernels'");
}

const nlohmann::json& pick_kernel(const nlohmann::json& profile, const std::string& name) {
  const nlohmann::json& kernels = profile.at("kernels");
  if (kernels.empty()) throw std::runtime_error("the profile has no kernels");
  if (name.empty()) return kernels.front();  // heaviest first
  std::string known;
  const nlohmann::json* prefix_match = nullptr;
  int prefix_matches = 0;
  for (const nlohmann::json& k : kernels) {
    const std::string n = k.value("name", "");
    if (n == name) return k;
    if (n.starts_with(name)) {
      if (!prefix_match) prefix_match = &k;
      ++prefix_matches;
    }
    known += (known.empty() ? "" : ", ") + n;
  }
  // A prefix picks the heaviest of the kernels it matches (they come heaviest first).
  if (prefix_match) return *prefix_match;
  throw std::runtime_error("no kernel named '" + name + "' in the profile (kernels: " + known +
                           ")");
}

nlohmann::json diff_source_kernels(const KernelSourceProfile& a, const SourceDiffSide& a_side,
                                   const KernelSourceProfile& b, const SourceDiffSide& b_side) {
  struct Pair {
    const LineProfile* a = nullptr;
    const LineProfile* b = nullptr;
  };
  std::map<std::pair<std::string, uint32_t>, Pair> by_line;
  for (const LineProfile& l : a.lines) by_line[{l.file, l.line}].a = &l;
  for (const LineProfile& l : b.lines) by_line[{l.file, l.line}].b = &l;
  auto total = [](const KernelSourceProfile& k, const char* c) {
    return double(counter(k.totals, c).value_or(0));
  };
  const double inst_scale = std::max(total(a, kInst), total(b, kInst));
  const double div_scale = std::max(total(a, kDivergent), total(b, kDivergent));
  const double sample_scale = double(std::max(a.samples, b.samples));
  auto side = [](const LineProfile* l, const KernelSourceProfile& k) -> nlohmann::json {
    if (!l) return nullptr;
    const LineFigures f = line_figures(*l, k);
    return {{"inst_executed", counter(l->counters, kInst).value_or(0)},
            {"divergent_branch_targets", counter(l->counters, kDivergent).value_or(0)},
            {"samples", l->samples},
            {"inst_share", optional_json(f.inst_share)},
            {"sample_share", optional_json(f.sample_share)},
            {"threads_per_inst", optional_json(f.threads_per_inst)}};
  };
  struct Ranked {
    double score;
    nlohmann::json row;
  };
  std::vector<Ranked> rows;
  for (const auto& [where, p] : by_line) {
    auto get = [](const LineProfile* l, const char* c) {
      return l ? double(counter(l->counters, c).value_or(0)) : 0.0;
    };
    const double di = get(p.a, kInst) - get(p.b, kInst);
    const double dd = get(p.a, kDivergent) - get(p.b, kDivergent);
    const double ds = double(p.a ? p.a->samples : 0) - double(p.b ? p.b->samples : 0);
    double score = 0;
    if (inst_scale > 0) score += std::fabs(di) / inst_scale;
    if (div_scale > 0) score += std::fabs(dd) / div_scale;
    if (sample_scale > 0) score += std::fabs(ds) / sample_scale;
    auto share = [](const LineProfile* l, const KernelSourceProfile& k, bool samples) {
      if (!l) return 0.0;
      const LineFigures f = line_figures(*l, k);
      return (samples ? f.sample_share : f.inst_share).value_or(0.0);
    };
    const LineProfile* any = p.a ? p.a : p.b;
    nlohmann::json row = {
        {"file", where.first},
        {"line", where.second},
        {"code", any->code ? nlohmann::json(*any->code) : nlohmann::json(nullptr)},
        {"a", side(p.a, a)},
        {"b", side(p.b, b)},
        {"delta",
         {{"inst_executed", di},
          {"divergent_branch_targets", dd},
          {"samples", ds},
          {"inst_share_points", (share(p.a, a, false) - share(p.b, b, false)) * 100},
          {"sample_share_points", (share(p.a, a, true) - share(p.b, b, true)) * 100}}},
        {"score", score}};
    rows.push_back({score, std::move(row)});
  }
  std::stable_sort(rows.begin(), rows.end(),
                   [](const Ranked& x, const Ranked& y) { return x.score > y.score; });
  nlohmann::json lines = nlohmann::json::array();
  for (Ranked& r : rows) lines.push_back(std::move(r.row));
  auto totals = [](const KernelSourceProfile& k) {
    nlohmann::json t = k.totals;
    t["samples"] = k.samples;
    return t;
  };
  auto side_json = [](const SourceDiffSide& s) {
    return nlohmann::json{{"variant", s.variant}, {"kernel", s.kernel}, {"profile", s.profile}};
  };
  return {{"schema", "raylab-source-diff"},
          {"schema_version", 1},
          {"a", side_json(a_side)},
          {"b", side_json(b_side)},
          {"totals", {{"a", totals(a)}, {"b", totals(b)}}},
          {"lines", lines}};
}

std::string format_top_lines(const KernelSourceProfile& k, size_t top) {
  std::vector<const LineProfile*> order;
  for (const LineProfile& l : k.lines) order.push_back(&l);
  const bool by_samples = k.samples > 0;
  std::stable_sort(order.begin(), order.end(), [&](const LineProfile* x, const LineProfile* y) {
    if (by_samples) return x->samples > y->samples;
    return counter(x->counters, kInst).value_or(0) > counter(y->counters, kInst).value_or(0);
  });
  if (order.size() > top) order.resize(top);
  std::string out;
  char buf[512];
  std::snprintf(buf, sizeof buf, "  %-34s %-44s %8s %8s %7s %10s %8s  %s\n", "file:line", "code",
                "samples", "inst", "thr/ins", "divergent", "sect/req", "top stall");
  out += buf;
  for (const LineProfile* l : order) {
    const LineFigures f = line_figures(*l, k);
    std::string stall = "-";
    uint64_t best = 0;
    for (const auto& [reason, n] : l->stalls)
      if (n > best) {
        best = n;
        stall = reason;
      }
    if (best && l->samples) {
      std::snprintf(buf, sizeof buf, " (%.0f%%)", 100.0 * double(best) / double(l->samples));
      stall += buf;
    }
    std::string where = l->file + ":" + std::to_string(l->line);
    if (where.size() > 34) where = "..." + where.substr(where.size() - 31);
    char tpi[16] = "-", spr[16] = "-";
    if (f.threads_per_inst) std::snprintf(tpi, sizeof tpi, "%.1f", *f.threads_per_inst);
    if (f.sectors_per_request) std::snprintf(spr, sizeof spr, "%.2f", *f.sectors_per_request);
    std::string divergent = "-";
    if (f.divergent_branch_targets) {
      divergent = std::to_string(*f.divergent_branch_targets);
      // Appended in two steps: " " + std::string draws GCC 12's false -Wrestrict at -O3.
      if (f.divergent_share && *f.divergent_branch_targets)
        divergent.append(" ").append(pct(f.divergent_share));
    }
    std::snprintf(buf, sizeof buf, "  %-34s %-44s %8s %8s %7s %10s %8s  %s\n", where.c_str(),
                  shorten(l->code.value_or("?"), 44).c_str(), pct(f.sample_share).c_str(),
                  pct(f.inst_share).c_str(), tpi, divergent.c_str(), spr, stall.c_str());
    out += buf;
  }
  return out;
}

std::string format_diff_lines(const nlohmann::json& diff, size_t top) {
  std::string out;
  char buf[512];
  std::snprintf(buf, sizeof buf, "  %-34s %-40s %12s %12s %10s %10s\n", "file:line", "code",
                "inst a-b", "divergent", "samples", "score");
  out += buf;
  size_t n = 0;
  for (const nlohmann::json& l : diff.at("lines")) {
    if (n++ >= top) break;
    std::string where =
        l.at("file").get<std::string>() + ":" + std::to_string(l.at("line").get<uint32_t>());
    if (where.size() > 34) where = "..." + where.substr(where.size() - 31);
    const std::string code = l.at("code").is_string() ? l.at("code").get<std::string>() : "?";
    const nlohmann::json& d = l.at("delta");
    std::snprintf(buf, sizeof buf, "  %-34s %-40s %+12.4g %+12.4g %+10.4g %10.4f\n", where.c_str(),
                  shorten(code, 40).c_str(), d.at("inst_executed").get<double>(),
                  d.at("divergent_branch_targets").get<double>(), d.at("samples").get<double>(),
                  l.at("score").get<double>());
    out += buf;
  }
  return out;
}

nlohmann::json check_against_kernel_level(
    const std::vector<KernelSourceProfile>& kernels,
    const std::map<std::string, std::map<std::string, double>>& kernel_level, bool& ok) {
  ok = true;
  nlohmann::json rows = nlohmann::json::array();
  for (const KernelSourceProfile& k : kernels) {
    std::map<std::string, uint64_t> per_line = k.unattributed.counters;
    for (const LineProfile& l : k.lines) add_into(per_line, l.counters);
    // Every counter any PC of the kernel reported is checked, so a line that lost one shows.
    for (const auto& [name, total] : k.totals) per_line.try_emplace(name, 0);
    auto level = kernel_level.find(k.name);
    for (const auto& [name, sum] : per_line) {
      // Counters raylab derives itself (raylab__*, from the SASS listing) have no kernel level.
      if (name.starts_with(kDerivedCounterPrefix)) continue;
      nlohmann::json row = {{"kernel", k.name}, {"counter", name}, {"per_line_sum", sum}};
      bool row_ok = false;
      if (level != kernel_level.end()) {
        if (auto it = level->second.find(name + ".sum"); it != level->second.end()) {
          row["kernel_level"] = it->second;
          // The range profiler returns doubles; counts up to 2^53 are exact in them.
          row_ok = std::isfinite(it->second) && it->second == double(sum);
        }
      }
      if (!row.contains("kernel_level")) row["kernel_level"] = nullptr;
      row["ok"] = row_ok;
      ok = ok && row_ok;
      rows.push_back(std::move(row));
    }
  }
  return rows;
}

nlohmann::json source_profile_header(const SourceProfileSubject& s) {
  return {{"schema", "raylab-source-profile"},
          {"schema_version", 1},
          {"variant", s.variant},
          {"scene", s.scene},
          {"scene_features",
           {{"mask", s.scene_features}, {"description", describe_features(s.scene_features)}}},
          {"settings",
           {{"width", s.width},
            {"height", s.height},
            {"spp", s.spp},
            {"depth", s.depth},
            {"seed", s.seed}}},
          {"gpu", s.gpu},
          {"source_root", s.source_root},
          {"kernel_choice", s.kernel_choice}};
}

}  // namespace raylab
