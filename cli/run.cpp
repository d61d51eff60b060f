// raylab run SPEC -o RESULTS.json: runs an experiment, point by point, appending each record
// to RESULTS.json.jsonl as it finishes (docs/results-schema.md); with --devices, on one worker
// process per GPU (experiments/coordinator.h), and with the hidden --worker, as one of them.
#include <unistd.h>

#include <cerrno>
#include <csignal>
#include <cstdio>
#include <cstdlib>
#include <cstring>
#include <filesystem>
#include <memory>
#include <stdexcept>
#include <string>
#include <vector>

#include "cli/command.h"
#include "experiments/coordinator.h"
#include "experiments/references.h"
#include "experiments/results_writer.h"
#include "experiments/runner.h"
#include "experiments/shard.h"
#include "experiments/spec.h"
#include "experiments/worker.h"
#include "experiments/worker_devices.h"
#include "experiments/worker_process.h"
#include "profiling/gpu_devices.h"

namespace raylab::cli {
namespace {

volatile std::sig_atomic_t g_stop_requested = 0;

// First SIGINT/SIGTERM: stop after the current render and close the results; a second one
// kills at once (the default action), which the results survive too.
extern "C" void request_stop(int signal_number) {
  g_stop_requested = 1;
  std::signal(signal_number, SIG_DFL);
}

// A worker's SIGTERM comes from its coordinator (maybe more than once, and beside a
// SIGTERM sent to the whole process group): each only asks it to stop after the current
// render. The coordinator uses SIGKILL when it means now.
extern "C" void request_worker_stop(int) {
  g_stop_requested = 1;
}

std::string format_duration(double seconds) {
  if (!(seconds >= 0)) return "?";
  char text[32];
  if (seconds < 10) {
    std::snprintf(text, sizeof(text), "%.1fs", seconds);
    return text;
  }
  long s = long(seconds + 0.5);
  if (s >= 3600)
    std::snprintf(text, sizeof(text), "%ldh%02ldm", s / 3600, (s / 60) % 60);
  else if (s >= 60)
    std::snprintf(text, sizeof(text), "%ldm%02lds", s / 60, s % 60);
  else
    std::snprintf(text, sizeof(text), "%lds", s);
  return text;
}

std::string record_summary(const nlohmann::json& r) {
  if (r.value("status", "") != "ok") return "FAILED: " + r.value("error", std::string("?"));
  const auto& t = r["timing"];
  char text[160];
  double median = t["wall_ms_stats"]["median"].get<double>();
  double noise = t["wall_ms_stats"]["rel_noise"].get<double>();
  std::snprintf(text, sizeof(text), "ok  %.3f ms median of %d (noise %.1f%%)", median,
                t["runs"].get<int>(), noise * 100);
  std::string out = text;
  if (r["error_vs_converged"].is_object()) {
    std::snprintf(text, sizeof(text), "  %.1f dB vs converged",
                  r["error_vs_converged"]["psnr_db"].get<double>());
    out += text;
  }
  return out;
}

class ProgressPrinter {
 public:
  ProgressPrinter() : tty_(::isatty(STDERR_FILENO)) {}

  void started(const Progress& p) {
    if (!tty_) return;
    const int width = 24;
    int filled = p.total ? int(double(p.done) / double(p.total) * width) : width;
    std::string bar(size_t(filled), '#');
    bar += std::string(size_t(width - filled), '.');
    std::string label = p.label.size() > 60 ? p.label.substr(0, 57) + "..." : p.label;
    std::fprintf(stderr, "\r\033[K[%s] %zu/%zu  ETA %s  %s", bar.c_str(), p.done, p.total,
                 format_duration(p.eta_s).c_str(), label.c_str());
    std::fflush(stderr);
  }

  void finished(const Progress& p, const nlohmann::json& record) {
    std::string line = "[" + std::to_string(p.done) + "/" + std::to_string(p.total) + "] " +
                       p.label + (p.worker.empty() ? "" : " on " + p.worker) + "  " +
                       record_summary(record) + "  (elapsed " + format_duration(p.elapsed_s) +
                       ", ETA " + format_duration(p.eta_s) + ")";
    if (tty_)
      std::fprintf(stderr, "\r\033[K%s\n", line.c_str());
    else
      std::fprintf(stderr, "%s\n", line.c_str());
    std::fflush(stderr);
  }

  void note(const std::string& text) {
    if (tty_) std::fprintf(stderr, "\r\033[K");
    std::fprintf(stderr, "  %s\n", text.c_str());
  }

