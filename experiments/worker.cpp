#include "experiments/worker.h"

#include <unistd.h>

#include <cerrno>
#include <cstdlib>
#include <map>
#include <nlohmann/json.hpp>
#include <stdexcept>
#include <vector>

#include "experiments/point_runner.h"
#include "experiments/spec.h"
#include "experiments/sweep.h"
#include "profiling/gpu_devices.h"

namespace raylab {

using nlohmann::json;

namespace {

class LineChannel {
 public:
  LineChannel(int in_fd, int out_fd) : in_(in_fd), out_(out_fd) {}

  // One line without its newline; false at end of input.
  bool read_line(std::string& line) {
    while (true) {
      auto newline = buffer_.find('\n');
      if (newline != std::string::npos) {
        line = buffer_.substr(0, newline);
        buffer_.erase(0, newline + 1);
        return true;
      }
      char chunk[4096];
      ssize_t n = ::read(in_, chunk, sizeof(chunk));
      if (n < 0 && errno == EINTR) continue;
      if (n <= 0) return false;
      buffer_.append(chunk, size_t(n));
    }
  }

  // Throws when the coordinator is gone (it reads our stdout; without it there is no point).
  void write(const json& message) {
    std::string text = message.dump(-1, ' ', false, json::error_handler_t::replace) + "\n";
    size_t done = 0;
    while (done < text.size()) {
      ssize_t n = ::write(out_, text.data() + done, text.size() - done);
      if (n < 0 && errno == EINTR) continue;
      if (n <= 0) throw std::runtime_error("worker: the coordinator stopped reading");
      done += size_t(n);
    }
  }

 private:
  int in_, out_;
  std::string buffer_;
};

}  // namespace

int serve_points(const WorkerArgs& args) {
  LineChannel channel(args.in_fd, args.out_fd);
  ExperimentSpec spec;
  try {
    spec = load_spec_file(args.spec_path);
  } catch (const SpecError& e) {
    channel.write({{"fatal", e.what()}});
    return 1;
  }
  if (!args.spec_sha256.empty() && spec.sha256 != args.spec_sha256) {
    channel.write(
        {{"fatal", args.spec_path + " changed after the run started (its SHA-256 is not the "
                                    "coordinator's): restart the run"}});
    return 1;
  }
  // Every point of the spec, not only the coordinator's plan: the coordinator chooses.
  std::map<std::string, Point> points;
  for (Point& p : expand_sweep(spec)) points.emplace(p.id, std::move(p));

  // With CUDA_VISIBLE_DEVICES set to one device, device 0 is the GPU this worker runs on.
  GpuInventory gpus = query_gpus();
  json gpu_name = nullptr, gpu_uuid = nullptr;
  if (!gpus.devices.empty()) {
    gpu_name = gpus.devices[0].name;
    if (!gpus.devices[0].uuid.empty()) gpu_uuid = gpus.devices[0].uuid;
  }
  const char* visible = std::getenv("CUDA_VISIBLE_DEVICES");
  channel.write({{"ready",
                  {{"pid", ::getpid()},
                   {"gpu_name", gpu_name},
                   {"gpu_uuid", gpu_uuid},
                   {"cuda_visible_devices", visible ? json(visible) : json(nullptr)}}}});

  const char* kill_on = std::getenv(kWorkerKillTestHook);
  PointRunner runner(spec, args.results_path,
                     gpu_name.is_string() ? gpu_name.get<std::string>() : std::string(),
                     args.stop_requested, [&channel](const std::string& text) {
                       channel.write({{"note", text}});
                     });
  // Each line: a point's id, or a JSON array of the ids of a group that takes turns
  // (repetitions.interleave), whose records go back in its order.
  std::string line;
  while (channel.read_line(line)) {
    std::vector<std::string> ids = {line};
    if (!line.empty() && line.front() == '[') {
      json group = json::parse(line, nullptr, /*allow_exceptions=*/false);
      if (!group.is_array() || group.empty()) {
        channel.write({{"fatal", "worker: an unreadable group of points: " + line.substr(0, 200)}});
        return 1;
      }
      ids.clear();
      for (const json& id : group)
        ids.push_back(id.is_string() ? id.get<std::string>() : id.dump());
    }
    std::vector<const Point*> group;
    for (const std::string& id : ids) {
      auto it = points.find(id);
      if (it == points.end()) {
        channel.write({{"fatal", "worker: no point " + id + " in " + args.spec_path}});
        return 1;
      }
      if (kill_on && *kill_on && id_matches_pattern(id, kill_on)) ::raise(SIGKILL);
      group.push_back(&it->second);
    }
    try {
      if (group.size() == 1) {
        channel.write({{"record", runner.run(*group[0])}});
      } else {
        for (const json& record : runner.run_interleaved(group))
          channel.write({{"record", record}});
      }
    } catch (const PointInterrupted&) {
      channel.write({{"interrupted", ids.front()}});
      return 130;
    }
  }
  return 0;
}

}  // namespace raylab
