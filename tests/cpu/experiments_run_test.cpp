// `raylab run` end to end on the CPU variants: a small sweep, a run killed with SIGKILL and
// resumed, a stop by SIGINT, and failing points that are recorded while the rest still run.
#include <gtest/gtest.h>

#include <algorithm>
#include <filesystem>
#include <fstream>
#include <map>
#include <set>

#include "experiments/results_writer.h"
#include "tests/support/raylab_process.h"

namespace raylab {
namespace {

namespace fs = std::filesystem;
using nlohmann::json;

// 8 points: 2 variants x 2 sphere counts x 2 spp, tiny images.
std::string tiny_spec(double min_time_s, const std::string& extra_variant = "",
                      const std::string& extra_scene = "") {
  std::string variants = "\"cpu-baseline\", \"cpu-omp\"";
  if (!extra_variant.empty()) variants += ", \"" + extra_variant + "\"";
  std::string scenes = R"({"generator": "paper-random", "name": "tiny", "spheres": [10, 20]})";
  if (!extra_scene.empty()) scenes += ", " + extra_scene;
  return R"({
    "name": "tiny",
    "scenes": [)" +
         scenes + R"(],
    "axes": {"variant": [)" +
         variants + R"(], "resolution": "32x18", "spp": [1, 2], "depth": 3},
    "repetitions": {"warmup_runs": 1, "min_runs": 2, "max_runs": 50, "min_time_s": )" +
         std::to_string(min_time_s) + R"(, "target_rel_noise": 0.5, "max_time_s": 30},
    "references": {"same_seed": true, "converged": {"spp": 8}}
  })";
}

class RunTest : public testing::RaylabProcessTest {};

TEST_F(RunTest, SmallSweepEndToEnd) {
  std::string spec = write_spec("tiny.json", tiny_spec(0));
  std::string results = (dir_ / "out" / "tiny.json").string();
  ASSERT_EQ(run({"run", spec, "-o", results}), 0) << log();
  EXPECT_FALSE(fs::exists(jsonl_path_for(results)));
  std::ifstream in(results);
  json doc = json::parse(in);
  EXPECT_EQ(doc["schema"], "raylab-results");
  EXPECT_EQ(doc["schema_version"], 1);
  EXPECT_EQ(doc["complete"], true);
  EXPECT_EQ(doc["experiment"]["name"], "tiny");
  EXPECT_EQ(doc["experiment"]["spec_sha256"].get<std::string>().size(), 64u);
  EXPECT_TRUE(doc["environment"]["build"].contains("git_commit"));
  EXPECT_TRUE(doc["environment"]["host"].contains("cpu_model"));
  EXPECT_TRUE(doc["environment"]["clocks"].contains("throttled"));
  ASSERT_EQ(doc["records"].size(), 8u);
  for (const json& r : doc["records"]) {
    SCOPED_TRACE(r["id"].get<std::string>());
    EXPECT_EQ(r["status"], "ok") << r["error"];
    EXPECT_EQ(r["device"], "cpu");
    EXPECT_EQ(r["params"]["width"], 32);
    const json& t = r["timing"];
    EXPECT_EQ(t["warmup_runs"], 1);
    EXPECT_GE(t["runs"].get<int>(), 2);
    EXPECT_EQ(t["wall_ms"].size(), t["runs"].get<size_t>());
    for (const char* k : {"median", "mean", "min", "max", "stddev", "rel_noise"})
      EXPECT_TRUE(t["wall_ms_stats"][k].is_number()) << k;
    EXPECT_GT(r["rays"].get<double>(), 32 * 18);
    EXPECT_GT(r["rays_per_second"].get<double>(), 0);
    EXPECT_EQ(r["metrics"]["status"], "not requested");
    // Same random numbers as the double-precision reference: float rounding only.
    ASSERT_TRUE(r["error_vs_same_seed"].is_object());
    EXPECT_LT(r["error_vs_same_seed"]["rmse"].get<double>(), 1e-3);
    EXPECT_EQ(r["error_vs_same_seed"]["nan_or_inf"], 0);
    ASSERT_TRUE(r["error_vs_converged"].is_object());
    EXPECT_GT(r["error_vs_converged"]["rmse"].get<double>(),
              r["error_vs_same_seed"]["rmse"].get<double>());
  }
  // Points come grouped by scene: each of the two scenes is generated once, and its time is on
  // the point that generated it.
  int scenes_built = 0;
  for (const json& r : doc["records"]) {
    if (r["scene_ms"].is_null()) continue;
    ++scenes_built;
    EXPECT_GE(r["scene_ms"].get<double>(), 0) << r["id"];
  }
  EXPECT_EQ(scenes_built, 2);
  // References are cached beside the results: 2 scenes x (2 same-seed + 1 converged).
  size_t cached = 0;
  for (const auto& e : fs::directory_iterator(dir_ / "out" / "tiny.refs"))
    cached += e.path().extension() == ".pfm";
  EXPECT_EQ(cached, 6u);
}

TEST_F(RunTest, KilledWithSigkillThenResumedGivesTheSameRecords) {
  // Slow enough per point (min_time_s) that the kill lands mid-sweep.
  std::string spec = write_spec("tiny.json", tiny_spec(0.25));
  std::string whole = (dir_ / "whole.json").string();
  ASSERT_EQ(run({"run", spec, "-o", whole}), 0) << log();
  std::vector<json> expected = read_results(whole).records;
  ASSERT_EQ(expected.size(), 8u);

  std::string results = (dir_ / "killed.json").string();
  pid_t pid = start({"run", spec, "-o", results});
  ASSERT_TRUE(wait_for_lines(jsonl_path_for(results), 1 + 3, pid)) << log();
  ::kill(pid, SIGKILL);
  EXPECT_EQ(wait_exit(pid), 128 + SIGKILL);

  // Whatever moment the kill hit, the file reads.
  ResultsFile partial = read_results(results);
  EXPECT_TRUE(partial.from_jsonl);
  ASSERT_GE(partial.records.size(), 3u);
  ASSERT_LT(partial.records.size(), 8u);
  std::map<std::string, json> before;
  for (const json& r : partial.records) before[r["id"]] = r;

  ASSERT_EQ(run({"run", spec, "-o", results, "--resume"}), 0) << log();
  ResultsFile done = read_results(results);
  EXPECT_FALSE(done.from_jsonl);
  EXPECT_TRUE(done.complete);
  std::multiset<std::string> got = ids(done.records);
  EXPECT_EQ(got, ids(expected));
  for (const std::string& id : got) EXPECT_EQ(got.count(id), 1u) << id;
  // The points recorded before the kill were kept as they were, not run again.
  for (const json& r : done.records)
    if (before.count(r["id"])) {
      EXPECT_EQ(r, before[r["id"]]) << r["id"];
    }
  EXPECT_EQ(done.header["environment"]["resumed"].size(), 1u);

  // Resuming a finished run runs nothing.
  ASSERT_EQ(run({"run", spec, "-o", results, "--resume"}), 0) << log();
  EXPECT_EQ(read_results(results).records, done.records);
}

TEST_F(RunTest, SigintStopsCleanlyAndResumes) {
  std::string spec = write_spec("tiny.json", tiny_spec(0.25));
  std::string results = (dir_ / "r.json").string();
  pid_t pid = start({"run", spec, "-o", results});
  ASSERT_TRUE(wait_for_lines(jsonl_path_for(results), 1 + 2, pid)) << log();
  ::kill(pid, SIGINT);
  EXPECT_EQ(wait_exit(pid), 130) << log();
  ResultsFile stopped = read_results(results);
  EXPECT_FALSE(stopped.from_jsonl);  // closed into the document
  EXPECT_FALSE(stopped.complete);
  EXPECT_LT(stopped.records.size(), 8u);
  ASSERT_EQ(run({"run", spec, "-o", results, "--resume"}), 0) << log();
  ResultsFile done = read_results(results);
  EXPECT_TRUE(done.complete);
  EXPECT_EQ(done.records.size(), 8u);
}

// A typo in a variant name costs nothing: refused before any point runs (exit 2), by name.
TEST_F(RunTest, UnknownVariantIsRefusedBeforeAnythingRuns) {
  std::string spec = write_spec("tiny.json", tiny_spec(0, "cpu-nope"));
  std::string results = (dir_ / "typo.json").string();
  EXPECT_EQ(run({"run", spec, "-o", results}), 2) << log();
  EXPECT_NE(log().find("axes.variant[2]: unknown variant 'cpu-nope' (did you mean cpu-omp?)"),
            std::string::npos)
      << log();
  EXPECT_FALSE(results_exist(results));
  EXPECT_EQ(run({"run", spec, "--dry-run"}), 2) << log();
}

TEST_F(RunTest, FailingPointsAreRecordedAndTheRestRun) {
  std::string spec =
      write_spec("tiny.json", tiny_spec(0, "cpu-bvh", R"({"file": "missing-scene.json"})"));
  std::string results = (dir_ / "f.json").string();
  ASSERT_EQ(run({"run", spec, "-o", results}), 0) << log();
  ResultsFile f = read_results(results);
  // generated: 2 spheres x 3 variants x 2 spp; file scene: 3 variants x 2 spp.
  ASSERT_EQ(f.records.size(), 12u + 6u);
  size_t ok = 0;
  for (const json& r : f.records) {
    SCOPED_TRACE(r["id"].get<std::string>());
    if (r["status"] == "ok") {
      ++ok;
      continue;
    }
    EXPECT_EQ(r["status"], "failed");
    ASSERT_TRUE(r["error"].is_string());
    std::string error = r["error"];
    EXPECT_NE(error.find("scene missing-scene: "), std::string::npos) << error;
  }
  EXPECT_EQ(ok, 12u);
}

TEST_F(RunTest, RefusedScenesAndTimeoutsAreFailedRecords) {
  // cpu-omp goes to depth 30: depth 40 is refused (UnsupportedScene). A time limit far
  // below one frame fails the point as a timeout, keeping what it measured.
  std::string spec = write_spec("r.json", R"({"name": "refuse",
    "scenes": {"generator": "paper-random", "spheres": 50},
    "axes": {"variant": "cpu-omp", "resolution": "64x36", "depth": [3, 40]},
    "repetitions": {"warmup_runs": 1, "min_runs": 3, "max_time_s": 1e-6}})");
  std::string results = (dir_ / "r.json.out").string();
  ASSERT_EQ(run({"run", spec, "-o", results}), 0) << log();
  ResultsFile f = read_results(results);
  ASSERT_EQ(f.records.size(), 2u);
  for (const json& r : f.records) {
    SCOPED_TRACE(r["id"].get<std::string>());
    EXPECT_EQ(r["status"], "failed");
    std::string error = r["error"];
    if (r["params"]["depth"] == 40) {
      EXPECT_NE(error.find("depth"), std::string::npos) << error;
      EXPECT_TRUE(r["timing"].is_null());
    } else {
      EXPECT_EQ(error.rfind("timeout:", 0), 0u) << error;
      EXPECT_EQ(r["timing"]["warmup_runs"], 1);
      EXPECT_EQ(r["timing"]["runs"], 0);
    }
  }
}

