// merge_results on hand-made results files: what must match, duplicates, order, completeness,
// images, and inputs that cannot be read (no rendering; the end-to-end merge of real shards is
// in tests/cpu/experiments_workers_test.cpp).
#include <gtest/gtest.h>
#include <unistd.h>

#include <filesystem>
#include <fstream>

#include "experiments/merge.h"
#include "experiments/results_writer.h"

namespace raylab {
namespace {

namespace fs = std::filesystem;
using nlohmann::json;

// Three points in expansion order: a, b, c (variants of one scene).
const json kSpec = {{"name", "m"},
                    {"scenes", {{"generator", "paper-random"}, {"name", "s"}, {"spheres", 10}}},
                    {"axes", {{"variant", {"cpu-baseline", "cpu-omp", "cpu-bvh"}}}}};

std::string id_of(const std::string& variant) {
  return "scene=s;spheres=10;variant=" + variant + ";width=1280;height=720;spp=1;depth=5;seed=1";
}
const std::string kA = id_of("cpu-baseline"), kB = id_of("cpu-omp"), kC = id_of("cpu-bvh");

class MergeTest : public ::testing::Test {
 protected:
  void SetUp() override {
    dir_ = fs::temp_directory_path() /
           ("raylab_merge_" + std::to_string(::getpid()) + "_" +
            ::testing::UnitTest::GetInstance()->current_test_info()->name());
    fs::remove_all(dir_);
    fs::create_directories(dir_ / "out");
  }
  void TearDown() override {
    if (!HasFailure()) fs::remove_all(dir_);
  }

  static json header() {
    return {{"schema", "raylab-results"},
            {"schema_version", 1},
            {"experiment", {{"name", "m"}, {"spec_sha256", "abc"}, {"spec", kSpec}}},
            {"environment",
             {{"build",
               {{"git_commit", "1234"},
                {"build_type", "Release"},
                {"compiler", "g++"},
                {"cxx_flags", "-O3"}}},
              {"host", {{"hostname", "h"}}}}}};
  }
  static json record(const std::string& id, const std::string& status = "ok") {
    return {{"id", id}, {"status", status}};
  }

  // A final document with `records`; `edit` changes its header.
  std::string write(const std::string& name, std::vector<json> records, json h = header(),
                    bool complete = true) {
    json doc = h;
    doc["complete"] = complete;
    doc["records"] = records;
    std::string path = (dir_ / name).string();
    std::ofstream(path) << doc.dump();
    return path;
  }

  MergeResult merge(const std::vector<std::string>& inputs, MergeOptions options = {}) {
    return merge_results(inputs, (dir_ / "out" / "all.json").string(), options);
  }

  std::string error_of(const std::vector<std::string>& inputs, MergeOptions options = {}) {
    try {
      merge(inputs, options);
    } catch (const MergeError& e) {
      return e.what();
    }
    return "";
  }

  static std::vector<std::string> ids(const MergeResult& m) {
    std::vector<std::string> out;
    for (const json& r : m.document["records"]) out.push_back(r["id"]);
    return out;
  }

