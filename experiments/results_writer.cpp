#include "experiments/results_writer.h"

#include <fcntl.h>
#include <unistd.h>

#include <cerrno>
#include <cstring>
#include <filesystem>
#include <fstream>
#include <map>
#include <sstream>
#include <stdexcept>

#include "experiments/slurm.h"

namespace raylab {

using nlohmann::json;

namespace {

std::runtime_error io_error(const std::string& path, const std::string& what) {
  return std::runtime_error(path + ": " + what + ": " + std::strerror(errno));
}

void write_all(int fd, const std::string& text, const std::string& path) {
  size_t done = 0;
  while (done < text.size()) {
    ssize_t n = ::write(fd, text.data() + done, text.size() - done);
    if (n < 0) {
      if (errno == EINTR) continue;
      throw io_error(path, "cannot write");
    }
    done += size_t(n);
  }
}

void fsync_folder_of(const std::string& path) {
  std::filesystem::path dir = std::filesystem::path(path).parent_path();
  if (dir.empty()) dir = std::filesystem::path(".");
  int fd = ::open(dir.c_str(), O_RDONLY | O_DIRECTORY);
  if (fd >= 0) {
    ::fsync(fd);
    ::close(fd);
  }
}

// A record is an object with a string id; anything else is not one (and json::value would
// throw a type error on it, which is not the std::runtime_error naming the file that readers
// promise).
bool is_record(const json& j) {
  if (!j.is_object()) return false;
  const auto id = j.find("id");
  return id != j.end() && id->is_string();
}

// The header's "schema" is the string "raylab-results".
bool is_results_header(const json& j) {
  if (!j.is_object()) return false;
  const auto schema = j.find("schema");
  return schema != j.end() && schema->is_string() && *schema == "raylab-results";
}

// Later records with the same id replace earlier ones; order of first appearance is kept.
std::vector<json> dedupe(const std::vector<json>& records) {
  std::map<std::string, size_t> where;
  std::vector<json> out;
  for (const json& r : records) {
    const std::string id = is_record(r) ? r["id"].get<std::string>() : std::string();
    auto it = where.find(id);
    if (it == where.end()) {
      where[id] = out.size();
      out.push_back(r);
    } else {
      out[it->second] = r;
    }
  }
  return out;
}

std::string read_text(const std::string& path) {
  std::ifstream in(path, std::ios::binary);
  if (!in) throw std::runtime_error(path + ": cannot read");
  std::stringstream ss;
  ss << in.rdbuf();
  if (in.bad()) throw std::runtime_error(path + ": cannot read");
  return ss.str();
}

}  // namespace

ResultsFile parse_results_jsonl(const std::string& text, const std::string& path) {
  std::istringstream in(text);
  ResultsFile file;
  file.from_jsonl = true;
  std::string line;
  size_t number = 0;
  std::vector<json> records;
  while (std::getline(in, line)) {
    ++number;
    if (line.empty()) continue;
    // Without exceptions: a file that is not JSON lines (a pretty-printed document, say) has
    // thousands of unreadable lines, and a throw per line made reading it slow.
    const json j = json::parse(line, nullptr, /*allow_exceptions=*/false);
    if (j.is_discarded()) {
      ++file.skipped_lines;  // a line cut short by a kill
      continue;
    }
    if (number == 1) {
      if (!is_results_header(j))
        throw std::runtime_error(path + ": line 1 is not a raylab-results header");
      file.header = j;
      continue;
    }
    if (is_record(j))
      records.push_back(j);
    else
      ++file.skipped_lines;  // not an object with a string id
  }
  if (file.header.is_null()) throw std::runtime_error(path + ": no header line");
  file.records = dedupe(records);
  return file;
}

ResultsFile parse_results_document(const std::string& text, const std::string& path) {
  json doc;
  try {
    doc = json::parse(text);
  } catch (const json::exception& e) {  // parse_error, and out_of_range for a number like 1e999
    throw std::runtime_error(path + ": not valid JSON: " + e.what());
  }
  if (!is_results_header(doc)) throw std::runtime_error(path + ": not a raylab-results document");
  ResultsFile file;
  if (doc.contains("complete")) {
    if (!doc["complete"].is_boolean())
      throw std::runtime_error(path + ": \"complete\" is not true or false");
    file.complete = doc["complete"].get<bool>();
  }
  if (doc.contains("records")) {
    if (!doc["records"].is_array())
      throw std::runtime_error(path + ": \"records\" is not an array");
    const json& records = doc["records"];
    for (size_t i = 0; i < records.size(); ++i)
      if (!is_record(records[i]))
        throw std::runtime_error(path + ": records[" + std::to_string(i) +
                                 "]: not a record (an object with a string id)");
    file.records = dedupe(records.get<std::vector<json>>());
  }
  doc.erase("records");
  doc.erase("complete");
  file.header = doc;
  return file;
}

namespace {

// Error messages may carry bytes that are not UTF-8; replace them rather than lose the record.
std::string dump_line(const json& j) {
  return j.dump(-1, ' ', false, json::error_handler_t::replace) + "\n";
}

}  // namespace

std::string jsonl_path_for(const std::string& results_path) {
  return results_path + ".jsonl";
}

bool results_exist(const std::string& results_path) {
  return std::filesystem::exists(results_path) ||
         std::filesystem::exists(jsonl_path_for(results_path));
}

ResultsFile read_results(const std::string& results_path) {
  if (results_path.ends_with(".jsonl") && std::filesystem::exists(results_path))
    return parse_results_jsonl(read_text(results_path), results_path);
  std::string jsonl = jsonl_path_for(results_path);
  if (std::filesystem::exists(jsonl)) return parse_results_jsonl(read_text(jsonl), jsonl);
  return parse_results_document(read_text(results_path), results_path);
}

void write_file_atomically(const std::string& path, const std::string& text) {
  std::string tmp = path + ".tmp";
  int fd = ::open(tmp.c_str(), O_WRONLY | O_CREAT | O_TRUNC, 0644);
  if (fd < 0) throw io_error(tmp, "cannot create");
  try {
    write_all(fd, text, tmp);
  } catch (...) {
    ::close(fd);
    throw;
  }
  if (::fsync(fd) != 0 || ::close(fd) != 0) throw io_error(tmp, "cannot flush");
  if (std::rename(tmp.c_str(), path.c_str()) != 0) throw io_error(path, "cannot rename onto");
  fsync_folder_of(path);
}

ResultsWriter::ResultsWriter(std::string results_path, json header, std::vector<json> carried)
    : results_path_(std::move(results_path)),
      jsonl_path_(jsonl_path_for(results_path_)),
      header_(std::move(header)),
      records_(std::move(carried)) {
  std::string parent = std::filesystem::path(results_path_).parent_path().string();
  if (!parent.empty()) std::filesystem::create_directories(parent);
  std::string text = dump_line(header_);
  for (const json& r : records_) text += dump_line(r);
  write_file_atomically(jsonl_path_, text);
  fd_ = ::open(jsonl_path_.c_str(), O_WRONLY | O_APPEND);
  if (fd_ < 0) throw io_error(jsonl_path_, "cannot open for appending");
}

ResultsWriter::~ResultsWriter() {
  if (fd_ >= 0) ::close(fd_);
}

void ResultsWriter::append(const json& given) {
  // Where it ran, in a Slurm job: the record's own, as a merged file mixes many jobs.
  static const json placement = slurm_placement_json();
  json record = given;
  if (!placement.is_null()) record["slurm"] = placement;
  // One write() per line: a kill leaves whole lines and at most one cut-short last line.
  write_all(fd_, dump_line(record), jsonl_path_);
  if (::fsync(fd_) != 0) throw io_error(jsonl_path_, "cannot flush");
  records_.push_back(std::move(record));
}

void ResultsWriter::finish(const json& environment_updates, bool complete) {
  json doc = header_;
  for (const auto& [key, value] : environment_updates.items()) doc["environment"][key] = value;
  doc["complete"] = complete;
  doc["records"] = dedupe(records_);
  write_file_atomically(results_path_,
                        doc.dump(2, ' ', false, json::error_handler_t::replace) + "\n");
  if (fd_ >= 0) ::close(fd_);
  fd_ = -1;
  std::filesystem::remove(jsonl_path_);
  fsync_folder_of(jsonl_path_);
}

}  // namespace raylab