 private:
  bool tty_;
};

struct RunArgs {
  std::string spec_path;
  std::string results_path;
  bool resume = false;
  bool force = false;
  bool retry_failed = false;
  bool dry_run = false;
  std::vector<std::string> only;
  std::string devices;  // --devices all|0,1,...: one worker process per GPU
  std::string shard;    // --shard K/N
  bool worker = false;  // hidden: serve points to a coordinator (experiments/worker.h)
  std::string worker_spec_sha256;
};

void print_dry_run(const ExperimentSpec& spec, const Plan& plan) {
  std::printf("experiment %s: %zu points", spec.name.c_str(), plan.points.size());
  if (plan.shard)
    std::printf(" (shard %s of %zu)", plan.shard->text().c_str(), plan.points_before_shard);
  if (plan.remaining() != plan.points.size())
    std::printf(" (%zu already recorded)", plan.points.size() - plan.remaining());
  std::printf("\n");
  for (size_t i = 0; i < plan.points.size(); ++i)
    std::printf("  %4zu  %-8s %8s  %s\n", i + 1, plan.done[i] ? "done" : "",
                format_duration(plan.estimate_s[i]).c_str(), plan.points[i].id.c_str());
  std::printf("estimated time: %s for %zu points to run (rough model; see experiments/README.md)\n",
              format_duration(plan.remaining_estimate_s()).c_str(), plan.remaining());
  if (spec.repetitions.interleave) {
    size_t groups = 0, together = 0;
    for (const std::vector<size_t>& g : run_groups(spec, plan)) {
      ++groups;
      if (g.size() > 1) together += g.size();
    }
    std::printf(
        "interleaved: %zu of them take their frames in turns with the other variants of "
        "their setting (%zu groups in all)\n",
        together, groups);
  }
}

// The worker side: the protocol on the original stdout, everything else printed (by a
// renderer, say) on stderr, so that nothing stray can corrupt the protocol.
void run_worker(const RunArgs& args) {
  int protocol_fd = ::dup(STDOUT_FILENO);
  if (protocol_fd < 0 || ::dup2(STDERR_FILENO, STDOUT_FILENO) < 0)
    throw std::runtime_error(std::string("worker: cannot set up its output: ") +
                             std::strerror(errno));
  g_stop_requested = 0;
  std::signal(SIGINT, SIG_IGN);  // Ctrl-C is the coordinator's to act on
  std::signal(SIGTERM, request_worker_stop);
  WorkerArgs worker{args.spec_path, args.worker_spec_sha256, args.results_path, STDIN_FILENO,
                    protocol_fd,    &g_stop_requested};
  int code = serve_points(worker);
  if (code != 0) throw ExitCode{code};
}

// --devices: which GPUs get a worker, and how the workers are started.
void set_up_workers(const RunArgs& args, const ExperimentSpec& spec, RunOptions& options) {
  const char* stand_in = std::getenv(kCpuStandInEnv);
  options.cpu_stands_in_for_gpu = stand_in && std::string(stand_in) == "1";
  GpuInventory gpus = query_gpus();
  try {
    options.devices = parse_devices(args.devices, int(gpus.devices.size()),
                                    !options.cpu_stands_in_for_gpu, gpus.reason_none);
  } catch (const std::invalid_argument& e) {
    throw UsageError(std::string("run: ") + e.what());
  }
  options.worker_command = {current_executable(), "run",      args.spec_path,         "-o",
                            args.results_path,    "--worker", "--worker-spec-sha256", spec.sha256};
}

void run_command(const RunArgs& args) {
  if (args.worker) {
    run_worker(args);
    return;
  }
  ExperimentSpec spec;
  try {
    spec = load_spec_file(args.spec_path);
    check_variant_names(spec);  // a typo, not a variant this build lacks: refused, exit 2
  } catch (const SpecError& e) {
    throw UsageError(e.what());
  }
  if (args.results_path.empty() && !args.dry_run)
    throw UsageError("run: give the results file with -o RESULTS.json");
  if (args.resume && args.force) throw UsageError("run: --resume and --force exclude each other");
  if (!args.dry_run && !args.resume && results_exist(args.results_path)) {
    if (!args.force)
      throw UsageError(args.results_path +
                       " (or its .jsonl) exists: pass --resume to continue it or --force to "
                       "start over");
    std::filesystem::remove(args.results_path);
    std::filesystem::remove(jsonl_path_for(args.results_path));
    std::filesystem::remove_all(references_folder_for(args.results_path));
    std::filesystem::remove_all(images_folder_for(args.results_path));
  }

  RunOptions options;
  options.results_path = args.results_path;
  options.resume = args.resume;
  options.retry_failed = args.retry_failed;
  options.only_patterns = args.only;
  options.stop_requested = &g_stop_requested;
  if (!args.shard.empty()) {
    try {
      options.shard = parse_shard(args.shard);
    } catch (const std::invalid_argument& e) {
      throw UsageError(std::string("run: ") + e.what());
    }
  }
  if (!args.devices.empty()) set_up_workers(args, spec, options);
  Plan plan;
  try {
    plan = make_plan(spec, options);
  } catch (const SpecError& e) {
    throw UsageError(e.what());
  } catch (const std::invalid_argument& e) {
    throw UsageError(std::string("run: ") + e.what());
  }
  for (const std::string& w : plan.warnings)
    std::fprintf(stderr, "raylab: warning: %s\n", w.c_str());
  if (plan.points_before_shard == 0)
    throw UsageError(args.spec_path + ": no points (filters and --only left none)");
  // An empty shard (more shards than points) is not an error: an array job of N shards runs
  // the same command N times, and its empty results still tell merge that the shard ran.
  if (plan.points.empty())
    std::fprintf(stderr, "raylab: warning: shard %s has no points (the plan has %zu)\n",
                 plan.shard->text().c_str(), plan.points_before_shard);
  if (args.dry_run) {
    print_dry_run(spec, plan);
    return;
  }

  auto printer = std::make_shared<ProgressPrinter>();
  ProgressEvents events;
  events.point_started = [printer](const Progress& p) { printer->started(p); };
  events.point_finished = [printer](const Progress& p, const nlohmann::json& r) {
    printer->finished(p, r);
  };
  events.note = [printer](const std::string& text) { printer->note(text); };

  std::fprintf(stderr, "raylab run: %s, %zu points to run (%zu recorded already), estimated %s\n",
               spec.name.c_str(), plan.remaining(), plan.points.size() - plan.remaining(),
               format_duration(plan.remaining_estimate_s()).c_str());
  if (plan.shard)
    std::fprintf(stderr, "  shard %s: %zu of the %zu points\n", plan.shard->text().c_str(),
                 plan.points.size(), plan.points_before_shard);
  if (!options.devices.empty()) {
    std::string list;
    for (int d : options.devices) list += (list.empty() ? "" : ", ") + std::to_string(d);
    std::fprintf(stderr, "  workers: GPU %s%s\n", list.c_str(),
                 options.cpu_stands_in_for_gpu
                     ? " (CPU stand-in: they run every point, times are not comparable)"
                     : ", and one host worker for the CPU points, one at a time");
  }
  g_stop_requested = 0;
  std::signal(SIGINT, request_stop);
  std::signal(SIGTERM, request_stop);
  RunSummary summary = run_experiment(spec, plan, options, events);
  std::signal(SIGINT, SIG_DFL);
  std::signal(SIGTERM, SIG_DFL);

  std::printf("%s: %zu points run (%zu failed), %zu kept from before, in %s\n",
              summary.interrupted ? "interrupted" : "done", summary.ran, summary.failed,
              summary.skipped, format_duration(summary.elapsed_s).c_str());
  std::printf("results: %s\n", args.results_path.c_str());
  if (summary.not_run) std::printf("%s\n", summary.not_run_reason.c_str());
  if (summary.interrupted || summary.not_run) {
    std::printf("continue with: raylab run %s -o %s --resume\n", args.spec_path.c_str(),
                args.results_path.c_str());
    throw ExitCode{summary.interrupted ? 130 : 1};
  }
}

const CommandRegistrar kRun{
    40, [](CLI::App& app) {
      auto* cmd = app.add_subcommand("run",
                                     "Run an experiment spec: every point of its sweep, "
                                     "recorded as it finishes");
      auto args = std::make_shared<RunArgs>();
      cmd->add_option("spec", args->spec_path, "Experiment spec (JSON, see experiments/README.md)")
          ->required();
      cmd->add_option("-o,--output", args->results_path, "Results file (RESULTS.json)");
      cmd->add_flag("--resume", args->resume,
                    "Keep the records already in RESULTS.json(.jsonl); run only the other points");
      cmd->add_flag("--retry-failed", args->retry_failed, "With --resume: run failed points again");
      cmd->add_flag("--force", args->force,
                    "Overwrite existing results (and their cached references)");
      cmd->add_option("--only", args->only,
                      "Run only points whose id matches this glob over whole parameters "
                      "(variant=cuda-*, 'spheres=1000;*spp=5'); repeatable")
          ->expected(1)  // one pattern each, so a following spec path stays positional
          ->multi_option_policy(CLI::MultiOptionPolicy::TakeAll)
          ->allow_extra_args(false);
      cmd->add_flag("--dry-run", args->dry_run,
                    "List the points and the estimated time; run nothing");
      cmd->add_option("--devices", args->devices,
                      "Spread the points over GPUs: 'all' or device indices (0,1,...), one "
                      "worker process each; CPU points run on the host, one at a time");
      cmd->add_option("--shard", args->shard,
                      "Run only part K of N of the points (1-based: 1/4 .. 4/4): point i of the "
                      "plan goes to shard (i mod N) + 1; merge the parts with raylab merge");
      // The coordinator's side of --devices starts `raylab run SPEC -o RESULTS --worker`.
      cmd->add_flag("--worker", args->worker, "Serve points to a coordinator on stdin/stdout")
          ->group("");
      cmd->add_option("--worker-spec-sha256", args->worker_spec_sha256,
                      "The spec's hash as the coordinator read it")
          ->group("");
      cmd->callback([args] { run_command(*args); });
    }};

}  // namespace
}  // namespace raylab::cli
