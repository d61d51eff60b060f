// raylab slurm submit|status|resubmit: a sweep on a Slurm cluster as a job array of shards
// and a merge job (experiments/slurm.h). Exit: 0 done, 1 Slurm refused or failed (status: points
// are missing), 2 bad usage or a bad spec, refused before anything is submitted.
#include <sys/stat.h>

#include <cstdio>
#include <filesystem>
#include <memory>
#include <string>
#include <vector>

#include "cli/command.h"
#include "experiments/environment.h"
#include "experiments/results_writer.h"
#include "experiments/slurm.h"
#include "experiments/spec.h"
#include "experiments/sweep.h"
#include "experiments/worker_process.h"
#include "renderers/registry.h"

namespace raylab::cli {
namespace {

namespace fs = std::filesystem;
using nlohmann::json;

struct SubmitArgs {
  std::string spec_path, results_path;
  int shards = 0;
  std::string partition, time, account, extra_sbatch;
  int gpus_per_task = 1;
  bool resume = false, force = false, dry_run = false;
};

struct StatusArgs {
  std::string results_path;
  bool json = false;
};

struct ResubmitArgs {
  std::string results_path, tasks;
  bool retry_failed = false, dry_run = false;
};

// A value that goes into an #SBATCH line as it is.
std::string sbatch_value(const std::string& text, const std::string& option) {
  for (char c : text)
    if (std::isspace(static_cast<unsigned char>(c)) || c == '\'' || c == '"' || c == '\\')
      throw UsageError("slurm: " + option + " '" + text + "': no spaces, quotes or backslashes");
  return text;
}

void write_script(const std::string& path, const std::string& text) {
  write_file_atomically(path, text);
  ::chmod(path.c_str(), 0755);
}

std::string join(const std::vector<std::string>& argv) {
  std::string out;
  for (const std::string& a : argv) out += (out.empty() ? "" : " ") + a;
  return out;
}

// Runs `sbatch --parsable ...` and returns the job id; throws (exit 1) with sbatch's words.
long long sbatch(const std::vector<std::string>& args) {
  std::vector<std::string> argv = {"sbatch", "--parsable"};
  argv.insert(argv.end(), args.begin(), args.end());
  CommandOutput r = run_command(argv);
  std::optional<long long> id = r.status == 0 ? parse_sbatch_job_id(r.out) : std::nullopt;
  if (!id) {
    std::string why = r.err.empty() ? r.out : r.err;
    while (!why.empty() && (why.back() == '\n' || why.back() == ' ')) why.pop_back();
    if (r.status == 127 || r.status < 0)
      why += " (is this a Slurm login node? scripts/slurm-local.sh starts a local Slurm)";
    throw std::runtime_error(join(argv) + " failed: " + (why.empty() ? "no job id" : why));
  }
  return *id;
}

// The array (all tasks, or `tasks`) and the merge job after it; returns the submission entry.
json submit_jobs(const SlurmPaths& paths, const std::string& tasks,
                 const std::vector<std::string>& raylab_args) {
  std::vector<std::string> array_args = {"--array=" + tasks, paths.array_script};
  array_args.insert(array_args.end(), raylab_args.begin(), raylab_args.end());
  long long array = sbatch(array_args);
  json entry = {{"date", utc_now_iso()},
                {"tasks", tasks},
                {"array_job_id", array},
                {"merge_job_id", nullptr},
                {"raylab_run_args", raylab_args}};
  try {
    entry["merge_job_id"] =
        sbatch({"--dependency=afterany:" + std::to_string(array), paths.merge_script});
  } catch (const std::exception& e) {
    // The array runs; say how to merge after it, and keep its id for status.
    json subs = read_submissions(paths);
    subs["submissions"].push_back(entry);
    write_submissions(paths, subs);
    throw std::runtime_error(std::string(e.what()) + "\narray job " + std::to_string(array) +
                             " was submitted; submit the merge job by hand: sbatch "
                             "--dependency=afterany:" +
                             std::to_string(array) + " " + paths.merge_script);
  }
  return entry;
}

void print_submitted(const json& entry, const std::string& results_path) {
  std::printf("submitted array job %lld (tasks %s) and merge job %lld (after them: afterany)\n",
              entry["array_job_id"].get<long long>(), entry["tasks"].get<std::string>().c_str(),
              entry["merge_job_id"].get<long long>());
  std::printf("follow with: raylab slurm status %s\n", results_path.c_str());
}

void submit_command(const SubmitArgs& args) {
  ExperimentSpec spec;
  std::vector<Point> points;
  try {
    spec = load_spec_file(args.spec_path);
    check_variant_names(spec);
    points = expand_sweep(spec);
  } catch (const SpecError& e) {
    throw UsageError(e.what());
  }
  if (points.empty()) throw UsageError(args.spec_path + ": no points (its filters leave none)");
  if (args.shards < 1) throw UsageError("slurm submit: --shards must be at least 1");
  if (args.gpus_per_task < 1) throw UsageError("slurm submit: --gpus-per-task must be at least 1");
  if (size_t(args.shards) > points.size())
    std::fprintf(stderr,
                 "raylab: warning: %d shards for %zu points: %zu task(s) will have no point\n",
                 args.shards, points.size(), size_t(args.shards) - points.size());
  for (const std::string& v : spec.axes.variants)
    if (!Registry::instance().find(v))
      std::fprintf(stderr,
                   "raylab: warning: variant '%s' is not in this build, which the tasks run: "
                   "its points will be recorded as failed\n",
                   v.c_str());

  SlurmPaths paths = slurm_paths_for(args.results_path);
  SlurmJobOptions job;
  job.raylab = current_executable();
  job.spec_path = fs::absolute(args.spec_path).lexically_normal().string();
  job.workdir = fs::current_path().string();
  job.experiment = spec.name;
  job.shards = args.shards;
  job.gpu = spec_uses_gpu(spec);
  job.gpus_per_task = args.gpus_per_task;
  job.partition = sbatch_value(args.partition, "--partition");
  job.time = sbatch_value(args.time, "--time");
  job.account = sbatch_value(args.account, "--account");
  try {
    job.extra_sbatch = split_extra_sbatch(args.extra_sbatch);
    check_sbatch_path(paths.results, "the results file");
    check_sbatch_path(job.workdir, "the working directory");
    check_sbatch_path(job.spec_path, "the spec");
    check_sbatch_path(job.raylab, "the raylab binary");
  } catch (const std::invalid_argument& e) {
    throw UsageError(std::string("slurm submit: ") + e.what());
  }

  json previous = read_submissions(paths);
  const bool exists =
      results_exist(paths.results) || fs::exists(paths.parts_dir) || !previous.is_null();
  if (args.resume && args.force)
    throw UsageError("slurm submit: --resume and --force exclude each other");
  if (!args.dry_run && exists) {
    if (!args.resume && !args.force)
      throw UsageError(paths.results + ", its parts (" + paths.parts_dir +
                       ") or its submissions exist: pass --resume to keep the parts (the tasks "
                       "resume them) or --force to start over");
    if (args.resume && !previous.is_null() && previous["shards"].get<int>() != args.shards)
      throw UsageError("slurm submit --resume: the parts were submitted as " +
                       std::to_string(previous["shards"].get<int>()) +
                       " shards; resume them with --shards " +
                       std::to_string(previous["shards"].get<int>()));
    if (!previous.is_null()) {
      // Two tasks writing one part would corrupt it, and --force would pull it from under a
      // running one: the earlier tasks must have ended.
      SlurmStatus st;
      try {
        st = slurm_status(args.results_path, run_command);
      } catch (const std::runtime_error&) {
        // no usable spec or submissions: nothing to tell
      }
      for (const SlurmTaskStatus& t : st.tasks)
        if (t.active)
          throw UsageError("slurm submit: task " + std::to_string(t.task) + " is " + t.state +
                           " (job " + t.job + "): wait for it to end, or scancel it first");
    }
    if (args.force) {
      fs::remove(paths.results);
      fs::remove(jsonl_path_for(paths.results));
      fs::remove_all(paths.parts_dir);
      fs::remove_all(paths.slurm_dir);
      previous = nullptr;
    }
  }

  fs::create_directories(paths.logs_dir);
  const std::string array_text = slurm_array_script(paths, job);
  const std::string merge_text = slurm_merge_script(paths, job);
  write_script(paths.array_script, array_text);
  write_script(paths.merge_script, merge_text);
  const std::string all_tasks = "1-" + std::to_string(args.shards);

  std::printf("%s: %zu points in %d tasks (task K runs shard K/%d)%s\n", spec.name.c_str(),
              points.size(), args.shards, args.shards,
              job.gpu ? (", " + std::to_string(args.gpus_per_task) + " GPU(s) a task").c_str()
                      : ", CPU only");
  if (args.dry_run) {
    std::printf("==> %s <==\n%s", paths.array_script.c_str(), array_text.c_str());
    std::printf("==> %s <==\n%s", paths.merge_script.c_str(), merge_text.c_str());
    std::printf("dry run: nothing submitted; to submit:\n");
    std::printf("  sbatch --parsable --array=%s %s\n", all_tasks.c_str(),
                paths.array_script.c_str());
    std::printf("  sbatch --parsable --dependency=afterany:<array job id> %s\n",
                paths.merge_script.c_str());
    return;
  }
  std::printf("scripts: %s, %s\n", paths.array_script.c_str(), paths.merge_script.c_str());

  json subs = previous.is_null() ? json::object() : previous;
  subs["schema"] = "raylab-slurm-submissions";
  subs["experiment"] = spec.name;
  subs["spec_path"] = job.spec_path;
  subs["spec_sha256"] = spec.sha256;
  subs["shards"] = args.shards;
  subs["points"] = points.size();
  subs["results"] = paths.results;
  subs["raylab"] = job.raylab;
  subs["gpu"] = job.gpu;
  if (!subs.contains("submissions")) subs["submissions"] = json::array();
  write_submissions(paths, subs);
  json entry = submit_jobs(paths, all_tasks, {});
  subs["submissions"].push_back(entry);
  write_submissions(paths, subs);
  print_submitted(entry, args.results_path);
}

std::string state_column(const SlurmTaskStatus& t) {
  if (t.state_source == "results") return t.state + " (results)";
  return t.state;
}

void print_status(const SlurmStatus& st, const std::string& results_path) {
  std::printf("%s: %zu points in %d tasks; array job %lld, merge job %lld%s\n",
              st.experiment.c_str(), st.points, st.shards, st.array_job_id, st.merge_job_id,
              st.merge_state.empty() ? "" : (" (" + st.merge_state + ")").c_str());
  std::printf("%4s  %-20s  %-12s  %-12s  %6s  %6s  %7s\n", "task", "state", "job", "node", "done",
              "failed", "missing");
  for (const SlurmTaskStatus& t : st.tasks) {
    std::printf("%4d  %-20s  %-12s  %-12s  %6zu  %6zu  %7zu\n", t.task, state_column(t).c_str(),
                t.job.empty() ? "-" : t.job.c_str(), t.node.empty() ? "-" : t.node.c_str(), t.done,
                t.failed, t.missing);
    if (!t.note.empty()) std::printf("      %s\n", t.note.c_str());
  }
  std::printf("points: %zu done, %zu failed, %zu missing\n", st.done, st.failed, st.missing);
  for (const std::string& w : st.warnings) std::printf("warning: %s\n", w.c_str());
  if (!st.failed_tasks.empty()) {
    std::string list = format_task_list(st.failed_tasks);
    std::printf("failed tasks (points missing, not queued or running): %s\n", list.c_str());
    std::printf("resubmit them: raylab slurm resubmit %s --tasks %s\n", results_path.c_str(),
                list.c_str());
  } else if (st.missing) {
    std::printf("every task with points missing is queued or running\n");
  }
  if (st.failed) {
    std::vector<int> with_failed;
    for (const SlurmTaskStatus& t : st.tasks)
      if (t.failed) with_failed.push_back(t.task);
    std::printf(
        "failed points are data (their records say why); to run them again: raylab slurm "
        "resubmit %s --tasks %s --retry-failed\n",
        results_path.c_str(), format_task_list(with_failed).c_str());
  }
}

void status_command(const StatusArgs& args) {
  SlurmStatus st;
  try {
    st = slurm_status(args.results_path, run_command);
  } catch (const std::runtime_error& e) {
    throw UsageError(std::string("slurm status: ") + e.what());
  }
  if (args.json)
    std::printf("%s\n", st.to_json().dump(2).c_str());
  else
    print_status(st, args.results_path);
  if (st.missing) throw ExitCode{1};
}

void resubmit_command(const ResubmitArgs& args) {
  SlurmPaths paths = slurm_paths_for(args.results_path);
  SlurmStatus st;
  json subs;
  try {
    st = slurm_status(args.results_path, run_command);
    subs = read_submissions(paths);
  } catch (const std::runtime_error& e) {
    throw UsageError(std::string("slurm resubmit: ") + e.what());
  }
  std::vector<int> tasks;
  if (!args.tasks.empty()) {
    try {
      tasks = parse_task_list(args.tasks, st.shards);
    } catch (const std::invalid_argument& e) {
      throw UsageError(std::string("slurm resubmit: --tasks: ") + e.what());
    }
  } else {
    tasks = st.failed_tasks;
  }
  if (tasks.empty()) {
    std::printf(
        "nothing to resubmit: no task has points missing without being queued or "
        "running\n");
    return;
  }
  for (int t : tasks) {
    const SlurmTaskStatus& s = st.tasks.at(size_t(t - 1));
    if (s.active)
      throw UsageError("slurm resubmit: task " + std::to_string(t) + " is " + s.state + " (job " +
                       s.job + "): wait for it to end, or scancel it first");
  }
  for (const std::string& script : {paths.array_script, paths.merge_script})
    if (!fs::exists(script))
      throw UsageError("slurm resubmit: " + script +
                       " is missing: submit again with raylab "
                       "slurm submit SPEC -o " +
                       args.results_path + " --shards " + std::to_string(st.shards) + " --resume");
  std::vector<std::string> raylab_args;
  if (args.retry_failed) raylab_args.push_back("--retry-failed");
  const std::string list = format_task_list(tasks);
  if (args.dry_run) {
    std::printf("dry run: nothing submitted; to resubmit tasks %s:\n", list.c_str());
    std::printf("  sbatch --parsable --array=%s %s%s\n", list.c_str(), paths.array_script.c_str(),
                args.retry_failed ? " --retry-failed" : "");
    std::printf("  sbatch --parsable --dependency=afterany:<array job id> %s\n",
                paths.merge_script.c_str());
    return;
  }
  json entry = submit_jobs(paths, list, raylab_args);
  subs["submissions"].push_back(entry);
  write_submissions(paths, subs);
  print_submitted(entry, args.results_path);
}

const CommandRegistrar kSlurm{
    47, [](CLI::App& app) {
      auto* slurm = app.add_subcommand(
          "slurm",
          "Run a sweep on a Slurm cluster: a job array of shards and a merge job (submit), "
          "follow it (status), run failed tasks again (resubmit)");
      slurm->require_subcommand(1);

      auto* submit = slurm->add_subcommand(
          "submit",
          "Write the sbatch scripts of a job array (task K runs shard K/N with --resume) and of "
          "a merge job after it (afterany: merge, report, status), and submit both");
      auto sa = std::make_shared<SubmitArgs>();
      submit->add_option("spec", sa->spec_path, "Experiment spec (JSON, see experiments/README.md)")
          ->required();
      submit
          ->add_option("-o,--output", sa->results_path,
                       "The merged results (RESULTS.json); parts go to RESULTS.parts/, "
                       "scripts and logs to RESULTS.slurm/")
          ->required();
      submit->add_option("--shards", sa->shards, "Array tasks, one shard each")->required();
      submit->add_option("--partition", sa->partition, "sbatch --partition (both jobs)");
      submit
          ->add_option("--gpus-per-task", sa->gpus_per_task,
                       "--gres=gpu:G for specs with CUDA variants (more than 1: the task runs "
                       "raylab run --devices all)")
          ->capture_default_str();
      submit->add_option("--time", sa->time, "sbatch --time (both jobs), e.g. 02:00:00");
      submit->add_option("--account", sa->account, "sbatch --account (both jobs)");
      submit->add_option("--extra-sbatch", sa->extra_sbatch,
                         "More sbatch options for both jobs, one #SBATCH line each: "
                         "\"--qos=high --constraint=h100\"");
      submit->add_flag("--resume", sa->resume,
                       "Keep the parts already there (the tasks resume them)");
      submit->add_flag("--force", sa->force, "Remove earlier results, parts and scripts first");
      submit->add_flag("--dry-run", sa->dry_run,
                       "Write the scripts and print them and the sbatch commands; submit nothing");
      submit->callback([sa] { submit_command(*sa); });

      auto* status = slurm->add_subcommand(
          "status",
          "Per task: its Slurm state (squeue, sacct, else its results), the points done, "
          "failed and missing, and the command that resubmits the failed tasks; exit 1 while "
          "points are missing");
      auto st = std::make_shared<StatusArgs>();
      status->add_option("results", st->results_path, "RESULTS.json as given to slurm submit")
          ->required();
      status->add_flag("--json", st->json, "Print the status as JSON");
      status->callback([st] { status_command(*st); });

      auto* resubmit = slurm->add_subcommand(
          "resubmit",
          "Submit array tasks again (default: those slurm status calls failed) and a new merge "
          "job after them; each resumes its part");
      auto ra = std::make_shared<ResubmitArgs>();
      resubmit->add_option("results", ra->results_path, "RESULTS.json as given to slurm submit")
          ->required();
      resubmit->add_option("--tasks", ra->tasks, "Which tasks: 2 / 1,3 / 2-4");
      resubmit->add_flag("--retry-failed", ra->retry_failed,
                         "Run the tasks' failed points again too (raylab run --retry-failed)");
      resubmit->add_flag("--dry-run", ra->dry_run, "Print the sbatch commands; submit nothing");
      resubmit->callback([ra] { resubmit_command(*ra); });
    }};

}  // namespace
}  // namespace raylab::cli
