// `raylab run --devices`, `--shard` and `raylab merge` end to end on the CPU. There is no GPU
// here, so the CPU stands in for two (RAYLAB_TEST_CPU_STANDS_IN_FOR_GPU=1, coordinator.h): the
// two device workers are real processes taking CPU points from the one queue, which is what is
// tested. A worker is killed on a chosen point with RAYLAB_TEST_WORKER_KILL_ON.
#include <gtest/gtest.h>
#include <signal.h>

#include <algorithm>
#include <filesystem>
#include <fstream>
#include <map>
#include <set>
#include <thread>

#include "experiments/results_writer.h"
#include "tests/support/raylab_process.h"

namespace raylab {
namespace {

namespace fs = std::filesystem;
using nlohmann::json;

const std::map<std::string, std::string> kStandIn = {{"RAYLAB_TEST_CPU_STANDS_IN_FOR_GPU", "1"}};

// 8 points: 2 variants x 2 sphere counts x 2 spp, tiny images; min_time_s makes each point last
// long enough for both workers to take some.
std::string tiny_spec(double min_time_s) {
  return R"({
    "name": "tiny-workers",
    "scenes": [{"generator": "paper-random", "name": "tiny", "spheres": [10, 20]}],
    "axes": {"variant": ["cpu-baseline", "cpu-omp"], "resolution": "32x18", "spp": [1, 2],
             "depth": 3},
    "repetitions": {"warmup_runs": 1, "min_runs": 2, "max_runs": 50, "min_time_s": )" +
         std::to_string(min_time_s) + R"(, "target_rel_noise": 0.5, "max_time_s": 30},
    "references": {"same_seed": true, "converged": {"spp": 8}}
  })";
}

const std::string kKilledPoint =
    "scene=tiny;spheres=20;variant=cpu-omp;width=32;height=18;spp=1;depth=3;seed=1";

json read_document(const std::string& path) {
  std::ifstream in(path);
  return json::parse(in);
}

class WorkersTest : public testing::RaylabProcessTest {
 protected:
  // The whole sweep in one process: what every other way of running it must give.
  std::multiset<std::string> single_process_ids(const std::string& spec) {
    std::string whole = (dir_ / "whole.json").string();
    EXPECT_EQ(run({"run", spec, "-o", whole}), 0) << log();
    return ids(read_results(whole).records);
  }
};

TEST_F(WorkersTest, TwoWorkersRunTheSameSweepAsOneProcess) {
  std::string spec = write_spec("tiny.json", tiny_spec(0.1));
  std::multiset<std::string> expected = single_process_ids(spec);
  ASSERT_EQ(expected.size(), 8u);

  std::string results = (dir_ / "w.json").string();
  ASSERT_EQ(run({"run", spec, "-o", results, "--devices", "0,1"}, kStandIn), 0) << log();
  json doc = read_document(results);
  EXPECT_EQ(doc["complete"], true);
  ResultsFile f = read_results(results);
  EXPECT_EQ(ids(f.records), expected);
  const json& workers = doc["environment"]["workers"];
  EXPECT_EQ(workers["cpu_stands_in_for_gpu"], true);
  EXPECT_EQ(workers["host_worker"], false);
  ASSERT_EQ(workers["devices"].size(), 2u);
  EXPECT_EQ(workers["devices"][1]["index"], 1);
  EXPECT_EQ(workers["devices"][1]["cuda_visible_devices"], "1");

  std::map<int, std::set<int>> pids_by_device;
  for (const json& r : f.records) {
    SCOPED_TRACE(r["id"].get<std::string>());
    EXPECT_EQ(r["status"], "ok") << r["error"];
    const json& w = r["worker"];
    ASSERT_TRUE(w.is_object());
    EXPECT_EQ(w["kind"], "gpu");
    EXPECT_EQ(w["stand_in"], true);
    ASSERT_TRUE(w["device_index"].is_number_integer());
    int device = w["device_index"];
    EXPECT_EQ(w["cuda_visible_devices"], std::to_string(device));
    EXPECT_TRUE(w["gpu_name"].is_null());  // no GPU behind the stand-in
    ASSERT_TRUE(w["pid"].is_number_integer());
    pids_by_device[device].insert(w["pid"].get<int>());
  }
  // Both workers took points from the one queue, each in one process of its own.
  ASSERT_EQ(pids_by_device.size(), 2u) << log();
  EXPECT_EQ(pids_by_device[0].size(), 1u);
  EXPECT_EQ(pids_by_device[1].size(), 1u);
  EXPECT_NE(*pids_by_device[0].begin(), *pids_by_device[1].begin());
  EXPECT_NE(log().find(" on GPU 1 "), std::string::npos) << log();
}

