// raylab report: a summary that leads with the findings, one table per sweep, the paper's
// tables, charts, FLIP and a self-contained HTML report with an image gallery from a results
// file. The work is done by reports/report.py (matplotlib draws the charts); this command
// parses the arguments, so --help and usage errors look like every other raylab command, and
// runs the script with them as argv entries (no shell in between).

#include <cstdio>
#include <iostream>
#include <memory>
#include <sstream>
#include <stdexcept>
#include <string>
#include <vector>

#include "cli/command.h"
#include "cli/report_script.h"

namespace raylab::cli {
namespace {

struct ReportOptions {
  std::string results, output_dir, formats = "md,csv,latex,html", baseline_variant;
  std::string stat = "median", time = "wall", error_metric = "auto", against = "auto", budget;
  bool no_charts = false, per_point = false, no_flip = false;
};

void check_formats(const std::string& list) {
  std::stringstream in(list);
  std::string f;
  int n = 0;
  while (std::getline(in, f, ',')) {
    if (f.empty()) continue;
    if (f != "md" && f != "csv" && f != "latex" && f != "html")
      throw UsageError("--format: unknown format '" + f + "' (choose from md,csv,latex,html)");
    ++n;
  }
  if (n == 0) throw UsageError("--format: empty list (choose from md,csv,latex,html)");
}

const CommandRegistrar kReport{
    60, [](CLI::App& app) {
      auto* cmd = app.add_subcommand(
          "report",
          "Tables (Markdown, CSV, LaTeX), charts (PNG, SVG) and a self-contained HTML report from "
          "a results file");
      auto opts = std::make_shared<ReportOptions>();
      cmd->add_option("results", opts->results, "Results file: RESULTS.json or RESULTS.json.jsonl")
          ->required();
      cmd->add_option("-o,--output-dir", opts->output_dir,
                      "Directory to write into (default: RESULTS without extension + \"-report\")");
      cmd->add_option("--format", opts->formats,
                      "Comma-separated outputs: md, csv, latex, html (charts are always drawn)")
          ->capture_default_str();
      cmd->add_option("--baseline-variant", opts->baseline_variant,
                      "Speed-ups and relative times against this variant (default: the spec's "
                      "\"baseline\", else cpu-baseline, else cuda-baseline, else the first)");
      cmd->add_option("--stat", opts->stat, "Central value of the timed runs")
          ->check(CLI::IsMember({"median", "mean"}))
          ->capture_default_str();
      cmd->add_option("--time", opts->time, "Wall time, or kernel time where measured")
          ->check(CLI::IsMember({"wall", "kernel"}))
          ->capture_default_str();
      cmd->add_option("--error-metric", opts->error_metric,
                      "The error the summary and the speed-vs-error chart show (auto: mean FLIP "
                      "where computed, else RMSE)")
          ->check(CLI::IsMember({"auto", "flip", "rmse", "relative_mse"}))
          ->capture_default_str();
      cmd->add_option("--against", opts->against,
                      "Baseline results file whose regression budget the anomalies check; auto: "
                      "the one in reports/baselines/ of the same experiment and hardware; none")
          ->capture_default_str();
      cmd->add_option("--budget", opts->budget, "Budget file for --against (as raylab compare's)");
      cmd->add_flag("--no-flip", opts->no_flip,
                    "Do not compute FLIP (values already in RESULTS.flip.json are shown)");
      cmd->add_flag("--no-charts", opts->no_charts, "Skip the charts");
      cmd->add_flag("--per-point", opts->per_point,
                    "A Table 2 for every point, also those a sweep table covers");
      cmd->callback([opts] {
        check_formats(opts->formats);
        std::vector<std::string> args = {"--format",       opts->formats,      "--stat",
                                         opts->stat,       "--time",           opts->time,
                                         "--error-metric", opts->error_metric, "--against",
                                         opts->against};
        if (!opts->budget.empty()) args.insert(args.end(), {"--budget", opts->budget});
        if (opts->no_flip) args.push_back("--no-flip");
        if (!opts->output_dir.empty()) args.insert(args.end(), {"--output-dir", opts->output_dir});
        if (!opts->baseline_variant.empty())
          args.insert(args.end(), {"--baseline-variant", opts->baseline_variant});
        if (opts->no_charts) args.push_back("--no-charts");
        if (opts->per_point) args.push_back("--per-point");
        args.insert(args.end(), {"--", opts->results});
        throw ExitCode{run_report_script("report.py", args)};
      });
    }};

}  // namespace
}  // namespace raylab::cli
