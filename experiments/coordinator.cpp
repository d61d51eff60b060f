#include "experiments/coordinator.h"

#include <poll.h>

#include <algorithm>
#include <chrono>
#include <csignal>
#include <cstdlib>
#include <deque>
#include <memory>
#include <stdexcept>
#include <string>
#include <vector>

#include "experiments/point_runner.h"
#include "experiments/run_progress.h"
#include "experiments/worker_devices.h"
#include "experiments/worker_process.h"
#include "renderers/registry.h"

namespace raylab {

using nlohmann::json;

namespace {

using Clock = std::chrono::steady_clock;

constexpr int kGpuQueue = 0, kHostQueue = 1;
// A worker that dies this many times in a row without finishing a point is not replaced:
// its device (or the host) is taken to be broken, not unlucky.
constexpr int kMaxDeathsInARow = 3;

bool is_cuda_variant(const std::string& variant) {
  const VariantInfo* info = Registry::instance().find(variant);
  return info && info->device == Device::Cuda;
}

// One worker's place: a device, or the host. Its process comes and goes (started when there is
// work for it, replaced when it dies); the slot stays.
struct Slot {
  std::string name;  // "GPU 1" or "host", in messages and progress lines
  int queue = kGpuQueue;
  int device_index = -1;  // as the coordinator sees it; -1 for the host
  std::string cuda_visible;
  std::unique_ptr<WorkerProcess> process;
  bool ready = false;
  json ready_info;    // the worker's "ready" message
  std::string fatal;  // why the worker said it cannot serve, or why we stopped it
  // Plan indices of the points it runs: one, or a group taking turns (repetitions.interleave),
  // whose records come back in this order.
  std::deque<size_t> in_flight;
  size_t group_size = 0;
  Clock::time_point started;
  int deaths_in_a_row = 0;
  bool retired = false;

  std::string worker_name() const {
    return queue == kHostQueue ? "host worker" : "worker for " + name;
  }
};

// Ignores SIGPIPE while workers run: a worker that died gives EPIPE on its pipe instead of
// killing the coordinator, which then records the death.
class IgnoreSigpipe {
 public:
  IgnoreSigpipe() : previous_(std::signal(SIGPIPE, SIG_IGN)) {}
  ~IgnoreSigpipe() { std::signal(SIGPIPE, previous_); }
  IgnoreSigpipe(const IgnoreSigpipe&) = delete;
  IgnoreSigpipe& operator=(const IgnoreSigpipe&) = delete;

 private:
  void (*previous_)(int);
};

class Coordinator {
 public:
  Coordinator(const ExperimentSpec& spec, const Plan& plan, const RunOptions& options,
              const ProgressEvents& events, ResultsWriter& writer)
      : spec_(spec), plan_(plan), options_(options), events_(events), writer_(writer) {
    if (options.worker_command.empty()) throw std::runtime_error("run: no worker command");
    const char* parent_visible = std::getenv("CUDA_VISIBLE_DEVICES");
    for (int d : options.devices) {
      Slot s;
      s.name = "GPU " + std::to_string(d);
      s.queue = kGpuQueue;
      s.device_index = d;
      s.cuda_visible = cuda_visible_devices_for(d, parent_visible);
      slots_.push_back(std::move(s));
    }
    if (!options.cpu_stands_in_for_gpu) {
      Slot host;
      host.name = "host";
      host.queue = kHostQueue;
      host.cuda_visible = cuda_visible_devices_for(options.devices.at(0), parent_visible);
      slots_.push_back(std::move(host));
    }
    std::vector<int> lane_of(plan.points.size(), kGpuQueue);
    for (size_t i = 0; i < plan.points.size(); ++i)
      if (!options.cpu_stands_in_for_gpu && !is_cuda_variant(plan.points[i].variant))
        lane_of[i] = kHostQueue;
    // A group that takes turns stays on one worker; its CPU and GPU points are two groups.
    for (const std::vector<size_t>& group : run_groups(spec, plan)) {
      std::vector<size_t> by_lane[2];
      for (size_t i : group) by_lane[lane_of[i]].push_back(i);
      for (int q : {kGpuQueue, kHostQueue})
        if (!by_lane[q].empty()) queues_[q].push_back(std::move(by_lane[q]));
    }
    progress_ = std::make_unique<RunProgress>(spec, plan, lane_of,
                                              std::vector<int>{int(options.devices.size()), 1});
    summary_.skipped = progress_->done();
  }

