// raylab merge A.json B.json ... -o ALL.json: one results document from several (the shards of
// a sweep, runs on several machines). experiments/merge.h says what must match. Exit: 0 merged,
// 1 the output could not be written, 2 an input that cannot be read or a merge refused.
#include <cstdio>
#include <filesystem>
#include <memory>
#include <string>
#include <vector>

#include "cli/command.h"
#include "experiments/merge.h"
#include "experiments/results_writer.h"

namespace raylab::cli {
namespace {

struct MergeArgs {
  std::vector<std::string> inputs;
  std::string output;
  bool force = false;
  std::string duplicates = "refuse";
};

bool same_file(const std::string& a, const std::string& b) {
  namespace fs = std::filesystem;
  std::error_code ec;
  if (fs::exists(a) && fs::exists(b)) return fs::equivalent(a, b, ec);
  return fs::absolute(a).lexically_normal() == fs::absolute(b).lexically_normal();
}

void merge_command(const MergeArgs& args) {
  for (const std::string& in : args.inputs)
    if (same_file(in, args.output) || same_file(jsonl_path_for(in), args.output) ||
        same_file(in, jsonl_path_for(args.output)))
      throw UsageError("merge: the output " + args.output + " is one of the inputs (" + in + ")");
  // Readers take RESULTS.json.jsonl over RESULTS.json: a stale one would hide the merge.
  if (std::filesystem::exists(jsonl_path_for(args.output)))
    throw UsageError("merge: " + jsonl_path_for(args.output) +
                     " exists (a run in progress, or one that was killed); it would be read "
                     "instead of the merged " +
                     args.output);
  MergeOptions options;
  options.allow_mismatch = args.force;
  MergeResult merged;
  try {
    options.duplicates = parse_duplicate_policy(args.duplicates);
    merged = merge_results(args.inputs, args.output, options);
  } catch (const std::invalid_argument& e) {
    throw UsageError(std::string("merge: ") + e.what());
  } catch (const MergeError& e) {
    throw UsageError(e.what());
  }
  for (const std::string& w : merged.warnings)
    std::fprintf(stderr, "raylab: warning: %s\n", w.c_str());
  std::filesystem::path parent = std::filesystem::path(args.output).parent_path();
  if (!parent.empty()) std::filesystem::create_directories(parent);
  write_file_atomically(
      args.output,
      merged.document.dump(2, ' ', false, nlohmann::json::error_handler_t::replace) + "\n");
  std::printf("merged %zu file(s): %zu records (%zu failed", args.inputs.size(), merged.records,
              merged.failed);
  if (merged.missing) std::printf(", %zu missing", merged.missing);
  if (merged.duplicates)
    std::printf(", %zu duplicate(s) resolved by --duplicates %s", merged.duplicates,
                args.duplicates.c_str());
  std::printf("), %s\n", merged.complete ? "complete" : "not complete");
  std::printf("results: %s\n", args.output.c_str());
}

const CommandRegistrar kMerge{
    45, [](CLI::App& app) {
      auto* cmd = app.add_subcommand(
          "merge",
          "Merge results files of one spec and build (the shards of a sweep, runs on several "
          "machines) into one document; exit 2 when they do not match");
      auto args = std::make_shared<MergeArgs>();
      cmd->add_option("inputs", args->inputs,
                      "Results files (RESULTS.json, or the .jsonl of an unfinished run)")
          ->required();
      cmd->add_option("-o,--output", args->output, "The merged results file (ALL.json)")
          ->required();
      cmd->add_flag("--force,--allow-mismatch", args->force,
                    "Merge even when schema version, spec hash or build (commit, build type, "
                    "compiler, flags) differ; the merged header lists what differed");
      cmd->add_option("--duplicates", args->duplicates,
                      "A point id in two inputs: refuse, or keep the first, the last, or an ok "
                      "record over a failed one (prefer-ok)")
          ->check(CLI::IsMember({"refuse", "first", "last", "prefer-ok"}))
          ->capture_default_str();
      cmd->callback([args] { merge_command(*args); });
    }};

}  // namespace
}  // namespace raylab::cli
