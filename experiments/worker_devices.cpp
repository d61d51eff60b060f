#include "experiments/worker_devices.h"

#include <cctype>
#include <set>
#include <sstream>
#include <stdexcept>

namespace raylab {

namespace {

std::vector<std::string> split(const std::string& text, char sep) {
  std::vector<std::string> parts;
  std::stringstream in(text);
  std::string part;
  while (std::getline(in, part, sep)) parts.push_back(part);
  if (!text.empty() && text.back() == sep) parts.push_back("");
  return parts;
}

std::string trim(const std::string& s) {
  size_t a = s.find_first_not_of(" \t"), b = s.find_last_not_of(" \t");
  return a == std::string::npos ? "" : s.substr(a, b - a + 1);
}

}  // namespace

std::vector<int> parse_devices(const std::string& text, int available, bool check_available,
                               const std::string& why_none) {
  const std::string none = available == 0 ? " (this process sees no CUDA device" +
                                                (why_none.empty() ? "" : ": " + why_none) + ")"
                                          : "";
  if (trim(text) == "all") {
    if (available <= 0)
      throw std::invalid_argument("--devices all: no GPU to run on" + none +
                                  "; leave --devices out to run everything on the host");
    std::vector<int> all;
    for (int i = 0; i < available; ++i) all.push_back(i);
    return all;
  }
  std::vector<int> devices;
  std::set<int> seen;
  std::vector<std::string> parts = split(text, ',');
  if (parts.empty()) parts.push_back("");  // "" names no device: say so like any bad entry
  for (const std::string& raw : parts) {
    std::string part = trim(raw);
    bool digits = !part.empty() && part.size() <= 4;
    for (char c : part) digits = digits && std::isdigit(static_cast<unsigned char>(c));
    if (!digits)
      throw std::invalid_argument("--devices " + text +
                                  ": expected 'all' or device indices such as 0,1 (got '" + part +
                                  "')");
    int index = std::stoi(part);
    if (!seen.insert(index).second)
      throw std::invalid_argument("--devices " + text + ": device " + part + " appears twice");
    if (check_available && index >= available)
      throw std::invalid_argument("--devices " + text + ": there is no device " + part +
                                  (available ? " (this process sees " + std::to_string(available) +
                                                   ": 0.." + std::to_string(available - 1) + ")"
                                             : none));
    devices.push_back(index);
  }
  return devices;
}

std::string cuda_visible_devices_for(int index, const char* parent_visible) {
  if (!parent_visible) return std::to_string(index);
  std::vector<std::string> entries = split(parent_visible, ',');
  if (index >= 0 && size_t(index) < entries.size()) return trim(entries[size_t(index)]);
  // Past the parent's list CUDA would see nothing either: say so with an entry that matches
  // no device, rather than reach a device the parent was not given.
  return "-1";
}

}  // namespace raylab
