// raylab compare: regression check of one results file against a baseline, noise-aware, with
// a budget for time and metrics. The work is done by reports/compare.py (reports/README.md
// describes the test); this command parses the arguments and runs the script with them as argv
// entries (no shell in between). Exit: 0 within budget, 1 regression, 2 bad input.

#include <cstdio>
#include <iostream>
#include <memory>
#include <stdexcept>
#include <string>
#include <vector>

#include "cli/command.h"
#include "cli/report_script.h"

namespace raylab::cli {
namespace {

struct CompareOptions {
  std::string baseline, current, budget, output, time = "wall";
  double alpha = 0.05;
  bool allow_different = false;
};

const CommandRegistrar kCompare{
    70, [](CLI::App& app) {
      auto* cmd = app.add_subcommand(
          "compare",
          "Compare CURRENT against BASELINE (matched by record id): noise-aware time changes and "
          "metric changes against a budget; Markdown summary; exit 0 ok, 1 regression, 2 bad "
          "input");
      auto opts = std::make_shared<CompareOptions>();
      cmd->add_option("baseline", opts->baseline, "Baseline results file (.json or .jsonl)")
          ->required();
      cmd->add_option("current", opts->current, "Current results file (.json or .jsonl)")
          ->required();
      cmd->add_option("--budget", opts->budget,
                      "JSON budget file; keys (defaults): time_pct (5), gld_efficiency_points (2), "
                      "branch_efficiency_points (2), achieved_occupancy_points (5), "
                      "flop_count_dp_max (0), local_traffic_pct (10)");
      cmd->add_option("--alpha", opts->alpha, "Significance level of the noise test")
          ->check(CLI::Range(0.0, 1.0))
          ->capture_default_str();
      cmd->add_option("--time", opts->time, "Compare wall time, or kernel time where both have it")
          ->check(CLI::IsMember({"wall", "kernel"}))
          ->capture_default_str();
      cmd->add_flag("--allow-different-experiments", opts->allow_different,
                    "Compare files whose experiment names differ");
      cmd->add_option("-o,--output", opts->output, "Also write the Markdown summary to this file");
      cmd->callback([opts] {
        char alpha[32];
        std::snprintf(alpha, sizeof alpha, "%.17g", opts->alpha);
        std::vector<std::string> args = {"--alpha", alpha, "--time", opts->time};
        if (!opts->budget.empty()) args.insert(args.end(), {"--budget", opts->budget});
        if (!opts->output.empty()) args.insert(args.end(), {"--output", opts->output});
        if (opts->allow_different) args.push_back("--allow-different-experiments");
        args.insert(args.end(), {"--", opts->baseline, opts->current});
        throw ExitCode{run_report_script("compare.py", args)};
      });
    }};

}  // namespace
}  // namespace raylab::cli
