#include "experiments/merge.h"

#include <algorithm>
#include <filesystem>
#include <map>
#include <optional>
#include <set>

#include "experiments/environment.h"
#include "experiments/results_writer.h"
#include "experiments/shard.h"
#include "experiments/slurm.h"
#include "experiments/spec.h"
#include "experiments/sweep.h"

namespace raylab {

using nlohmann::json;
namespace fs = std::filesystem;

namespace {

struct Input {
  std::string path;  // the file actually read (RESULTS.json.jsonl when the run is unfinished)
  ResultsFile file;
};

Input read_input(const std::string& path) {
  Input in;
  in.path = path;
  try {
    in.file = read_results(path);
  } catch (const std::runtime_error& e) {
    throw MergeError(e.what());        // read_results names the file
  } catch (const std::exception& e) {  // e.g. a record that is not an object
    throw MergeError(path + ": not a valid results file (" + e.what() + ")");
  }
  if (in.file.from_jsonl && !path.ends_with(".jsonl")) in.path = jsonl_path_for(path);
  const json& header = in.file.header;
  if (!header.contains("experiment") || !header["experiment"].is_object())
    throw MergeError(in.path + ": the header has no experiment object");
  for (size_t i = 0; i < in.file.records.size(); ++i) {
    const json& r = in.file.records[i];
    if (!r.is_object() || !r.contains("id") || !r["id"].is_string() ||
        r["id"].get<std::string>().empty())
      throw MergeError(in.path + ": records[" + std::to_string(i) +
                       "]: not a record (an object with a string id)");
  }
  return in;
}

// The value at keys..., or null where the path does not exist.
json lookup(const json& j, std::initializer_list<const char*> keys) {
  const json* at = &j;
  for (const char* key : keys) {
    if (!at->is_object() || !at->contains(key)) return nullptr;
    at = &(*at)[key];
  }
  return *at;
}

// Every git commit that wrote into this file: the first session's and each resumed one's.
json commits_of(const json& header) {
  std::set<std::string> commits;
  json first = lookup(header, {"environment", "build", "git_commit"});
  commits.insert(first.is_string() ? first.get<std::string>() : "(none)");
  json resumed = lookup(header, {"environment", "resumed"});
  if (resumed.is_array())
    for (const json& r : resumed) {
      json c = lookup(r, {"git_commit"});
      commits.insert(c.is_string() ? c.get<std::string>() : "(none)");
    }
  std::string joined;
  for (const std::string& c : commits) joined += (joined.empty() ? "" : " + ") + c;
  return joined;
}

json commits_field(const json& header) {
  return commits_of(header);
}

struct IdentityField {
  const char* name;
  json (*get)(const json& header);
};

// What makes results mergeable: the same schema, spec and build (merge.h).
const std::vector<IdentityField>& identity_fields() {
  static const std::vector<IdentityField> fields = {
      {"schema_version", [](const json& h) { return lookup(h, {"schema_version"}); }},
      {"experiment.name",
       [](const json& h) {
         return lookup(h, {"experiment", "name"});
       }},
      {"experiment.spec_sha256",
       [](const json& h) {
         return lookup(h, {"experiment", "spec_sha256"});
       }},
      {"git commit (environment.build.git_commit and environment.resumed[].git_commit)",
       commits_field},
      {"environment.build.build_type",
       [](const json& h) {
         return lookup(h, {"environment", "build", "build_type"});
       }},
      {"environment.build.compiler",
       [](const json& h) {
         return lookup(h, {"environment", "build", "compiler"});
       }},
      {"environment.build.cxx_flags",
       [](const json& h) {
         return lookup(h, {"environment", "build", "cxx_flags"});
       }},
  };
  return fields;
}

std::string shown(const json& value) {
  std::string text = value.is_string() ? value.get<std::string>() : value.dump();
  return text.size() > 80 ? text.substr(0, 77) + "..." : text;
}

std::vector<std::string> mismatches(const std::vector<Input>& inputs) {
  std::vector<std::string> out;
  for (const IdentityField& field : identity_fields()) {
    std::map<std::string, std::vector<std::string>> files_by_value;
    for (const Input& in : inputs)
      files_by_value[shown(field.get(in.file.header))].push_back(in.path);
    bool same = files_by_value.size() == 1;
    // For commits, one across every input and every session: a file resumed by another build
    // is mixed already.
    if (field.get == commits_field)
      same = same && files_by_value.begin()->first.find(" + ") == std::string::npos;
    if (same) continue;
    std::string text = field.name + std::string(":");
    for (const auto& [value, files] : files_by_value) {
      std::string names;
      for (const std::string& f : files) names += (names.empty() ? "" : ", ") + f;
      text += " " + value + " in " + names + ";";
    }
    text.pop_back();
    out.push_back(text);
  }
  return out;
}

// The record's image, relative to the input's folder, made relative to the output's folder.
void rebase_image(json& record, const std::string& input_path, const std::string& output_path) {
  if (!record.contains("image") || !record["image"].is_string()) return;
  fs::path from = fs::absolute(fs::path(input_path).parent_path());
  fs::path to = fs::absolute(fs::path(output_path).parent_path());
  fs::path image = (from / record["image"].get<std::string>()).lexically_normal();
  record["image"] = image.lexically_relative(to.lexically_normal()).string();
}

// The spec's expansion, when the header's spec still parses.
std::optional<std::vector<Point>> expansion_of(const json& header) {
  json spec_doc = lookup(header, {"experiment", "spec"});
  if (!spec_doc.is_object()) return std::nullopt;
  try {
    return expand_sweep(parse_spec(spec_doc.dump(), "experiment.spec"));
  } catch (const std::exception&) {
    return std::nullopt;
  }
}

// Position of each id in the spec's expansion (empty when the spec does not parse: input
// order, then).
std::map<std::string, size_t> expansion_order(const std::optional<std::vector<Point>>& points) {
  std::map<std::string, size_t> order;
  if (points)
    for (size_t i = 0; i < points->size(); ++i) order[(*points)[i].id] = i;
  return order;
}

// The ids a run was to record: the expansion, its --only patterns (experiment.only), and of
// those its shard (`shard`, which may be one no input holds).
std::vector<std::string> planned_ids(const std::vector<Point>& points, const json& header,
                                     const std::optional<Shard>& shard) {
  std::vector<std::string> patterns;
  json only = lookup(header, {"experiment", "only"});
  if (only.is_array())
    for (const json& p : only)
      if (p.is_string()) patterns.push_back(p.get<std::string>());
  std::vector<std::string> ids;
  size_t position = 0;
  for (const Point& p : points) {
    bool wanted = patterns.empty();
    for (const std::string& pattern : patterns)
      wanted = wanted || id_matches_pattern(p.id, pattern);
    if (!wanted) continue;
    if (!shard || shard->contains(position)) ids.push_back(p.id);
    ++position;
  }
  return ids;
}

// The Slurm jobs that wrote into an input (its header's sessions and its records' `slurm`),
// with how many of its records each wrote: which array tasks a merged file is made of.
json slurm_jobs_of(const ResultsFile& file) {
  std::map<json, json> jobs;  // by job id
  auto add = [&](const json& placement, bool record) {
    if (!placement.is_object() || !placement.contains("job_id")) return;
    json& entry = jobs[placement["job_id"]];
    if (entry.is_null()) {
      entry = placement;
      entry["records"] = 0;
    }
    if (record) entry["records"] = entry["records"].get<size_t>() + 1;
  };
  add(lookup(file.header, {"environment", "slurm"}), false);
  json resumed = lookup(file.header, {"environment", "resumed"});
  if (resumed.is_array())
    for (const json& r : resumed) add(lookup(r, {"slurm"}), false);
  for (const json& r : file.records) add(lookup(r, {"slurm"}), true);
  json out = json::array();
  for (auto& [key, entry] : jobs) out.push_back(entry);
  return out;
}

bool keep_new(DuplicatePolicy policy, const json& old_record, const json& new_record) {
  switch (policy) {
    case DuplicatePolicy::First:
      return false;
    case DuplicatePolicy::Last:
      return true;
    case DuplicatePolicy::PreferOk:
      return !(old_record.value("status", "") == "ok" && new_record.value("status", "") != "ok");
    case DuplicatePolicy::Refuse:
      break;
  }
  return false;
}

}  // namespace

DuplicatePolicy parse_duplicate_policy(const std::string& text) {
  for (DuplicatePolicy p : {DuplicatePolicy::Refuse, DuplicatePolicy::First, DuplicatePolicy::Last,
                            DuplicatePolicy::PreferOk})
    if (text == duplicate_policy_name(p)) return p;
  throw std::invalid_argument("--duplicates " + text +
                              ": expected refuse, first, last or prefer-ok");
}

const char* duplicate_policy_name(DuplicatePolicy policy) {
  switch (policy) {
    case DuplicatePolicy::Refuse:
      return "refuse";
    case DuplicatePolicy::First:
      return "first";
    case DuplicatePolicy::Last:
      return "last";
    case DuplicatePolicy::PreferOk:
      return "prefer-ok";
  }
  return "?";
}

MergeResult merge_results(const std::vector<std::string>& paths, const std::string& output_path,
                          const MergeOptions& options) {
  if (paths.empty()) throw MergeError("merge: no input files");
  std::vector<Input> inputs;
  for (const std::string& p : paths) inputs.push_back(read_input(p));

  MergeResult result;
  std::vector<std::string> differing = mismatches(inputs);
  if (!differing.empty() && !options.allow_mismatch) {
    std::string text = "cannot merge: the inputs are not results of the same spec and build:";
    for (const std::string& d : differing) text += "\n  " + d;
    text += "\n(pass --force to merge them anyway; the merged header lists what differed)";
    throw MergeError(text);
  }
  for (const std::string& d : differing) result.warnings.push_back("merged despite " + d);

  // Records, one per id.
  std::map<std::string, size_t> where;  // id -> index in `records`
  std::vector<json> records;
  std::vector<size_t> from_input;
  std::vector<std::string> refused;
  for (size_t k = 0; k < inputs.size(); ++k) {
    for (json record : inputs[k].file.records) {
      rebase_image(record, inputs[k].path, output_path);
      std::string id = record["id"];
      auto it = where.find(id);
      if (it == where.end()) {
        where[id] = records.size();
        records.push_back(std::move(record));
        from_input.push_back(k);
        continue;
      }
      ++result.duplicates;
      if (options.duplicates == DuplicatePolicy::Refuse) {
        if (refused.size() < 5)
          refused.push_back(id + " (" + inputs[from_input[it->second]].path + " and " +
                            inputs[k].path + ")");
        continue;
      }
      if (keep_new(options.duplicates, records[it->second], record)) {
        records[it->second] = std::move(record);
        from_input[it->second] = k;
      }
    }
  }
  if (!refused.empty()) {
    std::string text =
        std::to_string(result.duplicates) + " point id(s) are in more than one input, e.g.:";
    for (const std::string& r : refused) text += "\n  " + r;
    text += "\n(pass --duplicates first|last|prefer-ok to keep one record of each)";
    throw MergeError(text);
  }

  // The spec's order, so that merged shards read like one run.
  const std::optional<std::vector<Point>> expansion = expansion_of(inputs[0].file.header);
  std::map<std::string, size_t> order = expansion_order(expansion);
  std::vector<size_t> index(records.size());
  for (size_t i = 0; i < index.size(); ++i) index[i] = i;
  auto rank = [&](size_t i) {
    auto it = order.find(records[i]["id"].get<std::string>());
    return it == order.end() ? order.size() + i : it->second;
  };
  std::stable_sort(index.begin(), index.end(),
                   [&](size_t a, size_t b) { return rank(a) < rank(b); });

  // Completeness: every input finished, and the shards, if any, all there.
  bool all_complete = true, any_unsharded = false;
  std::set<int> counts;
  std::map<int, int> shard_seen;  // index -> how many inputs
  json input_list = json::array();
  for (const Input& in : inputs) {
    const json& h = in.file.header;
    std::optional<Shard> shard = shard_from_json(lookup(h, {"experiment", "shard"}));
    if (shard) {
      counts.insert(shard->count);
      ++shard_seen[shard->index];
    } else {
      any_unsharded = true;
    }
    if (!in.file.complete) {
      all_complete = false;
      result.warnings.push_back(in.path + (in.file.from_jsonl ? ": an unfinished run (.jsonl)"
                                                              : ": the run was not complete"));
    }
    if (in.file.skipped_lines)
      result.warnings.push_back(in.path + ": skipped " + std::to_string(in.file.skipped_lines) +
                                " unreadable line(s)");
    input_list.push_back({{"path", in.path},
                          {"records", in.file.records.size()},
                          {"complete", in.file.complete},
                          {"from_jsonl", in.file.from_jsonl},
                          {"shard", shard ? to_json(*shard) : json()},
                          {"spec_sha256", lookup(h, {"experiment", "spec_sha256"})},
                          {"git_commit", commits_of(h)},
                          {"environment", lookup(h, {"environment"})},
                          {"slurm", slurm_jobs_of(in.file)}});
  }
  bool shards_cover = true;
  if (counts.size() > 1) {
    shards_cover = false;
    result.warnings.push_back(
        "the inputs are shards of different counts: cannot tell whether "
        "every point is covered");
  } else if (counts.size() == 1) {
    int n = *counts.begin();
    std::string missing;
    for (int k = 1; k <= n; ++k) {
      if (!shard_seen.count(k)) missing += (missing.empty() ? "" : ", ") + Shard{k, n}.text();
      if (shard_seen[k] > 1)
        result.warnings.push_back("shard " + Shard{k, n}.text() + " is in " +
                                  std::to_string(shard_seen[k]) + " inputs");
    }
    if (!missing.empty()) {
      shards_cover = false;
      result.warnings.push_back("shards missing: " + missing);
    }
  }
  // Points some input was to record (its --only and shard), or a missing shard was, that no
  // input has: a task killed mid-point loses that point, and here it is named.
  json missing = nullptr;
  if (expansion) {
    std::set<std::string> planned;
    for (const Input& in : inputs) {
      std::optional<Shard> shard = shard_from_json(lookup(in.file.header, {"experiment", "shard"}));
      for (std::string& id : planned_ids(*expansion, in.file.header, shard))
        planned.insert(std::move(id));
    }
    if (counts.size() == 1)
      for (int k = 1; k <= *counts.begin(); ++k)
        if (auto seen = shard_seen.find(k); seen == shard_seen.end() || seen->second == 0)
          for (std::string& id :
               planned_ids(*expansion, inputs[0].file.header, Shard{k, *counts.begin()}))
            planned.insert(std::move(id));
    missing = json::array();
    for (const Point& p : *expansion)
      if (planned.count(p.id) && !where.count(p.id)) missing.push_back(p.id);
    result.missing = missing.size();
    if (result.missing)
      result.warnings.push_back(std::to_string(result.missing) +
                                " point(s) are in no input (merged.missing lists them), e.g. " +
                                missing[0].get<std::string>());
  }
  result.complete = all_complete && (any_unsharded || shards_cover) && result.missing == 0;

  json doc = inputs[0].file.header;
  if (doc["experiment"].is_object()) doc["experiment"].erase("shard");
  doc["merged"] = {
      {"date", utc_now_iso()},
      {"git_commit", build_info().git_commit},
      {"inputs", input_list},
      {"missing", missing},
      {"mismatches", differing},
      {"duplicates",
       {{"policy", duplicate_policy_name(options.duplicates)}, {"count", result.duplicates}}}};
  if (json slurm = slurm_placement_json(); !slurm.is_null()) doc["merged"]["slurm"] = slurm;
  doc["complete"] = result.complete;
  doc["records"] = json::array();
  for (size_t i : index) {
    if (records[i].value("status", "") == "failed") ++result.failed;
    doc["records"].push_back(std::move(records[i]));
  }
  result.records = index.size();
  result.document = std::move(doc);
  return result;
}

}  // namespace raylab
