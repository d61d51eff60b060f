// Results files (docs/results-schema.md). While a run goes, RESULTS.json.jsonl holds the header
// on line 1 and one record per later line, each appended with one write() and fsync'd, so a
// run killed at any moment (even SIGKILL) loses at most the point it was on. At the end the
// document is written to a temporary file and renamed onto RESULTS.json (atomic), then the
// .jsonl is removed.
#pragma once

#include <nlohmann/json.hpp>
#include <string>
#include <vector>

namespace raylab {

inline constexpr int kResultsSchemaVersion = 1;

std::string jsonl_path_for(const std::string& results_path);

struct ResultsFile {
  nlohmann::json header;                // schema, schema_version, experiment, environment
  std::vector<nlohmann::json> records;  // one per id (a later line replaces an earlier one)
  bool from_jsonl = false;
  bool complete = false;     // the final document said the run finished
  size_t skipped_lines = 0;  // unreadable lines (the last one, cut short by a kill)
};

// Reads RESULTS.json.jsonl when it exists (a run in progress or killed), else RESULTS.json;
// a path that itself ends in .jsonl is read as JSON lines. Throws std::runtime_error naming
// the file when neither can be read.
ResultsFile read_results(const std::string& results_path);
bool results_exist(const std::string& results_path);

// As read_results, for text already in memory (a results document, or JSON lines); `path` names
// it in errors. Used by the fuzz targets.
ResultsFile parse_results_document(const std::string& text, const std::string& path);
ResultsFile parse_results_jsonl(const std::string& text, const std::string& path);

class ResultsWriter {
 public:
  // Starts RESULTS.json.jsonl afresh (temporary file + rename): the header, then `carried`
  // records (those kept from the run being resumed). Throws std::runtime_error naming the file.
  ResultsWriter(std::string results_path, nlohmann::json header,
                std::vector<nlohmann::json> carried = {});
  ResultsWriter(const ResultsWriter&) = delete;
  ResultsWriter& operator=(const ResultsWriter&) = delete;
  ~ResultsWriter();

  // One line, written and fsync'd before returning. In a Slurm job the record gains `slurm`
  // (slurm_placement_json: job, array task, node).
  void append(const nlohmann::json& record);

  // Writes RESULTS.json: the header with `environment_updates` merged into its environment,
  // `complete`, and every record; then removes the .jsonl.
  void finish(const nlohmann::json& environment_updates, bool complete);

  const std::vector<nlohmann::json>& records() const { return records_; }

 private:
  std::string results_path_, jsonl_path_;
  nlohmann::json header_;
  std::vector<nlohmann::json> records_;
  int fd_ = -1;
};

// Writes `text` to path.tmp, fsyncs, renames onto `path`, fsyncs the folder.
void write_file_atomically(const std::string& path, const std::string& text);

}  // namespace raylab