TEST_F(WorkersTest, AnInterleavedGroupRunsOnOneWorkerInTurns) {
  // repetitions.interleave with two workers: each setting's variants go to one worker as a
  // group and take their frames in turns there; the sweep is the one-process sweep.
  std::string spec = write_spec("i.json", R"({"name": "interleave-workers",
    "scenes": [{"generator": "paper-random", "name": "tiny", "spheres": [10, 20]}],
    "axes": {"variant": ["cpu-baseline", "cpu-omp"], "resolution": "32x18", "spp": [1, 2],
             "depth": 3},
    "repetitions": {"warmup_runs": 1, "min_runs": 3, "max_runs": 3, "min_time_s": 0,
                    "target_rel_noise": 1, "max_time_s": 30, "interleave": true},
    "references": false})");
  std::multiset<std::string> expected = single_process_ids(spec);
  ASSERT_EQ(expected.size(), 8u);
  std::string results = (dir_ / "iw.json").string();
  ASSERT_EQ(run({"run", spec, "-o", results, "--devices", "0,1"}, kStandIn), 0) << log();
  ResultsFile f = read_results(results);
  EXPECT_EQ(ids(f.records), expected);
  // Per setting: the worker's pid and the frames' starts with their variant.
  std::map<std::string, std::set<int>> pids;
  std::map<std::string, std::vector<std::pair<double, std::string>>> starts;
  for (const json& r : f.records) {
    SCOPED_TRACE(r["id"].get<std::string>());
    ASSERT_EQ(r["status"], "ok") << r["error"];
    const std::string variant = r["params"]["variant"];
    std::string setting = r["id"].get<std::string>();
    setting.replace(setting.find("variant=" + variant), 8 + variant.size(), "variant=*");
    pids[setting].insert(r["worker"]["pid"].get<int>());
    EXPECT_EQ(r["timing"]["interleaved_with"].size(), 1u);
    for (double t : r["timing"]["run_start_s"].get<std::vector<double>>())
      starts[setting].push_back({t, variant});
  }
  ASSERT_EQ(starts.size(), 4u);
  for (auto& [setting, frames] : starts) {
    SCOPED_TRACE(setting);
    EXPECT_EQ(pids[setting].size(), 1u) << "a group ran on more than one worker";
    std::sort(frames.begin(), frames.end());
    ASSERT_EQ(frames.size(), 6u);
    for (size_t k = 1; k < 3; ++k)
      for (size_t v = 0; v < 2; ++v) EXPECT_EQ(frames[2 * k + v].second, frames[v].second);
  }
}

TEST_F(WorkersTest, AKilledWorkerLosesOnlyItsPointWhichResumeRetries) {
  std::string spec = write_spec("tiny.json", tiny_spec(0.02));
  std::string results = (dir_ / "k.json").string();
  auto env = kStandIn;
  env["RAYLAB_TEST_WORKER_KILL_ON"] = kKilledPoint;
  ASSERT_EQ(run({"run", spec, "-o", results, "--devices", "0,1"}, env), 0) << log();
  EXPECT_NE(log().find("starting a new one"), std::string::npos) << log();
  ResultsFile f = read_results(results);
  EXPECT_TRUE(f.complete);  // every point has its record; the failed one is data
  ASSERT_EQ(f.records.size(), 8u);
  std::map<std::string, json> before;
  for (const json& r : f.records) {
    SCOPED_TRACE(r["id"].get<std::string>());
    before[r["id"]] = r;
    if (r["id"] != kKilledPoint) {
      EXPECT_EQ(r["status"], "ok") << r["error"];
      continue;
    }
    EXPECT_EQ(r["status"], "failed");
    std::string error = r["error"];
    EXPECT_NE(error.find("worker for GPU "), std::string::npos) << error;
    EXPECT_NE(error.find("was killed by signal 9"), std::string::npos) << error;
    EXPECT_NE(error.find("while running this point"), std::string::npos) << error;
    EXPECT_EQ(r["params"]["variant"], "cpu-omp");
    EXPECT_EQ(r["device"], "cpu");
    EXPECT_TRUE(r["timing"].is_null());
    EXPECT_TRUE(r["worker"]["pid"].is_number_integer());
  }

  // Resumed with the failed point retried (and nothing killed this time), it completes; the
  // other records are kept as they were.
  clear_log();
  ASSERT_EQ(
      run({"run", spec, "-o", results, "--devices", "0,1", "--resume", "--retry-failed"}, kStandIn),
      0)
      << log();
  EXPECT_NE(log().find("1 points run (0 failed), 7 kept from before"), std::string::npos) << log();
  ResultsFile done = read_results(results);
  EXPECT_TRUE(done.complete);
  ASSERT_EQ(done.records.size(), 8u);
  for (const json& r : done.records) {
    SCOPED_TRACE(r["id"].get<std::string>());
    EXPECT_EQ(r["status"], "ok") << r["error"];
    if (r["id"] != kKilledPoint) {
      EXPECT_EQ(r, before[r["id"]]);
    }
  }
  ASSERT_EQ(done.header["environment"]["resumed"].size(), 1u);
  EXPECT_TRUE(done.header["environment"]["resumed"][0].contains("workers"));
}