  RunSummary run() {
    IgnoreSigpipe ignore_sigpipe;
    while (true) {
      if (!stopping_ && options_.stop_requested && *options_.stop_requested) stop();
      feed_workers();
      drop_points_nobody_can_run();
      std::vector<pollfd> fds;
      std::vector<Slot*> polled;
      for (Slot& s : slots_)
        if (s.process) {
          fds.push_back({s.process->output_fd(), POLLIN, 0});
          polled.push_back(&s);
        }
      if (fds.empty()) break;
      // The timeout only bounds how late a stop request is noticed.
      int n = ::poll(fds.data(), fds.size(), 200);
      if (n <= 0) continue;  // timeout, or EINTR from the signal that asked us to stop
      for (size_t k = 0; k < fds.size(); ++k)
        if (fds[k].revents) read_from(*polled[k]);
    }
    return summary_;
  }

 private:
  void stop() {
    stopping_ = true;
    summary_.interrupted = true;
    for (Slot& s : slots_)
      if (s.process && !s.in_flight.empty()) s.process->signal(SIGTERM);
  }

  // Starts a worker where there is work for it; hands an idle worker its next point; lets a
  // worker with nothing left to do exit.
  void feed_workers() {
    for (Slot& s : slots_) {
      if (s.retired) continue;
      std::deque<std::vector<size_t>>& queue = queues_[s.queue];
      if (!s.process) {
        if (!stopping_ && !queue.empty()) start(s);
        continue;
      }
      if (!s.ready || !s.in_flight.empty()) continue;
      if (stopping_ || queue.empty()) {
        s.process->close_input();
        continue;
      }
      const std::vector<size_t>& group = queue.front();
      // One point is its id; a group is a JSON array of ids (an id never starts with '[').
      json ids = json::array();
      for (size_t i : group) ids.push_back(plan_.points[i].id);
      const std::string line = group.size() == 1 ? plan_.points[group[0]].id : ids.dump();
      if (!s.process->send_line(line)) continue;  // it died: its EOF comes next
      s.in_flight.assign(group.begin(), group.end());
      s.group_size = group.size();
      queue.pop_front();
      s.started = Clock::now();
      for (size_t i : s.in_flight)
        if (events_.point_started) events_.point_started(progress_->starting(i, s.name));
    }
  }

  void start(Slot& s) {
    s.ready = false;
    s.ready_info = nullptr;
    s.fatal.clear();
    s.process = std::make_unique<WorkerProcess>(
        options_.worker_program, options_.worker_command,
        std::vector<std::pair<std::string, std::string>>{{"CUDA_VISIBLE_DEVICES", s.cuda_visible}});
  }

  void drop_points_nobody_can_run() {
    for (int q : {kGpuQueue, kHostQueue}) {
      if (queues_[q].empty()) continue;
      bool served = false;
      for (const Slot& s : slots_) served = served || (s.queue == q && !s.retired);
      if (served) continue;
      size_t points = 0;
      for (const std::vector<size_t>& group : queues_[q])
        for (size_t i : group) {
          progress_->dropped(i);
          ++points;
        }
      summary_.not_run += points;
      std::string what = q == kGpuQueue ? "GPU" : "host";
      std::string reason = std::to_string(points) + " " + what + " point(s) not run: no " + what +
                           " worker is left (" + retired_reasons_[q] + ")";
      summary_.not_run_reason += (summary_.not_run_reason.empty() ? "" : "; ") + reason;
      queues_[q].clear();
    }
  }

  void read_from(Slot& s) {
    std::vector<std::string> lines;
    bool open = s.process->read_lines(lines);
    for (const std::string& line : lines) {
      if (!handle(s, line)) {
        s.process->signal(SIGKILL);
        open = false;
        break;
      }
    }
    if (!open) worker_ended(s);
  }

  // One message from a worker; false for one that makes no sense (the worker is then killed).
  bool handle(Slot& s, const std::string& line) {
    if (line.empty()) return true;
    json m = json::parse(line, nullptr, /*allow_exceptions=*/false);
    auto bad = [&](const std::string& what) {
      s.fatal = "sent " + what + ": " + line.substr(0, 200);
      return false;
    };
    if (!m.is_object() || m.size() != 1) return bad("an unreadable reply");
    const auto entry = m.begin();  // a named iterator: GCC 13 took a reference through a
                                   // temporary one for a dangling one (-Wdangling-reference)
    const std::string kind = entry.key();
    const json& value = entry.value();
    if (kind == "ready") {
      s.ready = true;
      s.ready_info = value;
    } else if (kind == "note") {
      if (events_.note)
        events_.note(s.name + ": " + (value.is_string() ? value.get<std::string>() : value.dump()));
    } else if (kind == "record") {
      if (s.in_flight.empty() || !value.is_object() ||
          value.value("id", "") != plan_.points[s.in_flight.front()].id)
        return bad("a record for another point");
      json record = value;
      record["worker"] = worker_json(s);
      append(s, record);
      s.deaths_in_a_row = 0;
    } else if (kind == "interrupted") {
      s.in_flight.clear();  // dropped, as a one-process run drops the points it was on
    } else if (kind == "fatal") {
      s.fatal = value.is_string() ? value.get<std::string>() : value.dump();
    } else {
      return bad("a message of unknown kind '" + kind + "'");
    }
    return true;
  }

