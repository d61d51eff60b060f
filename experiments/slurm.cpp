#include "experiments/slurm.h"

#include <poll.h>
#include <sys/wait.h>
#include <unistd.h>

#include <cerrno>
#include <cstdlib>
#include <cstring>
#include <filesystem>
#include <fstream>
#include <map>
#include <set>
#include <sstream>
#include <stdexcept>

#include "experiments/results_writer.h"
#include "experiments/sweep.h"
#include "renderers/gcc_restrict_false_positive.h"
#include "renderers/registry.h"

namespace raylab {

using nlohmann::json;
namespace fs = std::filesystem;

namespace {

std::string env_or_empty(const char* name) {
  const char* v = std::getenv(name);
  return v ? std::string(v) : std::string();
}

// A whole decimal number, or nullopt.
std::optional<long long> whole_number(const std::string& text) {
  if (text.empty() || text.size() > 18) return std::nullopt;
  for (char c : text)
    if (c < '0' || c > '9') return std::nullopt;
  return std::stoll(text);
}

json number_or_null(const std::string& text) {
  std::optional<long long> n = whole_number(text);
  return n ? json(*n) : json(nullptr);
}

std::string trim(const std::string& text) {
  size_t b = text.find_first_not_of(" \t\r\n"), e = text.find_last_not_of(" \t\r\n");
  return b == std::string::npos ? std::string() : text.substr(b, e - b + 1);
}

std::vector<std::string> split(const std::string& text, char separator) {
  std::vector<std::string> out;
  std::string item;
  std::istringstream in(text);
  while (std::getline(in, item, separator)) out.push_back(item);
  if (!text.empty() && text.back() == separator) out.push_back("");
  return out;
}

// Single quotes for bash: 'it'\''s'.
std::string quoted(const std::string& text) {
  std::string out = "'";
  for (char c : text) out += c == '\'' ? std::string("'\\''") : std::string(1, c);
  return out + "'";
}

std::string strip_json_extension(const std::string& path) {
  fs::path p(path);
  if (p.extension() == ".json") p.replace_extension();
  return p.string();
}

// The #SBATCH lines both jobs share: working directory, partition, account, time, extras.
std::string common_sbatch_lines(const SlurmJobOptions& o) {
  std::string s = "#SBATCH --ntasks=1\n#SBATCH --chdir=" + o.workdir + "\n";
  if (!o.partition.empty()) s += "#SBATCH --partition=" + o.partition + "\n";
  if (!o.account.empty()) s += "#SBATCH --account=" + o.account + "\n";
  if (!o.time.empty()) s += "#SBATCH --time=" + o.time + "\n";
  for (const std::string& extra : o.extra_sbatch) s += "#SBATCH " + extra + "\n";
  return s;
}

}  // namespace

json slurm_placement_json() {
  std::string job = env_or_empty("SLURM_JOB_ID");
  if (job.empty()) return nullptr;
  std::string node = env_or_empty("SLURMD_NODENAME");
  if (node.empty()) {
    char host[256] = {};
    ::gethostname(host, sizeof(host) - 1);
    node = host;
  }
  json id = number_or_null(job);
  return {{"job_id", id.is_null() ? json(job) : id},
          {"array_job_id", number_or_null(env_or_empty("SLURM_ARRAY_JOB_ID"))},
          {"array_task_id", number_or_null(env_or_empty("SLURM_ARRAY_TASK_ID"))},
          {"node", node}};
}

std::string SlurmPaths::part(int task) const {
  return (fs::path(parts_dir) / (std::to_string(task) + ".json")).string();
}

SlurmPaths slurm_paths_for(const std::string& results_path) {
  SlurmPaths p;
  p.results = fs::absolute(results_path).lexically_normal().string();
  std::string stem = strip_json_extension(p.results);
  p.parts_dir = stem + ".parts";
  p.slurm_dir = stem + ".slurm";
  p.logs_dir = p.slurm_dir + "/logs";
  p.array_script = p.slurm_dir + "/array.sbatch";
  p.merge_script = p.slurm_dir + "/merge.sbatch";
  p.submissions = p.slurm_dir + "/submissions.json";
  return p;
}

void check_sbatch_path(const std::string& path, const std::string& what) {
  for (char c : path)
    if (std::isspace(static_cast<unsigned char>(c)) || c == '\'' || c == '"' || c == '%' ||
        c == '\\')
      throw std::invalid_argument(what + " " + path + ": a path with '" + std::string(1, c) +
                                  "' cannot go into an #SBATCH line; use another folder");
}

std::vector<std::string> split_extra_sbatch(const std::string& text) {
  std::vector<std::string> out;
  std::istringstream in(text);
  std::string word;
  while (in >> word) {
    if (word.find_first_of("'\"\\") != std::string::npos)
      throw std::invalid_argument("--extra-sbatch: quotes and backslashes are not supported (" +
                                  word + ")");
    if (word[0] == '-')
      out.push_back(word);
    else if (out.empty())
      throw std::invalid_argument("--extra-sbatch: '" + word +
                                  "' is not an option (options start with -)");
    else
      out.back() += " " + word;
  }
  return out;
}

bool spec_uses_gpu(const ExperimentSpec& spec) {
  std::vector<std::string> names = spec.axes.variants;
  if (spec.references.same_seed || spec.references.converged)
    names.push_back(spec.references.variant);
  if (spec.references.converged && !spec.references.converged_variant.empty())
    names.push_back(spec.references.converged_variant);
  for (const std::string& n : names)
    if (const KnownVariant* v = find_known_variant(n); v && v->device == Device::Cuda) return true;
  return false;
}

std::string slurm_array_script(const SlurmPaths& paths, const SlurmJobOptions& o) {
  const std::string n = std::to_string(o.shards);
  std::string s = "#!/bin/bash\n";
  s += "# Written by `raylab slurm submit` (experiments/slurm.h): the sweep " + o.experiment +
       " as " + n + " array tasks.\n";
  s += "# Task K runs shard K/" + n + " into " + paths.parts_dir +
       "/K.json, resuming what an earlier\n";
  s += "# attempt left there. Resubmit tasks with: raylab slurm resubmit " + paths.results +
       " --tasks K,...\n";
  s += "# Arguments after the script's name go to raylab run (e.g. --retry-failed).\n";
  s += "#SBATCH --job-name=raylab-" + o.experiment + "\n";
  s += "#SBATCH --array=1-" + n + "\n";
  s += common_sbatch_lines(o);
  s += "#SBATCH --output=" + paths.logs_dir + "/task-%a-%A.out\n";
  if (o.gpu) s += "#SBATCH --gres=gpu:" + std::to_string(o.gpus_per_task) + "\n";
  s += "set -euo pipefail\n";
  s += "task=${SLURM_ARRAY_TASK_ID:?not an array task: submit this file with sbatch --array=1-" +
       n + "}\n";
  s += "mkdir -p " + quoted(paths.parts_dir) + "\n";
  s += "echo \"raylab: task $task of " + n + " (shard $task/" + n +
       "), job ${SLURM_JOB_ID:-?} on $(hostname)\"\n";
  s += "exec " + quoted(o.raylab) + " run " + quoted(o.spec_path) + " --shard \"$task/" + n +
       "\" -o " + quoted(paths.parts_dir + "/") + "\"$task.json\" --resume";
  if (o.gpu && o.gpus_per_task > 1) s += " --devices all";
  s += " \"$@\"\n";
  return s;
}

std::string slurm_merge_script(const SlurmPaths& paths, const SlurmJobOptions& o) {
  const std::string n = std::to_string(o.shards);
  std::string s = "#!/bin/bash\n";
  s += "# Written by `raylab slurm submit` (experiments/slurm.h): runs once every task of the\n";
  s += "# array has ended (--dependency=afterany), however it ended: merges the parts it finds\n";
  s += "# into " + paths.results + ", reports, and says which tasks failed.\n";
  s += "#SBATCH --job-name=raylab-" + o.experiment + "-merge\n";
  s += common_sbatch_lines(o);
  s += "#SBATCH --output=" + paths.logs_dir + "/merge-%j.out\n";
  s += "set -uo pipefail\n";
  s += "raylab=" + quoted(o.raylab) + "\n";
  s += "parts_dir=" + quoted(paths.parts_dir) + "\n";
  s += "results=" + quoted(paths.results) + "\n";
  s += "shards=" + n + "\n";
  s += "parts=()\n";
  s += "for ((k = 1; k <= shards; ++k)); do\n";
  s += "  if [[ -e $parts_dir/$k.json || -e $parts_dir/$k.json.jsonl ]]; then\n";
  s += "    parts+=(\"$parts_dir/$k.json\")\n";
  s += "  else\n";
  s += "    echo \"raylab: task $k left no results\"\n";
  s += "  fi\n";
  s += "done\n";
  s += "if ((${#parts[@]} == 0)); then\n";
  s += "  echo \"raylab: no task left results in $parts_dir\"\n";
  s += "elif \"$raylab\" merge \"${parts[@]}\" -o \"$results\"; then\n";
  s += "  \"$raylab\" report \"$results\" || echo \"raylab: the report failed\"\n";
  s += "fi\n";
  s += "# Per task: its state, the points done, failed and missing; exit 1 when any is missing.\n";
  s += "exec \"$raylab\" slurm status \"$results\"\n";
  return s;
}

std::optional<long long> parse_sbatch_job_id(const std::string& output) {
  std::string text = trim(output);
  // --parsable prints "id" or "id;cluster"; anything before the last line is a warning.
  size_t newline = text.find_last_of('\n');
  if (newline != std::string::npos) text = text.substr(newline + 1);
  return whole_number(trim(text.substr(0, text.find(';'))));
}

std::vector<SlurmJobState> parse_squeue(const std::string& text) {
  std::vector<SlurmJobState> out;
  std::istringstream in(text);
  std::string line;
  while (std::getline(in, line)) {
    std::vector<std::string> f = split(trim(line), '|');
    if (f.size() < 5) continue;
    std::optional<long long> job = whole_number(f[0]), array = whole_number(f[1]);
    if (!job) continue;
    SlurmJobState s;
    s.job_id = *job;
    s.array_job_id = array ? *array : *job;
    std::optional<long long> task = whole_number(f[2]);  // N/A outside an array
    s.array_task_id = task ? int(*task) : -1;
    s.state = f[3];
    s.node = f[4];
    out.push_back(s);
  }
  return out;
}

std::vector<SlurmJobState> parse_sacct(const std::string& text) {
  std::vector<SlurmJobState> out;
  std::istringstream in(text);
  std::string line;
  while (std::getline(in, line)) {
    std::vector<std::string> f = split(trim(line), '|');
    if (f.size() < 3) continue;
    SlurmJobState s;
    std::string state = trim(f[1]);
    s.state = state.substr(0, state.find(' '));  // "CANCELLED by 0"
    s.node = f[2] == "None assigned" ? "" : f[2];
    const std::string& id = f[0];
    size_t underscore = id.find('_');
    if (underscore == std::string::npos) {
      std::optional<long long> job = whole_number(id);
      if (!job) continue;  // a step ("7.batch")
      s.job_id = s.array_job_id = *job;
      out.push_back(s);
      continue;
    }
    std::optional<long long> array = whole_number(id.substr(0, underscore));
    if (!array) continue;
    s.array_job_id = *array;
    std::string tasks = id.substr(underscore + 1);
    if (tasks.size() > 2 && tasks.front() == '[' && tasks.back() == ']') {
      try {  // a pending range: "[3-5,7]" (maybe with a "%limit")
        std::string list = tasks.substr(1, tasks.size() - 2);
        list = list.substr(0, list.find('%'));
        for (int t : parse_task_list(list, 1 << 30)) {
          s.array_task_id = t;
          out.push_back(s);
        }
      } catch (const std::invalid_argument&) {
      }
      continue;
    }
    std::optional<long long> task = whole_number(tasks);
    if (!task) continue;
    s.array_task_id = int(*task);
    out.push_back(s);
  }
  return out;
}

bool slurm_state_active(const std::string& state) {
  static const std::set<std::string> active = {
      "PENDING",     "RUNNING",      "CONFIGURING",  "COMPLETING", "REQUEUED",
      "REQUEUE_FED", "REQUEUE_HOLD", "RESIZING",     "SUSPENDED",  "STOPPED",
      "SIGNALING",   "STAGE_OUT",    "RESV_DEL_HOLD"};
  return active.count(state) > 0;
}

CommandOutput run_command(const std::vector<std::string>& argv) {
  CommandOutput result;
  int out_pipe[2], err_pipe[2];
  if (argv.empty() || ::pipe(out_pipe) != 0) return result;
  if (::pipe(err_pipe) != 0) {
    ::close(out_pipe[0]);
    ::close(out_pipe[1]);
    return result;
  }
  std::vector<char*> args;
  for (const std::string& a : argv) args.push_back(const_cast<char*>(a.c_str()));
  args.push_back(nullptr);
  const std::string cannot_run = argv[0] + ": cannot be run (not installed, or not on PATH)\n";
  pid_t pid = ::fork();
  if (pid == 0) {
    ::dup2(out_pipe[1], STDOUT_FILENO);
    ::dup2(err_pipe[1], STDERR_FILENO);
    ::close(out_pipe[0]);
    ::close(err_pipe[0]);
    ::close(out_pipe[1]);
    ::close(err_pipe[1]);
    ::execvp(args[0], args.data());
    [[maybe_unused]] ssize_t ignored = ::write(STDERR_FILENO, cannot_run.data(), cannot_run.size());
    ::_exit(127);
  }
  ::close(out_pipe[1]);
  ::close(err_pipe[1]);
  if (pid < 0) {
    ::close(out_pipe[0]);
    ::close(err_pipe[0]);
    return result;
  }
  pollfd fds[2] = {{out_pipe[0], POLLIN, 0}, {err_pipe[0], POLLIN, 0}};
  std::string* sinks[2] = {&result.out, &result.err};
  int open = 2;
  while (open > 0) {
    if (::poll(fds, 2, -1) < 0) {
      if (errno == EINTR) continue;
      break;
    }
    for (int i = 0; i < 2; ++i) {
      if (fds[i].fd < 0 || !(fds[i].revents & (POLLIN | POLLHUP | POLLERR))) continue;
      char chunk[4096];
      ssize_t n = ::read(fds[i].fd, chunk, sizeof(chunk));
      if (n < 0 && errno == EINTR) continue;
      if (n <= 0) {
        ::close(fds[i].fd);
        fds[i].fd = -1;
        --open;
        continue;
      }
      sinks[i]->append(chunk, size_t(n));
    }
  }
  for (const pollfd& f : fds)
    if (f.fd >= 0) ::close(f.fd);
  int status = 0;
  while (::waitpid(pid, &status, 0) < 0 && errno == EINTR) {
  }
  result.status = WIFEXITED(status) ? WEXITSTATUS(status) : 128 + WTERMSIG(status);
  return result;
}

json read_submissions(const SlurmPaths& paths) {
  if (!fs::exists(paths.submissions)) return nullptr;
  std::ifstream in(paths.submissions);
  try {
    json doc = json::parse(in);
    if (!doc.is_object() || !doc.contains("shards") || !doc["shards"].is_number_integer() ||
        !doc.contains("submissions") || !doc["submissions"].is_array())
      throw std::runtime_error("not a submissions file (shards, submissions)");
    return doc;
  } catch (const std::exception& e) {
    throw std::runtime_error(paths.submissions + ": cannot read it: " + e.what());
  }
}

void write_submissions(const SlurmPaths& paths, const json& document) {
  fs::create_directories(paths.slurm_dir);
  write_file_atomically(paths.submissions, document.dump(2) + "\n");
}

std::vector<int> parse_task_list(const std::string& text, int shards) {
  std::set<int> tasks;
  auto task = [&](const std::string& t) {
    std::optional<long long> n = whole_number(trim(t));
    if (!n || *n < 1 || *n > shards)
      throw std::invalid_argument("task '" + t + "' is not a number in 1.." +
                                  std::to_string(shards));
    return int(*n);
  };
  for (const std::string& item : split(text, ',')) {
    size_t dash = item.find('-');
    if (dash == std::string::npos) {
      tasks.insert(task(item));
      continue;
    }
    int from = task(item.substr(0, dash)), to = task(item.substr(dash + 1));
    if (to < from) throw std::invalid_argument("task range '" + item + "' runs backwards");
    for (int t = from; t <= to; ++t) tasks.insert(t);
  }
  if (tasks.empty()) throw std::invalid_argument("no tasks in '" + text + "'");
  return {tasks.begin(), tasks.end()};
}

std::string format_task_list(const std::vector<int>& tasks) {
  std::string out;
  for (size_t i = 0; i < tasks.size();) {
    size_t j = i;
    while (j + 1 < tasks.size() && tasks[j + 1] == tasks[j] + 1) ++j;
    RAYLAB_IGNORE_GCC_RESTRICT_BEGIN  // "x" + std::string: GCC 12's false -Wrestrict
    out += (out.empty() ? "" : ",") + std::to_string(tasks[i]);
    RAYLAB_IGNORE_GCC_RESTRICT_END
    if (j > i) out += "-" + std::to_string(tasks[j]);
    i = j + 1;
  }
  return out;
}

json SlurmStatus::to_json() const {
  json task_list = json::array();
  for (const SlurmTaskStatus& t : tasks)
    task_list.push_back({{"task", t.task},
                         {"state", t.state},
                         {"state_source", t.state_source},
                         {"job", t.job},
                         {"node", t.node},
                         {"planned", t.planned},
                         {"done", t.done},
                         {"failed", t.failed},
                         {"missing", t.missing},
                         {"part_exists", t.part_exists},
                         {"part_complete", t.part_complete},
                         {"active", t.active},
                         {"note", t.note}});
  return {{"experiment", experiment},
          {"shards", shards},
          {"points", points},
          {"done", done},
          {"failed", failed},
          {"missing", missing},
          {"array_job_id", array_job_id},
          {"merge_job_id", merge_job_id},
          {"merge_state", merge_state},
          {"tasks", task_list},
          {"failed_tasks", failed_tasks},
          {"warnings", warnings}};
}

SlurmStatus slurm_status(const std::string& results_path, const CommandRunner& run) {
  SlurmPaths paths = slurm_paths_for(results_path);
  json subs = read_submissions(paths);
  if (subs.is_null())
    throw std::runtime_error(paths.submissions + " does not exist: " + results_path +
                             " was not submitted with raylab slurm submit");
  SlurmStatus st;
  st.shards = subs["shards"].get<int>();
  st.experiment = subs.value("experiment", "");
  const std::string submitted_sha = subs.value("spec_sha256", "");

  // The parts, and the spec as the tasks ran it (a part's header), else as submitted.
  std::vector<std::optional<ResultsFile>> parts(size_t(st.shards) + 1);
  std::vector<std::string> part_notes(size_t(st.shards) + 1);
  std::optional<ExperimentSpec> spec;
  for (int k = 1; k <= st.shards; ++k) {
    const std::string part = paths.part(k);
    if (!results_exist(part)) continue;
    try {
      parts[size_t(k)] = read_results(part);
    } catch (const std::exception& e) {
      part_notes[size_t(k)] = e.what();
      continue;
    }
    const json& header = parts[size_t(k)]->header;
    std::string sha = header.value(json::json_pointer("/experiment/spec_sha256"), std::string());
    if (!submitted_sha.empty() && sha != submitted_sha)
      st.warnings.push_back(part +
                            " was run from another spec than the one submitted (its "
                            "SHA-256 differs): merge will refuse it");
    if (spec) continue;
    json doc = header.value(json::json_pointer("/experiment/spec"), json());
    if (!doc.is_object()) continue;
    try {
      spec = parse_spec(doc.dump(), part + ": experiment.spec");
    } catch (const SpecError&) {
    }
  }
  if (!spec) {
    try {
      spec = load_spec_file(subs.value("spec_path", ""));
    } catch (const SpecError& e) {
      throw std::runtime_error(std::string("cannot tell which points each task has: ") + e.what());
    }
  }
  std::vector<Point> points = expand_sweep(*spec);
  st.points = points.size();

  // The latest submission of each task, and the Slurm jobs to ask about.
  std::map<int, long long> array_of_task;
  std::set<long long> jobs;
  for (const json& s : subs["submissions"]) {
    long long array = s.value("array_job_id", 0LL), merge = s.value("merge_job_id", 0LL);
    if (array) jobs.insert(array);
    if (merge) jobs.insert(merge);
    std::vector<int> tasks;
    try {
      tasks = parse_task_list(s.value("tasks", ""), st.shards);
    } catch (const std::invalid_argument&) {
    }
    for (int t : tasks) array_of_task[t] = array;
    st.array_job_id = array;
    st.merge_job_id = merge;
  }
  std::string job_list;
  for (long long j : jobs) job_list += (job_list.empty() ? "" : ",") + std::to_string(j);

  // squeue first (it keeps ended jobs for MinJobAge), then sacct where accounting is on.
  std::vector<SlurmJobState> squeue_states, sacct_states;
  if (!jobs.empty()) {
    CommandOutput q = run({"squeue", "--noheader", "--array", "--states=all", "--jobs=" + job_list,
                           "--format=%A|%F|%K|%T|%N"});
    if (q.status == 0) {
      squeue_states = parse_squeue(q.out);
    } else {
      // An id squeue has forgotten makes it refuse the whole list: ask for all jobs instead.
      CommandOutput all =
          run({"squeue", "--noheader", "--array", "--states=all", "--format=%A|%F|%K|%T|%N"});
      if (all.status == 0)
        squeue_states = parse_squeue(all.out);
      else
        st.warnings.push_back("squeue failed (" + trim(q.err.empty() ? all.err : q.err) +
                              "): states are read from the results alone");
    }
  }
  auto find_state = [](const std::vector<SlurmJobState>& states, long long array,
                       int task) -> const SlurmJobState* {
    for (const SlurmJobState& s : states)
      if (s.array_job_id == array && s.array_task_id == task) return &s;
    return nullptr;
  };
  auto needs_sacct = [&] {
    for (const auto& [task, array] : array_of_task)
      if (!find_state(squeue_states, array, task)) return true;
    return st.merge_job_id && !find_state(squeue_states, st.merge_job_id, -1);
  };
  if (!jobs.empty() && needs_sacct()) {
    CommandOutput a = run({"sacct", "--noheader", "--parsable2", "--allocations",
                           "--jobs=" + job_list, "--format=JobID,State,NodeList"});
    if (a.status == 0) sacct_states = parse_sacct(a.out);  // else accounting is off
  }

  for (int k = 1; k <= st.shards; ++k) {
    SlurmTaskStatus t;
    t.task = k;
    t.note = part_notes[size_t(k)];
    std::set<std::string> planned;
    for (size_t i = 0; i < points.size(); ++i)
      if (int(i % size_t(st.shards)) + 1 == k) planned.insert(points[i].id);
    t.planned = planned.size();
    const std::optional<ResultsFile>& part = parts[size_t(k)];
    t.part_exists = part.has_value();
    t.part_complete = part && part->complete;
    std::set<std::string> recorded;
    if (part)
      for (const json& r : part->records) {
        std::string id = r.value("id", "");
        if (!planned.count(id) || !recorded.insert(id).second) continue;
        (r.value("status", "") == "ok" ? t.done : t.failed) += 1;
      }
    t.missing = t.planned - recorded.size();

    auto it = array_of_task.find(k);
    const SlurmJobState* s = nullptr;
    if (it != array_of_task.end() && it->second) {
      t.job = std::to_string(it->second) + "_" + std::to_string(k);
      if ((s = find_state(squeue_states, it->second, k)))
        t.state_source = "squeue";
      else if ((s = find_state(sacct_states, it->second, k)))
        t.state_source = "sacct";
    }
    if (s) {
      t.state = s->state;
      t.node = s->node;
      t.active = slurm_state_active(s->state);
    } else {
      // Slurm no longer knows the task: what its results say.
      t.state_source = part || !t.note.empty() ? "results" : "none";
      if (!t.note.empty())
        t.state = "unreadable";
      else if (!part)
        t.state = "no results";
      else if (part->from_jsonl)
        t.state = "interrupted";  // killed, or its node failed, before it closed its results
      else
        t.state = part->complete ? "finished" : "stopped";
    }
    if (part && t.node.empty()) {
      json placement = part->header.value(json::json_pointer("/environment/slurm/node"), json());
      if (placement.is_string()) t.node = placement.get<std::string>();
    }
    if (!t.active && t.missing > 0) st.failed_tasks.push_back(k);
    st.done += t.done;
    st.failed += t.failed;
    st.missing += t.missing;
    st.tasks.push_back(t);
  }
  if (st.merge_job_id) {
    const SlurmJobState* m = find_state(squeue_states, st.merge_job_id, -1);
    if (!m) m = find_state(sacct_states, st.merge_job_id, -1);
    if (m) st.merge_state = m->state;
  }
  return st;
}

}  // namespace raylab
