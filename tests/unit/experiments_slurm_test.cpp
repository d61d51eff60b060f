// experiments/slurm.h without a Slurm: the scripts' shape, what squeue, sacct and sbatch print,
// task lists, where a record says it ran, and status from the parts alone (squeue and sacct
// answering nothing). The real Slurm is in tests/python/test_slurm.py.
#include "experiments/slurm.h"

#include <gtest/gtest.h>
#include <unistd.h>

#include <cstdlib>
#include <filesystem>
#include <fstream>

#include "experiments/results_writer.h"
#include "experiments/sweep.h"

namespace raylab {
namespace {

namespace fs = std::filesystem;
using nlohmann::json;

SlurmJobOptions options(bool gpu = false) {
  SlurmJobOptions o;
  o.raylab = "/opt/raylab/bin/raylab";
  o.spec_path = "/home/u/specs/sweep.json";
  o.workdir = "/home/u";
  o.experiment = "sweep";
  o.shards = 3;
  o.gpu = gpu;
  return o;
}

bool has_line(const std::string& text, const std::string& line) {
  return ("\n" + text).find("\n" + line + "\n") != std::string::npos;
}

TEST(SlurmScripts, PathsSitBesideTheResults) {
  SlurmPaths p = slurm_paths_for("/data/out/sweep.json");
  EXPECT_EQ(p.results, "/data/out/sweep.json");
  EXPECT_EQ(p.parts_dir, "/data/out/sweep.parts");
  EXPECT_EQ(p.part(2), "/data/out/sweep.parts/2.json");
  EXPECT_EQ(p.array_script, "/data/out/sweep.slurm/array.sbatch");
  EXPECT_EQ(p.merge_script, "/data/out/sweep.slurm/merge.sbatch");
  EXPECT_EQ(p.submissions, "/data/out/sweep.slurm/submissions.json");
  EXPECT_EQ(p.logs_dir, "/data/out/sweep.slurm/logs");
  EXPECT_TRUE(fs::path(slurm_paths_for("rel.json").results).is_absolute());
}

TEST(SlurmScripts, ArrayTaskKRunsShardKOfNAndResumes) {
  SlurmPaths p = slurm_paths_for("/data/out/sweep.json");
  SlurmJobOptions o = options();
  o.partition = "cpu";
  o.time = "01:00:00";
  o.account = "proj";
  o.extra_sbatch = {"--qos=high", "--constraint h100"};
  std::string s = slurm_array_script(p, o);
  EXPECT_EQ(s.rfind("#!/bin/bash\n", 0), 0u);
  for (const char* line :
       {"#SBATCH --job-name=raylab-sweep", "#SBATCH --array=1-3", "#SBATCH --ntasks=1",
        "#SBATCH --chdir=/home/u", "#SBATCH --partition=cpu", "#SBATCH --account=proj",
        "#SBATCH --time=01:00:00", "#SBATCH --qos=high", "#SBATCH --constraint h100",
        "#SBATCH --output=/data/out/sweep.slurm/logs/task-%a-%A.out",
        "exec '/opt/raylab/bin/raylab' run '/home/u/specs/sweep.json' --shard \"$task/3\" -o "
        "'/data/out/sweep.parts/'\"$task.json\" --resume \"$@\""})
    EXPECT_TRUE(has_line(s, line)) << line << "\n" << s;
  EXPECT_EQ(s.find("--gres"), std::string::npos) << "a CPU spec asks for no GPU";
  // Every #SBATCH line comes before the first command: sbatch stops reading them there.
  size_t last_directive = s.rfind("#SBATCH"), first_command = s.find("\nset -euo pipefail");
  EXPECT_LT(last_directive, first_command);

  SlurmJobOptions gpu = options(true);
  EXPECT_TRUE(has_line(slurm_array_script(p, gpu), "#SBATCH --gres=gpu:1"));
  EXPECT_EQ(slurm_array_script(p, gpu).find("--devices"), std::string::npos);
  gpu.gpus_per_task = 4;
  std::string four = slurm_array_script(p, gpu);
  EXPECT_TRUE(has_line(four, "#SBATCH --gres=gpu:4"));
  EXPECT_NE(four.find("--resume --devices all \"$@\""), std::string::npos) << four;
}

TEST(SlurmScripts, MergeJobMergesWhatItFindsReportsAndSaysTheStatus) {
  SlurmPaths p = slurm_paths_for("/data/out/sweep.json");
  std::string s = slurm_merge_script(p, options(true));
  for (const char* line :
       {"#SBATCH --job-name=raylab-sweep-merge", "#SBATCH --ntasks=1",
        "#SBATCH --output=/data/out/sweep.slurm/logs/merge-%j.out", "shards=3",
        "parts_dir='/data/out/sweep.parts'", "results='/data/out/sweep.json'",
        "elif \"$raylab\" merge \"${parts[@]}\" -o \"$results\"; then",
        "  \"$raylab\" report \"$results\" || echo \"raylab: the report failed\"",
        "exec \"$raylab\" slurm status \"$results\""})
    EXPECT_TRUE(has_line(s, line)) << line << "\n" << s;
  EXPECT_EQ(s.find("--gres"), std::string::npos) << "the merge job needs no GPU";
  EXPECT_EQ(s.find("--array"), std::string::npos);
}

TEST(SlurmScripts, ExtraOptionsAndPathsThatCannotGoIntoSbatchLines) {
  EXPECT_EQ(split_extra_sbatch("--qos=high  --constraint h100 -N 1"),
            (std::vector<std::string>{"--qos=high", "--constraint h100", "-N 1"}));
  EXPECT_TRUE(split_extra_sbatch("").empty());
  EXPECT_THROW(split_extra_sbatch("high --qos"), std::invalid_argument);
  EXPECT_THROW(split_extra_sbatch("--comment='a b'"), std::invalid_argument);
  EXPECT_NO_THROW(check_sbatch_path("/data/out-1/x_y.json", "results"));
  EXPECT_THROW(check_sbatch_path("/data/my out/x.json", "results"), std::invalid_argument);
  EXPECT_THROW(check_sbatch_path("/data/100%/x.json", "results"), std::invalid_argument);
}

TEST(SlurmScripts, GpuSpecsAreThoseWithCudaVariantsOrReferences) {
  auto spec = [](const std::string& axes, const std::string& refs) {
    return parse_spec(R"({"name": "g", "scenes": {"file": "x.json"}, "axes": {)" + axes +
                      R"(}, "references": )" + refs + "}");
  };
  EXPECT_FALSE(spec_uses_gpu(spec(R"("variant": ["cpu-omp", "reference"])", "true")));
  EXPECT_TRUE(spec_uses_gpu(spec(R"("variant": ["cpu-omp", "cuda-fixed"])", "false")));
  EXPECT_TRUE(spec_uses_gpu(
      spec(R"("variant": "cpu-omp")", R"({"converged": {"variant": "cuda-fixed"}})")));
  EXPECT_FALSE(spec_uses_gpu(spec(R"("variant": "cpu-omp")", R"({"variant": "cuda-fixed"})")))
      << "references are off: the reference variant renders nothing";
}

TEST(SlurmOutput, SbatchJobIds) {
  EXPECT_EQ(parse_sbatch_job_id("1234\n"), 1234);
  EXPECT_EQ(parse_sbatch_job_id("1234;cluster\n"), 1234);
  EXPECT_EQ(parse_sbatch_job_id("sbatch: warning: something\n77\n"), 77);
  EXPECT_EQ(parse_sbatch_job_id("sbatch: error: Batch job submission failed"), std::nullopt);
  EXPECT_EQ(parse_sbatch_job_id(""), std::nullopt);
}

TEST(SlurmOutput, SqueueAndSacctLines) {
  std::vector<SlurmJobState> q =
      parse_squeue("3|1|2|COMPLETED|vm\n1|1|3|CANCELLED|vm\n5|5|N/A|PENDING|\ngarbage\n");
  ASSERT_EQ(q.size(), 3u);
  EXPECT_EQ(q[0].job_id, 3);
  EXPECT_EQ(q[0].array_job_id, 1);
  EXPECT_EQ(q[0].array_task_id, 2);
  EXPECT_EQ(q[0].state, "COMPLETED");
  EXPECT_EQ(q[0].node, "vm");
  EXPECT_EQ(q[2].array_task_id, -1);
  EXPECT_EQ(q[2].array_job_id, 5);

  std::vector<SlurmJobState> a = parse_sacct(
      "7_1|COMPLETED|n1\n7_2|CANCELLED by 0|n2\n7.batch|CANCELLED|n2\n7_[3-4%2]|PENDING|None "
      "assigned\n8|RUNNING|n1\n");
  ASSERT_EQ(a.size(), 5u);
  EXPECT_EQ(a[1].array_job_id, 7);
  EXPECT_EQ(a[1].array_task_id, 2);
  EXPECT_EQ(a[1].state, "CANCELLED");
  EXPECT_EQ(a[2].array_task_id, 3);
  EXPECT_EQ(a[3].array_task_id, 4);
  EXPECT_EQ(a[3].node, "");
  EXPECT_EQ(a[4].array_job_id, 8);
  EXPECT_EQ(a[4].array_task_id, -1);

  EXPECT_TRUE(slurm_state_active("PENDING"));
  EXPECT_TRUE(slurm_state_active("RUNNING"));
  EXPECT_FALSE(slurm_state_active("CANCELLED"));
  EXPECT_FALSE(slurm_state_active("NODE_FAIL"));
}

TEST(SlurmOutput, TaskLists) {
  EXPECT_EQ(parse_task_list("2", 3), (std::vector<int>{2}));
  EXPECT_EQ(parse_task_list("3,1-2", 5), (std::vector<int>{1, 2, 3}));
  EXPECT_THROW(parse_task_list("4", 3), std::invalid_argument);
  EXPECT_THROW(parse_task_list("0", 3), std::invalid_argument);
  EXPECT_THROW(parse_task_list("3-1", 3), std::invalid_argument);
  EXPECT_THROW(parse_task_list("a", 3), std::invalid_argument);
  EXPECT_EQ(format_task_list({1, 2, 3, 5, 7, 8}), "1-3,5,7-8");
  EXPECT_EQ(format_task_list({4}), "4");
}

TEST(SlurmPlacement, FromTheJobsEnvironmentOnly) {
  ::unsetenv("SLURM_JOB_ID");
  EXPECT_TRUE(slurm_placement_json().is_null());
  ::setenv("SLURM_JOB_ID", "42", 1);
  ::setenv("SLURM_ARRAY_JOB_ID", "40", 1);
  ::setenv("SLURM_ARRAY_TASK_ID", "3", 1);
  ::setenv("SLURMD_NODENAME", "gpu-node-7", 1);
  EXPECT_EQ(
      slurm_placement_json(),
      json({{"job_id", 42}, {"array_job_id", 40}, {"array_task_id", 3}, {"node", "gpu-node-7"}}));
  ::unsetenv("SLURM_ARRAY_JOB_ID");
  ::unsetenv("SLURM_ARRAY_TASK_ID");
  EXPECT_TRUE(slurm_placement_json()["array_task_id"].is_null());
  for (const char* v : {"SLURM_JOB_ID", "SLURMD_NODENAME"}) ::unsetenv(v);
}

// No Slurm answers: each task's state comes from its part, and the points from the spec.
TEST(SlurmStatusTest, FromThePartsWhereSlurmKnowsNothing) {
  fs::path dir = fs::temp_directory_path() / ("raylab_slurm_status_" + std::to_string(::getpid()));
  fs::remove_all(dir);
  fs::create_directories(dir);
  const std::string spec_text =
      R"({"name": "s", "scenes": {"generator": "paper-random", "spheres": [1, 2, 3, 4, 5]},
          "axes": {"variant": "cpu-omp"}})";
  std::ofstream(dir / "spec.json") << spec_text;
  ExperimentSpec spec = parse_spec(spec_text);
  std::vector<Point> points = expand_sweep(spec);  // 5: tasks of 2 shards get 3 and 2
  SlurmPaths paths = slurm_paths_for((dir / "r.json").string());
  write_submissions(
      paths, {{"experiment", "s"},
              {"spec_path", (dir / "spec.json").string()},
              {"spec_sha256", spec.sha256},
              {"shards", 2},
              {"submissions", {{{"tasks", "1-2"}, {"array_job_id", 9}, {"merge_job_id", 10}}}}});
  fs::create_directories(paths.parts_dir);
  {
    json header = {{"schema", "raylab-results"},
                   {"experiment", {{"name", "s"}, {"spec_sha256", spec.sha256}}}};
    ResultsWriter task1(paths.part(1), header);
    task1.append({{"id", points[0].id}, {"status", "ok"}});
    task1.append({{"id", points[2].id}, {"status", "failed"}});
    // killed before its last point: only the .jsonl is left
  }
  std::vector<std::vector<std::string>> asked;
  CommandRunner nothing = [&](const std::vector<std::string>& argv) {
    asked.push_back(argv);
    return CommandOutput{1, "", "slurm_load_jobs error: Unable to contact slurm controller"};
  };
  SlurmStatus st = slurm_status(paths.results, nothing);
  EXPECT_EQ(st.points, 5u);
  ASSERT_EQ(st.tasks.size(), 2u);
  EXPECT_EQ(st.tasks[0].state, "interrupted");
  EXPECT_EQ(st.tasks[0].state_source, "results");
  EXPECT_EQ(st.tasks[0].job, "9_1");
  EXPECT_EQ(st.tasks[0].planned, 3u);
  EXPECT_EQ(st.tasks[0].done, 1u);
  EXPECT_EQ(st.tasks[0].failed, 1u);
  EXPECT_EQ(st.tasks[0].missing, 1u);
  EXPECT_EQ(st.tasks[1].state, "no results");
  EXPECT_EQ(st.tasks[1].missing, 2u);
  EXPECT_EQ(st.failed_tasks, (std::vector<int>{1, 2}));
  EXPECT_EQ(st.missing, 3u);
  EXPECT_FALSE(st.warnings.empty());  // squeue failed
  ASSERT_FALSE(asked.empty());
  EXPECT_EQ(asked[0][0], "squeue");

  // squeue knows task 2 is running: it is not to be resubmitted.
  CommandRunner running = [](const std::vector<std::string>& argv) {
    if (argv[0] == "squeue") return CommandOutput{0, "11|9|2|RUNNING|n1\n10|10|N/A|PENDING|\n", ""};
    return CommandOutput{1, "", "Slurm accounting storage is disabled"};
  };
  st = slurm_status(paths.results, running);
  EXPECT_EQ(st.tasks[1].state, "RUNNING");
  EXPECT_EQ(st.tasks[1].state_source, "squeue");
  EXPECT_EQ(st.tasks[1].node, "n1");
  EXPECT_TRUE(st.tasks[1].active);
  EXPECT_EQ(st.failed_tasks, (std::vector<int>{1}));
  EXPECT_EQ(st.merge_state, "PENDING");
  fs::remove_all(dir);
}

}  // namespace
}  // namespace raylab
