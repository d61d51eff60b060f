// raylab merge A.json B.json ... -o ALL.json: one results document from several (the shards of
// a sweep run as separate jobs, or runs of one spec on several machines).
//
// What must match, unless allow_mismatch (--force):
//   schema_version; experiment.name and experiment.spec_sha256 (the same spec, byte for byte);
//   the build: environment.build.git_commit and the git_commit of every environment.resumed
//   session, build_type, compiler and cxx_flags.
// The host and the GPUs may differ: that is what merging runs from several machines is for;
// each input's environment is kept in the merged header (merged.inputs[].environment).
//
// A point id in more than one input is refused unless a duplicates policy says which record
// to keep. Records come out in the spec's expansion order (so merged shards read like one
// run), any the spec does not produce after them in input order. Kept images stay where they
// are; each record's `image` is rewritten relative to the output's folder.
#pragma once

#include <nlohmann/json.hpp>
#include <stdexcept>
#include <string>
#include <vector>

namespace raylab {

// An input that cannot be read or a merge refused: names the file, or the fields that differ
// and where. `raylab merge` exits 2 on it.
class MergeError : public std::runtime_error {
 public:
  using std::runtime_error::runtime_error;
};

enum class DuplicatePolicy {
  Refuse,    // the default: an id in two inputs is an error
  First,     // keep the record of the input given first
  Last,      // keep the record of the input given last
  PreferOk,  // keep an ok record over a failed one; between equals, the later input's
};

// "refuse", "first", "last", "prefer-ok"; throws std::invalid_argument for anything else.
DuplicatePolicy parse_duplicate_policy(const std::string& text);
const char* duplicate_policy_name(DuplicatePolicy policy);

struct MergeOptions {
  bool allow_mismatch = false;
  DuplicatePolicy duplicates = DuplicatePolicy::Refuse;
};

struct MergeResult {
  nlohmann::json document;            // header, "merged", "complete", "records"
  std::vector<std::string> warnings;  // unfinished inputs, missing shards, mismatches allowed
  size_t records = 0, failed = 0, duplicates = 0;
  size_t missing = 0;  // points some input (or a missing shard) was to record that none has
  bool complete = false;
};

// Reads every input (a final document, or the .jsonl of a run in progress or killed, as
// read_results does) and merges them for writing to `output_path`. Throws MergeError.
MergeResult merge_results(const std::vector<std::string>& inputs, const std::string& output_path,
                          const MergeOptions& options);

}  // namespace raylab