TEST_F(RunTest, InterleavedVariantsTakeTheirFramesInTurns) {
  // repetitions.interleave: at each setting the variants' measured frames alternate, one each
  // a round, each point under its own stopping rule (4 runs here). A point that fails leaves
  // the others taking turns: depth 40 is refused by every variant (UnsupportedScene), and
  // cuda-bvh fails where there is no GPU (it takes its turns where there is one).
  std::string spec = write_spec("i.json", R"({"name": "interleave",
    "scenes": {"generator": "paper-random", "spheres": 20},
    "axes": {"variant": ["cpu-baseline", "cpu-omp", "cuda-bvh"], "resolution": "32x18",
             "spp": [1, 2], "depth": [3, 40]},
    "repetitions": {"warmup_runs": 1, "min_runs": 4, "max_runs": 4, "min_time_s": 0,
                    "target_rel_noise": 1, "max_time_s": 30, "interleave": true},
    "references": false})");
  ASSERT_EQ(run({"run", spec, "--dry-run"}), 0) << log();
  EXPECT_NE(log().find("interleaved: 12 of them take their frames in turns"), std::string::npos)
      << log();
  EXPECT_NE(log().find("(4 groups in all)"), std::string::npos) << log();
  std::string results = (dir_ / "i.out.json").string();
  ASSERT_EQ(run({"run", spec, "-o", results}), 0) << log();
  ResultsFile f = read_results(results);
  ASSERT_EQ(f.records.size(), 12u);
  // Per setting (the id without its variant): the live variants' frame starts, in time order.
  std::map<std::string, std::vector<std::pair<double, std::string>>> starts;
  std::map<std::string, size_t> live;
  for (const json& r : f.records) {
    SCOPED_TRACE(r["id"].get<std::string>());
    const std::string variant = r["params"]["variant"];
    std::string setting = r["id"].get<std::string>();
    setting.replace(setting.find("variant=" + variant), 8 + variant.size(), "variant=*");
    if (r["params"]["depth"] == 40 || r["status"] == "failed") {
      EXPECT_EQ(r["status"], "failed");
      if (r["params"]["depth"] == 40)
        EXPECT_NE(r["error"].get<std::string>().find("depth"), std::string::npos) << r["error"];
      else
        EXPECT_EQ(variant, "cuda-bvh") << r["error"];
      continue;
    }
    EXPECT_EQ(r["timing"]["runs"], 4);
    EXPECT_EQ(r["timing"]["stop_reason"], "max runs reached");
    const auto others = r["timing"]["interleaved_with"].get<std::vector<std::string>>();
    EXPECT_EQ(others.size(), 2u);
    EXPECT_EQ(std::count(others.begin(), others.end(), variant), 0);
    ++live[setting];
    for (double t : r["timing"]["run_start_s"].get<std::vector<double>>())
      starts[setting].push_back({t, variant});
  }
  ASSERT_EQ(starts.size(), 2u);  // depth 3 at spp 1 and 2
  for (auto& [setting, frames] : starts) {
    SCOPED_TRACE(setting);
    const size_t n = live[setting];
    ASSERT_GE(n, 2u);
    std::sort(frames.begin(), frames.end());
    ASSERT_EQ(frames.size(), 4 * n);
    // Round k holds one frame of each live variant, always in the same order.
    for (size_t k = 1; k < 4; ++k)
      for (size_t v = 0; v < n; ++v)
        EXPECT_EQ(frames[k * n + v].second, frames[v].second) << "round " << k;
  }
}