TEST_F(WorkersTest, CoordinatorKilledWithSigkillThenResumed) {
  std::string spec = write_spec("tiny.json", tiny_spec(0.25));
  std::string results = (dir_ / "c.json").string();
  pid_t pid = start({"run", spec, "-o", results, "--devices", "0,1"}, kStandIn);
  ASSERT_TRUE(wait_for_lines(jsonl_path_for(results), 1 + 3, pid)) << log();
  ::kill(pid, SIGKILL);
  EXPECT_EQ(wait_exit(pid), 128 + SIGKILL);

  ResultsFile partial = read_results(results);
  EXPECT_TRUE(partial.from_jsonl);
  ASSERT_GE(partial.records.size(), 3u);
  ASSERT_LT(partial.records.size(), 8u);
  // The workers die with their coordinator (PR_SET_PDEATHSIG): none is left running a point.
  std::set<int> worker_pids;
  for (const json& r : partial.records) worker_pids.insert(r["worker"]["pid"].get<int>());
  for (int w : worker_pids) {
    bool gone = false;
    for (int i = 0; i < 500 && !gone; ++i) {
      gone = ::kill(w, 0) != 0;
      if (!gone) std::this_thread::sleep_for(std::chrono::milliseconds(10));
    }
    EXPECT_TRUE(gone) << "worker " << w << " outlived its coordinator";
  }

  ASSERT_EQ(run({"run", spec, "-o", results, "--devices", "0,1", "--resume"}, kStandIn), 0)
      << log();
  ResultsFile done = read_results(results);
  EXPECT_TRUE(done.complete);
  std::multiset<std::string> got = ids(done.records);
  EXPECT_EQ(got.size(), 8u);
  for (const std::string& id : got) EXPECT_EQ(got.count(id), 1u) << id;
}

TEST_F(WorkersTest, SigintStopsTheWorkersAndTheRunResumes) {
  std::string spec = write_spec("tiny.json", tiny_spec(0.25));
  std::string results = (dir_ / "i.json").string();
  pid_t pid = start({"run", spec, "-o", results, "--devices", "0,1"}, kStandIn);
  ASSERT_TRUE(wait_for_lines(jsonl_path_for(results), 1 + 2, pid)) << log();
  ::kill(pid, SIGINT);
  EXPECT_EQ(wait_exit(pid), 130) << log();
  ResultsFile stopped = read_results(results);
  EXPECT_FALSE(stopped.from_jsonl);  // closed into the document
  EXPECT_FALSE(stopped.complete);
  EXPECT_LT(stopped.records.size(), 8u);
  for (const json& r : stopped.records) EXPECT_EQ(r["status"], "ok") << r["error"];
  ASSERT_EQ(run({"run", spec, "-o", results, "--devices", "0,1", "--resume"}, kStandIn), 0)
      << log();
  EXPECT_EQ(read_results(results).records.size(), 8u);
}