  fs::path dir_;
};

TEST_F(MergeTest, ShardsMergeInTheSpecsOrder) {
  json h1 = header(), h2 = header();
  h1["experiment"]["shard"] = {{"index", 1}, {"count", 2}};
  h2["experiment"]["shard"] = {{"index", 2}, {"count", 2}};
  std::string s1 = write("s1.json", {record(kC), record(kA)}, h1);
  std::string s2 = write("s2.json", {record(kB, "failed")}, h2);
  MergeResult m = merge({s2, s1});
  EXPECT_EQ(ids(m), (std::vector<std::string>{kA, kB, kC}));
  EXPECT_TRUE(m.complete);
  EXPECT_EQ(m.document["complete"], true);
  EXPECT_EQ(m.records, 3u);
  EXPECT_EQ(m.failed, 1u);
  EXPECT_FALSE(m.document["experiment"].contains("shard"));
  const json& merged = m.document["merged"];
  ASSERT_EQ(merged["inputs"].size(), 2u);
  EXPECT_EQ(merged["inputs"][0]["path"], s2);
  EXPECT_EQ(merged["inputs"][0]["shard"]["index"], 2);
  EXPECT_EQ(merged["inputs"][1]["records"], 2);
  EXPECT_EQ(merged["inputs"][1]["environment"]["host"]["hostname"], "h");
  EXPECT_EQ(merged["mismatches"].size(), 0u);
  EXPECT_TRUE(m.warnings.empty());
}

TEST_F(MergeTest, MissingShardsOrUnfinishedInputsAreNotComplete) {
  json h1 = header();
  h1["experiment"]["shard"] = {{"index", 1}, {"count", 3}};
  std::string s1 = write("s1.json", {record(kA)}, h1);
  MergeResult m = merge({s1});
  EXPECT_FALSE(m.complete);
  ASSERT_EQ(m.warnings.size(), 2u);
  EXPECT_EQ(m.warnings[0], "shards missing: 2/3, 3/3");
  EXPECT_EQ(m.warnings[1], "2 point(s) are in no input (merged.missing lists them), e.g. " + kB);
  EXPECT_EQ(m.document["merged"]["missing"], json({kB, kC}));  // the missing shards' points

  std::string unfinished = write("u.json", {record(kB)}, header(), /*complete=*/false);
  m = merge({write("w.json", {record(kA)}), unfinished});
  EXPECT_FALSE(m.complete);
  EXPECT_NE(m.warnings.at(0).find("u.json: the run was not complete"), std::string::npos);
}

// A task killed mid-point: its shard is there but lacks that point, which merged.missing names;
// --only (experiment.only) narrows what each input was to record.
TEST_F(MergeTest, PointsNoInputHasAreListedAsMissing) {
  json h1 = header(), h2 = header();
  h1["experiment"]["shard"] = {{"index", 1}, {"count", 2}};  // a and c
  h2["experiment"]["shard"] = {{"index", 2}, {"count", 2}};  // b
  MergeResult m =
      merge({write("s1.json", {record(kA)}, h1, false), write("s2.json", {record(kB)}, h2)});
  EXPECT_FALSE(m.complete);
  EXPECT_EQ(m.missing, 1u);
  EXPECT_EQ(m.document["merged"]["missing"], json({kC}));

  json only = header();
  only["experiment"]["only"] = {"variant=cpu-omp", "variant=cpu-bvh"};
  m = merge({write("o.json", {record(kB), record(kC)}, only)});
  EXPECT_TRUE(m.complete);
  EXPECT_EQ(m.document["merged"]["missing"], json::array());
  m = merge({write("p.json", {record(kB)}, only)});
  EXPECT_FALSE(m.complete);
  EXPECT_EQ(m.document["merged"]["missing"], json({kC}));
}

// Which Slurm jobs wrote each input: its header's sessions and its records, counted.
TEST_F(MergeTest, InputsSayWhichSlurmTasksWroteThem) {
  json placement = {{"job_id", 12}, {"array_job_id", 10}, {"array_task_id", 2}, {"node", "n1"}};
  json again = {{"job_id", 15}, {"array_job_id", 14}, {"array_task_id", 2}, {"node", "n2"}};
  json h = header();
  h["environment"]["slurm"] = placement;
  h["environment"]["resumed"] = {{{"git_commit", "1234"}, {"slurm", again}}};
  json a = record(kA), b = record(kB), c = record(kC);
  a["slurm"] = placement;
  b["slurm"] = again;
  c["slurm"] = again;
  MergeResult m = merge({write("s.json", {a, b, c}, h)});
  const json& jobs = m.document["merged"]["inputs"][0]["slurm"];
  ASSERT_EQ(jobs.size(), 2u);
  EXPECT_EQ(jobs[0]["job_id"], 12);
  EXPECT_EQ(jobs[0]["array_task_id"], 2);
  EXPECT_EQ(jobs[0]["records"], 1);
  EXPECT_EQ(jobs[1]["job_id"], 15);
  EXPECT_EQ(jobs[1]["node"], "n2");
  EXPECT_EQ(jobs[1]["records"], 2);
  EXPECT_EQ(merge({write("t.json", {record(kA)})}).document["merged"]["inputs"][0]["slurm"],
            json::array());
}

TEST_F(MergeTest, ReadsTheJsonlOfAnUnfinishedRun) {
  std::string path = (dir_ / "live.json").string();
  {
    ResultsWriter w(path, header());
    w.append(record(kB));
  }  // not finished: only the .jsonl exists
  std::string other = write("done.json", {record(kA)});
  for (const std::string& given : {path, jsonl_path_for(path)}) {
    MergeResult m = merge({other, given});
    EXPECT_EQ(ids(m), (std::vector<std::string>{kA, kB}));
    EXPECT_EQ(m.document["merged"]["inputs"][1]["path"], jsonl_path_for(path));
    EXPECT_EQ(m.document["merged"]["inputs"][1]["from_jsonl"], true);
    EXPECT_FALSE(m.complete);
  }
}

TEST_F(MergeTest, DifferentSpecsOrBuildsAreRefusedUnlessForced) {
  std::string base = write("a.json", {record(kA)});
  struct Case {
    const char* field;
    std::function<void(json&)> edit;
  };
  std::vector<Case> cases = {
      {"experiment.spec_sha256", [](json& h) { h["experiment"]["spec_sha256"] = "def"; }},
      {"experiment.name", [](json& h) { h["experiment"]["name"] = "other"; }},
      {"schema_version", [](json& h) { h["schema_version"] = 2; }},
      {"git commit", [](json& h) { h["environment"]["build"]["git_commit"] = "5678"; }},
      // Same first commit, but resumed by another build: mixed already.
      {"git commit",
       [](json& h) {
         h["environment"]["resumed"] = {{{"git_commit", "5678"}}};
       }},
      {"environment.build.build_type",
       [](json& h) { h["environment"]["build"]["build_type"] = "Debug"; }},
      {"environment.build.cxx_flags",
       [](json& h) { h["environment"]["build"]["cxx_flags"] = "-O0"; }},
  };
  for (const Case& c : cases) {
    SCOPED_TRACE(c.field);
    json h = header();
    c.edit(h);
    std::string other = write("b.json", {record(kB)}, h);
    std::string error = error_of({base, other});
    EXPECT_NE(error.find("cannot merge"), std::string::npos) << error;
    EXPECT_NE(error.find(c.field), std::string::npos) << error;
    EXPECT_NE(error.find("b.json"), std::string::npos) << error;
    EXPECT_NE(error.find("--force"), std::string::npos) << error;
    MergeOptions force;
    force.allow_mismatch = true;
    MergeResult m = merge({base, other}, force);
    EXPECT_EQ(m.records, 2u);
    ASSERT_EQ(m.document["merged"]["mismatches"].size(), 1u);
    EXPECT_NE(m.document["merged"]["mismatches"][0].get<std::string>().find(c.field),
              std::string::npos);
    ASSERT_FALSE(m.warnings.empty());
  }
  // Another host or other GPUs are fine: that is what merging is for.
  json h = header();
  h["environment"]["host"]["hostname"] = "elsewhere";
  EXPECT_EQ(merge({base, write("c.json", {record(kB)}, h)}).records, 2u);
}

TEST_F(MergeTest, DuplicateIdsAreRefusedOrResolvedByPolicy) {
  json first_ok = record(kA), then_failed = record(kA, "failed");
  first_ok["n"] = 1;
  then_failed["n"] = 2;
  json later_ok = record(kA);
  later_ok["n"] = 3;
  std::string a = write("a.json", {first_ok, record(kB)});
  std::string b = write("b.json", {then_failed});
  std::string c = write("c.json", {later_ok});
  std::string error = error_of({a, b});
  EXPECT_NE(error.find("1 point id(s) are in more than one input"), std::string::npos) << error;
  EXPECT_NE(error.find(kA + " (" + a + " and " + b + ")"), std::string::npos) << error;
  EXPECT_NE(error.find("--duplicates"), std::string::npos) << error;

  auto kept = [&](DuplicatePolicy policy, std::vector<std::string> inputs) {
    MergeOptions o;
    o.duplicates = policy;
    MergeResult m = merge(inputs, o);
    EXPECT_EQ(m.records, 2u);
    EXPECT_EQ(m.document["merged"]["duplicates"]["policy"], duplicate_policy_name(policy));
    return m.document["records"][0]["n"].get<int>();
  };
  EXPECT_EQ(kept(DuplicatePolicy::First, {a, b}), 1);
  EXPECT_EQ(kept(DuplicatePolicy::Last, {a, b}), 2);
  EXPECT_EQ(kept(DuplicatePolicy::PreferOk, {a, b}), 1);     // ok over a later failure
  EXPECT_EQ(kept(DuplicatePolicy::PreferOk, {b, a}), 1);     // ok over an earlier failure
  EXPECT_EQ(kept(DuplicatePolicy::PreferOk, {a, b, c}), 3);  // two ok: the later
  EXPECT_EQ(parse_duplicate_policy("prefer-ok"), DuplicatePolicy::PreferOk);
  EXPECT_THROW(parse_duplicate_policy("newest"), std::invalid_argument);
}

TEST_F(MergeTest, ImagesAreRebasedOntoTheOutputsFolder) {
  fs::create_directories(dir_ / "shard1");
  json r = record(kA);
  r["image"] = "s1.images/a.pfm";
  json h = header();
  json doc = h;
  doc["complete"] = true;
  doc["records"] = {r};
  std::ofstream(dir_ / "shard1" / "s1.json") << doc.dump();
  MergeResult m = merge({(dir_ / "shard1" / "s1.json").string()});
  EXPECT_EQ(m.document["records"][0]["image"], "../shard1/s1.images/a.pfm");
}

TEST_F(MergeTest, UnreadableInputsNameTheFile) {
  std::string good = write("good.json", {record(kA)});
  std::string missing = (dir_ / "missing.json").string();
  EXPECT_NE(error_of({good, missing}).find(missing), std::string::npos);
  std::string not_json = (dir_ / "not.json").string();
  std::ofstream(not_json) << "{ nope";
  EXPECT_NE(error_of({good, not_json}).find(not_json + ": not valid JSON"), std::string::npos);
  std::string foreign = (dir_ / "foreign.json").string();
  std::ofstream(foreign) << R"({"schema": "something-else"})";
  EXPECT_NE(error_of({foreign}).find(foreign), std::string::npos);
  std::string bad_record = write("bad.json", {json(7)});
  std::string error = error_of({good, bad_record});
  EXPECT_NE(error.find(bad_record), std::string::npos) << error;
  std::string no_id = write("noid.json", {json{{"status", "ok"}}});
  error = error_of({no_id});
  EXPECT_NE(error.find(no_id + ": records[0]: not a record"), std::string::npos) << error;
  EXPECT_THROW(merge({}), MergeError);
}

}  // namespace
}  // namespace raylab