TEST_F(RunTest, RefusesToOverwriteWithoutResumeOrForce) {
  std::string spec = write_spec("tiny.json", tiny_spec(0));
  std::string results = (dir_ / "r.json").string();
  ASSERT_EQ(run({"run", spec, "-o", results, "--only", "spheres=10;variant=cpu-omp"}), 0) << log();
  EXPECT_EQ(read_results(results).records.size(), 2u);
  EXPECT_EQ(run({"run", spec, "-o", results}), 2);
  ASSERT_EQ(run({"run", spec, "-o", results, "--force", "--only", "spp=2"}), 0) << log();
  EXPECT_EQ(read_results(results).records.size(), 4u);
}

TEST_F(RunTest, DryRunListsPointsAndBadSpecsExitWithUsageError) {
  std::string spec = write_spec("tiny.json", tiny_spec(0));
  ASSERT_EQ(run({"run", spec, "--dry-run"}), 0) << log();
  EXPECT_NE(log().find("8 points"), std::string::npos) << log();
  EXPECT_NE(log().find("estimated time"), std::string::npos) << log();
  std::string bad = write_spec("bad.json", R"({"name": "bad", "scenes": [], "axes": {}})");
  EXPECT_EQ(run({"run", bad, "-o", (dir_ / "x.json").string()}), 2);
  EXPECT_NE(log().find("bad.json: scenes: empty list"), std::string::npos) << log();
}

}  // namespace
}  // namespace raylab