TEST_F(WorkersTest, ShardsCoverTheSweepAndMergeIntoIt) {
  std::string spec = write_spec("tiny.json", tiny_spec(0));
  std::multiset<std::string> expected = single_process_ids(spec);
  std::vector<std::string> parts;
  std::multiset<std::string> union_ids;
  for (int k = 1; k <= 3; ++k) {
    std::string part = (dir_ / ("part" + std::to_string(k) + ".json")).string();
    std::string shard = std::to_string(k) + "/3";
    // One shard on workers: a part is a part however it was run.
    std::vector<std::string> args = {"run", spec, "-o", part, "--shard", shard};
    if (k == 2) args.insert(args.end(), {"--devices", "0,1"});
    ASSERT_EQ(run(args, kStandIn), 0) << log();
    json doc = read_document(part);
    EXPECT_EQ(doc["experiment"]["shard"], (json{{"index", k}, {"count", 3}}));
    for (const json& r : doc["records"]) union_ids.insert(r["id"].get<std::string>());
    parts.push_back(part);
  }
  EXPECT_EQ(union_ids, expected);  // no gaps, no overlaps

  // A shard resumed as another shard is refused.
  EXPECT_EQ(run({"run", spec, "-o", parts[0], "--resume", "--shard", "2/3"}), 2);
  EXPECT_NE(log().find("was started as shard 1/3; resume it with --shard 1/3"), std::string::npos)
      << log();

  std::string all = (dir_ / "merged" / "all.json").string();
  clear_log();
  ASSERT_EQ(run({"merge", parts[2], parts[0], parts[1], "-o", all}), 0) << log();
  EXPECT_NE(log().find("merged 3 file(s): 8 records (0 failed), complete"), std::string::npos)
      << log();
  json merged = read_document(all);
  EXPECT_EQ(merged["complete"], true);
  EXPECT_EQ(merged["merged"]["inputs"].size(), 3u);
  std::vector<std::string> merged_ids, whole_ids;
  for (const json& r : merged["records"]) merged_ids.push_back(r["id"]);
  json whole = read_document((dir_ / "whole.json").string());
  for (const json& r : whole["records"]) whole_ids.push_back(r["id"]);
  EXPECT_EQ(merged_ids, whole_ids);  // the same points, in the same order

  // Two of three shards: merged, but not complete, and it says which is missing.
  clear_log();
  ASSERT_EQ(run({"merge", parts[0], parts[1], "-o", (dir_ / "two.json").string()}), 0) << log();
  EXPECT_NE(log().find("shards missing: 3/3"), std::string::npos) << log();
  EXPECT_EQ(read_document((dir_ / "two.json").string())["complete"], false);
}

TEST_F(WorkersTest, MergeRefusesOtherBuildsAndBadFilesWithExit2) {
  std::string spec = write_spec("tiny.json", tiny_spec(0));
  std::string a = (dir_ / "a.json").string(), b = (dir_ / "b.json").string();
  ASSERT_EQ(run({"run", spec, "-o", a, "--shard", "1/2"}), 0) << log();
  ASSERT_EQ(run({"run", spec, "-o", b, "--shard", "2/2"}), 0) << log();
  // b as if built from another commit.
  json doc = read_document(b);
  doc["environment"]["build"]["git_commit"] = "0123456789ab";
  std::string other = (dir_ / "other-build.json").string();
  std::ofstream(other) << doc.dump();
  std::string out = (dir_ / "all.json").string();
  clear_log();
  EXPECT_EQ(run({"merge", a, other, "-o", out}), 2);
  EXPECT_NE(log().find("cannot merge"), std::string::npos) << log();
  EXPECT_NE(log().find("0123456789ab in " + other), std::string::npos) << log();
  EXPECT_FALSE(fs::exists(out));
  ASSERT_EQ(run({"merge", a, other, "-o", out, "--force"}), 0) << log();
  EXPECT_EQ(read_document(out)["merged"]["mismatches"].size(), 1u);
  ASSERT_EQ(run({"merge", a, other, "-o", out, "--allow-mismatch"}), 0) << log();

  // Another spec (its hash differs) is refused too.
  doc = read_document(b);
  doc["experiment"]["spec_sha256"] = std::string(64, '0');
  std::ofstream(other) << doc.dump();
  clear_log();
  EXPECT_EQ(run({"merge", a, other, "-o", out}), 2);
  EXPECT_NE(log().find("experiment.spec_sha256"), std::string::npos) << log();

  // The same shard twice: duplicates, refused unless a policy picks one.
  EXPECT_EQ(run({"merge", a, a, "-o", out}), 2);
  ASSERT_EQ(run({"merge", a, a, "-o", out, "--duplicates", "first"}), 0) << log();
  EXPECT_EQ(run({"merge", a, b, "-o", out, "--duplicates", "newest"}), 2);

  // Malformed input: exit 2 naming the file; the output is one of the inputs: exit 2.
  std::string bad = (dir_ / "bad.json").string();
  std::ofstream(bad) << "{\"schema\": \"raylab-results\", \"records\": [";
  clear_log();
  EXPECT_EQ(run({"merge", a, bad, "-o", out}), 2);
  EXPECT_NE(log().find(bad), std::string::npos) << log();
  EXPECT_EQ(run({"merge", a, b, "-o", a}), 2);
}

