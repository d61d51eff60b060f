#include "experiments/runner.h"

#include <algorithm>
#include <chrono>
#include <filesystem>
#include <map>
#include <optional>
#include <set>
#include <stdexcept>

#include "experiments/coordinator.h"
#include "experiments/environment.h"
#include "experiments/estimate.h"
#include "experiments/gpu_clocks.h"
#include "experiments/point_runner.h"
#include "experiments/run_progress.h"
#include "experiments/slurm.h"
#include "renderers/core/stopwatch.h"
#include "renderers/registry.h"

namespace raylab {

using nlohmann::json;

namespace {

using Clock = std::chrono::steady_clock;

std::optional<GpuClocks> clocks_from_json(const json& j) {
  if (!j.is_object()) return std::nullopt;
  return GpuClocks{j.value("sm_mhz", 0), j.value("memory_mhz", 0)};
}

std::string strip_json_extension(const std::string& path) {
  std::filesystem::path p(path);
  if (p.extension() == ".json") p.replace_extension();
  return p.string();
}

}  // namespace

std::string references_folder_for(const std::string& results_path) {
  return strip_json_extension(results_path) + ".refs";
}
std::string images_folder_for(const std::string& results_path) {
  return strip_json_extension(results_path) + ".images";
}
std::string source_folder_for(const std::string& results_path) {
  return strip_json_extension(results_path) + ".source";
}

size_t Plan::remaining() const {
  size_t n = 0;
  for (bool d : done) n += d ? 0 : 1;
  return n;
}

double Plan::remaining_estimate_s() const {
  double total = 0;
  for (size_t i = 0; i < points.size(); ++i)
    if (!done[i]) total += estimate_s[i];
  return total;
}

Plan make_plan(const ExperimentSpec& spec, const RunOptions& options) {
  Plan plan;
  for (Point& p : expand_sweep(spec)) {
    bool wanted = options.only_patterns.empty();
    for (const std::string& pattern : options.only_patterns)
      wanted = wanted || id_matches_pattern(p.id, pattern);
    if (wanted) plan.points.push_back(std::move(p));
  }
  plan.points_before_shard = plan.points.size();
  if (options.shard) {
    plan.shard = options.shard;
    std::vector<Point> part;
    for (size_t i = 0; i < plan.points.size(); ++i)
      if (options.shard->contains(i)) part.push_back(std::move(plan.points[i]));
    plan.points = std::move(part);
  }
  plan.done.assign(plan.points.size(), false);
  plan.estimate_s = estimate_plan_seconds(spec, plan.points);

  std::set<std::string> unknown;
  for (const Point& p : plan.points)
    if (!Registry::instance().find(p.variant)) unknown.insert(p.variant);
  for (const std::string& v : unknown)
    plan.warnings.push_back("variant '" + v +
                            "' is not in this build: its points will be recorded as failed");
  std::set<std::string> reference_variants;
  if (spec.references.same_seed) reference_variants.insert(spec.references.variant);
  if (spec.references.converged)
    reference_variants.insert(spec.references.converged_variant.empty()
                                  ? spec.references.variant
                                  : spec.references.converged_variant);
  for (const std::string& v : reference_variants)
    if (!Registry::instance().find(v))
      plan.warnings.push_back("reference variant '" + v +
                              "' is not in this build: its error will not be measured");

  if (options.resume && !options.results_path.empty() && results_exist(options.results_path)) {
    ResultsFile previous = read_results(options.results_path);
    plan.previous_header = previous.header;
    // A file holds one part of the sweep: resuming it as another part would mix two shards
    // under one header.
    std::optional<Shard> old_shard =
        shard_from_json(previous.header.value(json::json_pointer("/experiment/shard"), json()));
    if (old_shard != options.shard)
      throw std::invalid_argument(
          options.results_path + " was started " +
          (old_shard ? "as shard " + old_shard->text() : std::string("without --shard")) +
          "; resume it " +
          (old_shard ? "with --shard " + old_shard->text() : std::string("without --shard")));
    if (previous.skipped_lines)
      plan.warnings.push_back("skipped " + std::to_string(previous.skipped_lines) +
                              " unreadable line(s) of the results (cut short by a kill)");
    std::string old_sha =
        previous.header.value(json::json_pointer("/experiment/spec_sha256"), std::string());
    if (!old_sha.empty() && old_sha != spec.sha256)
      plan.warnings.push_back(
          "the spec changed since these results were started; points are "
          "matched by id");
    std::set<std::string> planned;
    for (const Point& p : plan.points) planned.insert(p.id);
    std::set<std::string> done_ids;
    for (json& r : previous.records) {
      std::string id = r.value("id", "");
      if (options.retry_failed && r.value("status", "") == "failed" && planned.count(id)) continue;
      done_ids.insert(id);
      plan.carried.push_back(std::move(r));
    }
    for (size_t i = 0; i < plan.points.size(); ++i)
      plan.done[i] = done_ids.count(plan.points[i].id);
  }
  return plan;
}

std::vector<std::vector<size_t>> run_groups(const ExperimentSpec& spec, const Plan& plan) {
  std::vector<std::vector<size_t>> groups;
  std::map<std::string, size_t> by_settings;
  for (size_t i = 0; i < plan.points.size(); ++i) {
    if (plan.done[i]) continue;
    if (!spec.repetitions.interleave) {
      groups.push_back({i});
      continue;
    }
    json params = plan.points[i].params(spec);
    params.erase("variant");
    auto [it, fresh] = by_settings.try_emplace(params.dump(), groups.size());
    if (fresh) groups.emplace_back();
    groups[it->second].push_back(i);
  }
  return groups;
}

json make_results_header(const ExperimentSpec& spec) {
  json gpus = gpu_info_json();
  return {{"schema", "raylab-results"},
          {"schema_version", kResultsSchemaVersion},
          {"experiment",
           {{"name", spec.name},
            {"description", spec.description},
            {"spec_path", spec.path},
            {"spec_sha256", spec.sha256},
            {"spec", spec.document}}},
          {"environment",
           {{"date", utc_now_iso()},
            {"build", build_info_json()},
            {"host", host_info_json()},
            {"gpus", gpus},
            {"clocks", clocks_json(read_gpu_clocks(), std::nullopt)}}}};
}

namespace {

// Every point in this process, one after the other, or a group's points in turns.
RunSummary run_points_here(const ExperimentSpec& spec, const Plan& plan, const RunOptions& options,
                           const ProgressEvents& events, ResultsWriter& writer,
                           const std::string& gpu_name) {
  PointRunner runner(spec, options.results_path, gpu_name, options.stop_requested, events.note);
  RunProgress progress(spec, plan);
  RunSummary summary;
  summary.skipped = progress.done();
  for (const std::vector<size_t>& group : run_groups(spec, plan)) {
    if (options.stop_requested && *options.stop_requested) {
      summary.interrupted = true;
      break;
    }
    for (size_t i : group)
      if (events.point_started) events.point_started(progress.starting(i, ""));
    auto group_start = Clock::now();
    std::vector<json> records;
    try {
      if (group.size() == 1) {
        records.push_back(runner.run(plan.points[group[0]]));
      } else {
        std::vector<const Point*> points;
        for (size_t i : group) points.push_back(&plan.points[i]);
        records = runner.run_interleaved(points);
      }
    } catch (const PointInterrupted&) {
      summary.interrupted = true;
      break;
    }
    const double seconds = ms_since(group_start) / 1000 / double(group.size());
    for (size_t k = 0; k < group.size(); ++k) {
      writer.append(records[k]);
      ++summary.ran;
      if (records[k]["status"] == "failed") ++summary.failed;
      Progress p = progress.finished(group[k], seconds, "");
      if (events.point_finished) events.point_finished(p, records[k]);
    }
  }
  return summary;
}

}  // namespace

RunSummary run_experiment(const ExperimentSpec& spec, const Plan& plan, const RunOptions& options,
                          const ProgressEvents& events) {
  auto run_start = Clock::now();
  const bool with_workers = !options.devices.empty();
  json header;
  if (!plan.previous_header.is_null()) {
    header = plan.previous_header;
    json resumed = {{"date", utc_now_iso()},
                    {"git_commit", build_info().git_commit},
                    {"hostname", host_info_json().value("hostname", "")}};
    if (with_workers) resumed["workers"] = workers_json(options);
    if (json slurm = slurm_placement_json(); !slurm.is_null()) resumed["slurm"] = slurm;
    header["environment"]["resumed"].push_back(resumed);
  } else {
    header = make_results_header(spec);
    if (plan.shard) header["experiment"]["shard"] = to_json(*plan.shard);
    if (!options.only_patterns.empty()) header["experiment"]["only"] = options.only_patterns;
    if (json slurm = slurm_placement_json(); !slurm.is_null())
      header["environment"]["slurm"] = slurm;
    if (with_workers) header["environment"]["workers"] = workers_json(options);
  }
  std::string gpu_name;
  const json& devices = header["environment"]["gpus"]["devices"];
  if (devices.is_array() && !devices.empty()) gpu_name = devices[0].value("name", "");

  ResultsWriter writer(options.results_path, header, plan.carried);
  RunSummary summary = with_workers
                           ? run_points_with_workers(spec, plan, options, events, writer)
                           : run_points_here(spec, plan, options, events, writer, gpu_name);
  size_t recorded = summary.skipped + summary.ran;
  json clocks =
      clocks_json(clocks_from_json(header["environment"]["clocks"]["start"]), read_gpu_clocks());
  writer.finish({{"clocks", clocks}}, !summary.interrupted && recorded == plan.points.size());
  summary.elapsed_s = ms_since(run_start) / 1000;
  return summary;
}

}  // namespace raylab
