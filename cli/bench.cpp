// raylab bench: the same experiment on several commits, each built in its own git worktree
// under a build cache, run interleaved and compared as raylab compare compares; with --bisect,
// the first commit between GOOD and BAD whose point regressed. The work is done by the Python
// package experiments/bench/ (docs/bench.md); this command parses the arguments and runs the
// package with them as argv entries (no shell in between), naming itself so that the package
// can plan the spec with this build before it builds any other. Exit: 0 within budget (bisect:
// found), 1 regression (bisect: BAD is no regression), 2 bad input or a ref that could not be
// built.

#include <csignal>
#include <cstdio>
#include <memory>
#include <string>
#include <vector>

#include "cli/command.h"
#include "cli/report_script.h"
#include "experiments/worker_process.h"

namespace raylab::cli {
namespace {

struct BenchOptions {
  std::string spec, output, preset = "default", target = "raylab", cache_dir, repo, budget, metric,
                            time = "wall";
  std::vector<std::string> refs, bisect, only;
  int rounds = 2, jobs = 0, build_levels = 2;
  double threshold = 5, alpha = 0.05;
  bool higher_is_better = false, lower_is_better = false, speedup = false, resume = false,
       force = false, build_only = false;
};

std::string number(double v) {
  char text[32];
  std::snprintf(text, sizeof text, "%.17g", v);
  return text;
}

// Ctrl-C reaches the whole process group: the script and the raylab run under it stop after
// the current render and save their state; this process waits for them and returns the
// script's exit status (130) instead of dying first. A handler, not SIG_IGN: exec resets a
// handler to the default in the script, where SIG_IGN would be inherited. SIGTERM keeps its
// default: sent to this process alone, it must not be swallowed.
extern "C" void wait_for_script(int) {}

std::vector<std::string> script_args(const BenchOptions& o) {
  std::vector<std::string> a;
  for (const std::string& r : o.refs) a.insert(a.end(), {"--ref", r});
  if (!o.bisect.empty()) a.insert(a.end(), {"--bisect", o.bisect[0], o.bisect[1]});
  if (!o.output.empty()) a.insert(a.end(), {"--output", o.output});
  for (const std::string& p : o.only) a.insert(a.end(), {"--only", p});
  a.insert(a.end(), {"--rounds", std::to_string(o.rounds), "--threshold", number(o.threshold),
                     "--preset", o.preset, "--target", o.target, "--alpha", number(o.alpha),
                     "--time", o.time, "--raylab", current_executable()});
  if (!o.metric.empty()) a.insert(a.end(), {"--metric", o.metric});
  if (o.higher_is_better) a.push_back("--higher-is-better");
  if (o.lower_is_better) a.push_back("--lower-is-better");
  if (o.speedup) a.push_back("--speedup");
  if (!o.cache_dir.empty()) a.insert(a.end(), {"--cache-dir", o.cache_dir});
  if (!o.repo.empty()) a.insert(a.end(), {"--repo", o.repo});
  if (o.jobs > 0) a.insert(a.end(), {"--jobs", std::to_string(o.jobs)});
  if (!o.budget.empty()) a.insert(a.end(), {"--budget", o.budget});
  if (o.resume) a.push_back("--resume");
  if (o.force) a.push_back("--force");
  if (o.build_only)
    a.insert(a.end(), {"--build-only", "--build-levels", std::to_string(o.build_levels)});
  a.insert(a.end(), {"--", o.spec});
  return a;
}

const CommandRegistrar kBench{
    75, [](CLI::App& app) {
      auto* cmd = app.add_subcommand(
          "bench",
          "Run SPEC on several commits (each built once in a cache of git worktrees), "
          "interleaved, and compare them against the first (raylab compare's noise test and "
          "budget); or --bisect GOOD BAD for the first commit whose point regressed. Exit 0 "
          "within budget, 1 regression, 2 bad input or a ref that could not be built");
      auto o = std::make_shared<BenchOptions>();
      cmd->add_option("spec", o->spec, "Experiment spec (JSON, see experiments/README.md)")
          ->required();
      cmd->add_option("--ref", o->refs,
                      "A commit-ish to build and run, or WORKTREE (the working tree with its "
                      "uncommitted changes); repeatable, the first is the baseline")
          ->expected(1)
          ->multi_option_policy(CLI::MultiOptionPolicy::TakeAll)
          ->allow_extra_args(false);
      cmd->add_option("-o,--output", o->output,
                      "Output folder: <ref>.json per ref, compare.md, bench.json (bisect: "
                      "bisect.json, bisect.md; default bisect-GOOD-BAD)");
      cmd->add_option("--bisect", o->bisect,
                      "GOOD BAD: find the first commit after GOOD (first parents, up to BAD) "
                      "whose --only point is slower than GOOD's by more than --threshold")
          ->expected(2)
          ->allow_extra_args(false);  // exactly two, so SPEC after them stays positional
      cmd->add_option("--only", o->only,
                      "Run only the points matching this pattern (as raylab run --only); "
                      "repeatable. With --bisect: the one point to judge")
          ->expected(1)
          ->multi_option_policy(CLI::MultiOptionPolicy::TakeAll)
          ->allow_extra_args(false);
      cmd->add_option("--threshold", o->threshold,
                      "--bisect: percent slower (or, with --metric, less efficient) than GOOD "
                      "that makes a commit bad")
          ->check(CLI::NonNegativeNumber)
          ->capture_default_str();
      cmd->add_option("--metric", o->metric,
                      "--bisect: judge this metric instead of time (percent metrics: a drop of "
                      "--threshold points; others: a rise of --threshold percent)");
      auto* higher = cmd->add_flag("--higher-is-better", o->higher_is_better,
                                   "--metric: a drop is worse (the default for percent metrics)");
      cmd->add_flag("--lower-is-better", o->lower_is_better,
                    "--metric: a rise is worse (the default for counts and bytes)")
          ->excludes(higher);
      cmd->add_flag("--speedup", o->speedup,
                    "--bisect: find the first commit that made the point faster (or, with "
                    "--metric, more efficient) than GOOD by more than --threshold, instead of "
                    "slower");
      cmd->add_option("--rounds", o->rounds,
                      "Times each point runs on each ref, the order of the refs flipped every "
                      "round; the rounds' timed runs are pooled")
          ->check(CLI::PositiveNumber)
          ->capture_default_str();
      cmd->add_option("--preset", o->preset, "CMake preset every ref is built with")
          ->capture_default_str();
      cmd->add_option("--target", o->target, "Build target")->capture_default_str();
      cmd->add_option("--cache-dir", o->cache_dir,
                      "Build cache (default $RAYLAB_BENCH_CACHE, else ~/.cache/raylab/builds)");
      cmd->add_option("--repo", o->repo,
                      "The git repository of the refs (default: the one holding the current "
                      "folder)");
      cmd->add_option("--jobs", o->jobs, "Parallel build jobs (default: every core)")
          ->check(CLI::PositiveNumber);
      cmd->add_option("--budget", o->budget, "JSON budget file, as raylab compare's");
      cmd->add_option("--alpha", o->alpha, "Significance level of the noise test")
          ->check(CLI::Range(0.0, 1.0))
          ->capture_default_str();
      cmd->add_option("--time", o->time, "Compare wall time, or kernel time where both have it")
          ->check(CLI::IsMember({"wall", "kernel"}))
          ->capture_default_str();
      auto* resume = cmd->add_flag("--resume", o->resume,
                                   "Continue the bench in DIR (runs already there are kept)");
      cmd->add_flag("--force", o->force, "Start over in DIR")->excludes(resume);
      // The builds can run while the GPU does other work: the measuring command later finds
      // them in the cache.
      cmd->add_flag("--build-only", o->build_only,
                    "Build what the bench (its --ref commits) or the bisect (GOOD, BAD and the "
                    "commits of its first --build-levels steps) would measure, into the cache, "
                    "and measure nothing. Exit 0 built, 1 a build failed, 2 bad input");
      cmd->add_option("--build-levels", o->build_levels,
                      "--build-only --bisect: the search's first N steps after BAD, both "
                      "verdicts of each (2^N - 1 commits)")
          ->check(CLI::NonNegativeNumber)
          ->capture_default_str();
      cmd->callback([o] {
        if (o->build_only && o->bisect.empty() && o->refs.empty())
          throw UsageError("bench: --build-only needs --ref (or --bisect GOOD BAD)");
        if (!o->build_only && o->bisect.empty() && o->refs.size() < 2)
          throw UsageError("bench: give at least two --ref (or --bisect GOOD BAD)");
        if (o->speedup && o->bisect.empty())
          throw UsageError("bench: --speedup is for --bisect GOOD BAD");
        if (!o->build_only && o->bisect.empty() && o->output.empty())
          throw UsageError("bench: give the output folder with -o DIR");
        std::signal(SIGINT, wait_for_script);
        int code = run_python_script("experiments/bench", script_args(*o));
        std::signal(SIGINT, SIG_DFL);
        throw ExitCode{code};
      });
    }};

}  // namespace
}  // namespace raylab::cli