TEST_F(WorkersTest, DevicesNeedAGpuUnlessTheCpuStandsIn) {
  std::string spec = write_spec("tiny.json", tiny_spec(0));
  std::string out = (dir_ / "d.json").string();
  std::map<std::string, std::string> no_stand_in = {{"RAYLAB_TEST_CPU_STANDS_IN_FOR_GPU", ""}};
  EXPECT_EQ(run({"run", spec, "-o", out, "--devices", "0"}, no_stand_in), 2);
  EXPECT_NE(log().find("--devices 0: there is no device 0"), std::string::npos) << log();
  EXPECT_EQ(run({"run", spec, "-o", out, "--devices", "all"}, no_stand_in), 2);
  EXPECT_NE(log().find("--devices all: no GPU to run on"), std::string::npos) << log();
  EXPECT_EQ(run({"run", spec, "-o", out, "--devices", "all"}, kStandIn), 2);
  EXPECT_EQ(run({"run", spec, "-o", out, "--devices", "0,x"}, kStandIn), 2);
  EXPECT_EQ(run({"run", spec, "-o", out, "--shard", "4/3"}), 2);
  EXPECT_FALSE(fs::exists(out));
  EXPECT_FALSE(fs::exists(jsonl_path_for(out)));
}

// The worker's side of the protocol, spoken to directly: ready, one record per id, exit 0 at
// the end of input; a spec that is not the coordinator's is refused.
TEST_F(WorkersTest, WorkerProtocol) {
  std::string spec = write_spec("tiny.json", tiny_spec(0));
  std::string ids_file = (dir_ / "ids.txt").string();
  std::ofstream(ids_file) << kKilledPoint << "\n"
                          << "scene=tiny;spheres=10;variant=cpu-baseline;width=32;height=18;spp=1;"
                             "depth=3;seed=1\n";
  std::string replies = (dir_ / "replies.txt").string();
  std::string results = (dir_ / "p.json").string();
  pid_t pid = start({"run", spec, "-o", results, "--worker"}, {}, ids_file, replies);
  ASSERT_EQ(wait_exit(pid), 0) << log();
  std::ifstream in(replies);
  std::vector<json> messages;
  for (std::string line; std::getline(in, line);) messages.push_back(json::parse(line));
  std::vector<json> records;
  ASSERT_FALSE(messages.empty());
  ASSERT_TRUE(messages[0].contains("ready"));
  EXPECT_TRUE(messages[0]["ready"]["pid"].is_number_integer());
  for (const json& m : messages) {
    if (m.contains("record")) {
      records.push_back(m["record"]);
    } else {
      EXPECT_TRUE(m.contains("ready") || m.contains("note")) << m.dump();
    }
  }
  ASSERT_EQ(records.size(), 2u);
  EXPECT_EQ(records[0]["id"], kKilledPoint);
  EXPECT_EQ(records[0]["status"], "ok") << records[0]["error"];
  EXPECT_FALSE(records[0].contains("worker"));  // the coordinator adds it
  EXPECT_FALSE(results_exist(results));         // only the coordinator writes results

  pid = start({"run", spec, "-o", results, "--worker", "--worker-spec-sha256", "not-it"}, {},
              ids_file, replies);
  EXPECT_EQ(wait_exit(pid), 1);
  std::ifstream refused(replies);
  json fatal = json::parse(refused);
  EXPECT_NE(fatal.value("fatal", "").find("changed after the run started"), std::string::npos)
      << fatal.dump();
}

}  // namespace
}  // namespace raylab
