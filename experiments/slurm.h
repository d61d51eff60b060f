// Sweeps on a Slurm cluster (`raylab slurm submit|status|resubmit`, experiments/README.md):
// a job array of N tasks, task K running shard K/N of the sweep into RESULTS.parts/K.json
// with --resume, and a merge job that waits for all of them (afterany) and then runs
// `raylab merge` over the parts it finds, `raylab report`, and `raylab slurm status`.
//
//   out/sweep.json            the merged results (written by the merge job)
//   out/sweep.parts/K.json    task K's shard (and its .images/, .refs/)
//   out/sweep.slurm/          array.sbatch, merge.sbatch, submissions.json, logs/
//
// The scripts are plain sbatch scripts, written before anything is submitted, so that they can
// be read and submitted by hand (`sbatch --array=2 out/sweep.slurm/array.sbatch`).
// submissions.json records every submission's job ids; status reads the tasks' states from
// squeue (which keeps finished jobs for MinJobAge), else sacct where accounting is on, else
// from the parts alone.
#pragma once

#include <functional>
#include <nlohmann/json.hpp>
#include <optional>
#include <string>
#include <vector>

#include "experiments/spec.h"

namespace raylab {

// Where this process runs, when it runs in a Slurm job (SLURM_JOB_ID is set):
// {"job_id", "array_job_id", "array_task_id", "node"} (job ids and the task id as numbers, null
// outside an array; node from SLURMD_NODENAME, else the host name). Null outside a job.
nlohmann::json slurm_placement_json();

struct SlurmPaths {
  std::string results;  // absolute
  std::string parts_dir, slurm_dir, logs_dir;
  std::string array_script, merge_script, submissions;
  std::string part(int task) const;  // parts_dir/K.json
};
// "out/sweep.json" -> out/sweep.parts/, out/sweep.slurm/..., all absolute.
SlurmPaths slurm_paths_for(const std::string& results_path);

struct SlurmJobOptions {
  std::string raylab;      // absolute path of the raylab binary the jobs run
  std::string spec_path;   // absolute
  std::string workdir;     // the jobs' working directory (--chdir): where submit was run
  std::string experiment;  // the spec's name, for the job names
  int shards = 1;
  bool gpu = false;  // the spec renders on CUDA variants: --gres=gpu:G on the array tasks
  int gpus_per_task = 1;
  std::string partition, time, account;
  std::vector<std::string> extra_sbatch;  // each the options of one #SBATCH line
};

// The job array: task K runs `raylab run SPEC --shard K/N -o PARTS/K.json --resume`
// (--devices all with more than one GPU per task).
std::string slurm_array_script(const SlurmPaths& paths, const SlurmJobOptions& options);
// The merge job (submitted with --dependency=afterany:<array>): merges the parts it finds,
// reports, and prints the status; exits non-zero when points are missing.
std::string slurm_merge_script(const SlurmPaths& paths, const SlurmJobOptions& options);

// "--qos=high --constraint h100" -> {"--qos=high", "--constraint h100"}: one #SBATCH line per
// option, a word that does not start with '-' being the value of the option before it.
// Throws std::invalid_argument for a quote or a value with no option before it.
std::vector<std::string> split_extra_sbatch(const std::string& text);

// A path that goes into an #SBATCH line: no whitespace, quotes, '%' (a filename pattern
// there) or backslash. Throws std::invalid_argument saying which character.
void check_sbatch_path(const std::string& path, const std::string& what);

// Whether any variant the spec renders with (points and references) runs on CUDA.
bool spec_uses_gpu(const ExperimentSpec& spec);

// What `sbatch --parsable` printed ("1234" or "1234;cluster") -> 1234; nullopt otherwise.
std::optional<long long> parse_sbatch_job_id(const std::string& output);

// One job or array task as squeue or sacct reports it.
struct SlurmJobState {
  long long job_id = 0;        // the task's own job id (squeue); 0 where unknown (sacct)
  long long array_job_id = 0;  // the array's id; the job's own id when not an array
  int array_task_id = -1;      // -1 when not an array task
  std::string state;           // PENDING, RUNNING, COMPLETED, CANCELLED, FAILED, TIMEOUT, ...
  std::string node;
};
// `squeue --noheader --array --states=all --format=%A|%F|%K|%T|%N` lines.
std::vector<SlurmJobState> parse_squeue(const std::string& text);
// `sacct --noheader --parsable2 --allocations --format=JobID,State,NodeList` lines
// ("7_2|CANCELLED by 0|node1"; a pending range "7_[3-5]" gives one entry per task).
std::vector<SlurmJobState> parse_sacct(const std::string& text);
// PENDING, RUNNING and the other states of a job that has not ended.
bool slurm_state_active(const std::string& state);

// A command's exit status (-1: it could not be started) and what it printed.
struct CommandOutput {
  int status = -1;
  std::string out, err;
};
using CommandRunner = std::function<CommandOutput(const std::vector<std::string>& argv)>;
// Runs argv (looked up on PATH) and waits for it; no shell.
CommandOutput run_command(const std::vector<std::string>& argv);

// RESULTS.slurm/submissions.json: the submit's settings and one entry per submission
// ({"date", "tasks", "array_job_id", "merge_job_id"}). Throws std::runtime_error naming the
// file when it exists but cannot be read; null when it does not exist.
nlohmann::json read_submissions(const SlurmPaths& paths);
void write_submissions(const SlurmPaths& paths, const nlohmann::json& document);

// "1-3" / "2,5" / "1-2,4" -> sorted task numbers within 1..shards. Throws
// std::invalid_argument.
std::vector<int> parse_task_list(const std::string& text, int shards);
// {1,2,3,5} -> "1-3,5", as sbatch --array takes it.
std::string format_task_list(const std::vector<int>& tasks);

struct SlurmTaskStatus {
  int task = 0;
  std::string state;         // Slurm's, or from the part where Slurm no longer knows the task
  std::string state_source;  // "squeue", "sacct", "results" or "none"
  std::string job;           // "7_2" (array job id _ task), empty when never submitted
  std::string node;
  size_t planned = 0, done = 0, failed = 0, missing = 0;  // points: ok, failed, not recorded
  bool part_exists = false, part_complete = false;
  bool active = false;  // pending or running: not to be resubmitted
  std::string note;     // e.g. why its part could not be read
};

struct SlurmStatus {
  std::string experiment;
  int shards = 0;
  size_t points = 0, done = 0, failed = 0, missing = 0;
  std::vector<SlurmTaskStatus> tasks;
  long long array_job_id = 0, merge_job_id = 0;  // of the latest submission
  std::string merge_state;                       // empty when unknown
  std::vector<int> failed_tasks;                 // not active, with points missing: to resubmit
  std::vector<std::string> warnings;
  nlohmann::json to_json() const;
};

// The status of a sweep submitted with `raylab slurm submit`; `run` runs squeue and sacct.
// Throws std::runtime_error when RESULTS.slurm/submissions.json is missing or unreadable.
SlurmStatus slurm_status(const std::string& results_path, const CommandRunner& run);

}  // namespace raylab