  json worker_json(const Slot& s) const {
    auto info = [&](const char* key) {
      return s.ready_info.is_object() && s.ready_info.contains(key) ? s.ready_info[key] : json();
    };
    return {{"kind", s.queue == kHostQueue ? "host" : "gpu"},
            {"device_index", s.queue == kHostQueue ? json() : json(s.device_index)},
            {"cuda_visible_devices", s.cuda_visible},
            {"gpu_name", info("gpu_name")},
            {"gpu_uuid", info("gpu_uuid")},
            {"pid", s.process ? json(s.process->pid()) : json()},
            {"stand_in", options_.cpu_stands_in_for_gpu}};
  }

  void append(Slot& s, const json& record) {
    size_t i = s.in_flight.front();
    s.in_flight.pop_front();
    writer_.append(record);
    ++summary_.ran;
    if (record.value("status", "") == "failed") ++summary_.failed;
    // A group's points ran together: each is given its share of the group's time.
    double seconds = std::chrono::duration<double>(Clock::now() - s.started).count() /
                     double(std::max<size_t>(1, s.group_size));
    Progress p = progress_->finished(i, seconds, s.name);
    if (events_.point_finished) events_.point_finished(p, record);
  }

  // The worker's output ended: it has exited (or we killed it). Its point in flight, if any,
  // is recorded as failed; the slot gets a new worker unless this one looks broken for good.
  void worker_ended(Slot& s) {
    json worker = worker_json(s);
    pid_t pid = s.process->pid();
    std::string how = s.process->wait_exit();
    s.process.reset();
    std::string who = s.worker_name() + " (pid " + std::to_string(pid) + ") ";
    bool expected = s.ready && s.in_flight.empty() && s.fatal.empty() &&
                    (stopping_ || queues_[s.queue].empty());
    while (!s.in_flight.empty()) {
      const Point& p = plan_.points[s.in_flight.front()];
      json record = empty_record(spec_, p);
      record["status"] = "failed";
      record["error"] =
          who + how + " while running this point" + (s.fatal.empty() ? "" : " (" + s.fatal + ")");
      if (const VariantInfo* info = Registry::instance().find(p.variant))
        record["device"] = info->device == Device::Cuda ? "cuda" : "cpu";
      record["worker"] = worker;
      append(s, record);
    }
    if (!expected) ++s.deaths_in_a_row;
    std::string retire_reason;
    if (!s.fatal.empty())
      retire_reason = who + how + ": " + s.fatal;
    else if (!s.ready)
      retire_reason = who + how + " before it was ready";
    else if (s.deaths_in_a_row >= kMaxDeathsInARow)
      retire_reason = who + "died " + std::to_string(s.deaths_in_a_row) +
                      " times in a row without finishing a point";
    if (!expected && retire_reason.empty() && events_.note)
      events_.note(who + how + "; starting a new one");
    s.ready = false;
    s.ready_info = nullptr;
    s.fatal.clear();
    if (!retire_reason.empty()) {
      s.retired = true;
      std::string& reasons = retired_reasons_[s.queue];
      reasons += (reasons.empty() ? "" : "; ") + retire_reason;
      if (events_.note) events_.note(retire_reason + "; not replaced");
    }
  }

  const ExperimentSpec& spec_;
  const Plan& plan_;
  const RunOptions& options_;
  const ProgressEvents& events_;
  ResultsWriter& writer_;
  std::vector<Slot> slots_;
  std::deque<std::vector<size_t>> queues_[2];  // each entry: one point, or a group (in turns)
  std::string retired_reasons_[2];
  std::unique_ptr<RunProgress> progress_;
  RunSummary summary_;
  bool stopping_ = false;
};

}  // namespace

RunSummary run_points_with_workers(const ExperimentSpec& spec, const Plan& plan,
                                   const RunOptions& options, const ProgressEvents& events,
                                   ResultsWriter& writer) {
  return Coordinator(spec, plan, options, events, writer).run();
}

json workers_json(const RunOptions& options) {
  const char* parent_visible = std::getenv("CUDA_VISIBLE_DEVICES");
  json devices = json::array();
  for (int d : options.devices)
    devices.push_back(
        {{"index", d}, {"cuda_visible_devices", cuda_visible_devices_for(d, parent_visible)}});
  return {{"devices", devices},
          {"host_worker", !options.cpu_stands_in_for_gpu},
          {"cpu_stands_in_for_gpu", options.cpu_stands_in_for_gpu}};
}

}  // namespace raylab
