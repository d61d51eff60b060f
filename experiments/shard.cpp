#include "experiments/shard.h"

#include <cctype>
#include <stdexcept>

namespace raylab {

namespace {

// Digits only: stoi would accept " 2", "+2" and "2x".
std::optional<int> whole_number(const std::string& text) {
  if (text.empty() || text.size() > 6) return std::nullopt;
  for (char c : text)
    if (!std::isdigit(static_cast<unsigned char>(c))) return std::nullopt;
  return std::stoi(text);
}

}  // namespace

Shard parse_shard(const std::string& text) {
  auto slash = text.find('/');
  std::optional<int> k, n;
  if (slash != std::string::npos) {
    k = whole_number(text.substr(0, slash));
    n = whole_number(text.substr(slash + 1));
  }
  if (!k || !n)
    throw std::invalid_argument("--shard " + text +
                                ": expected K/N such as 1/4 (shards count from 1)");
  if (*n < 1 || *k < 1 || *k > *n)
    throw std::invalid_argument("--shard " + text + ": K must be in 1.." + std::to_string(*n) +
                                " (shards count from 1)");
  return Shard{*k, *n};
}

nlohmann::json to_json(const Shard& shard) {
  return {{"index", shard.index}, {"count", shard.count}};
}

std::optional<Shard> shard_from_json(const nlohmann::json& j) {
  if (!j.is_object() || !j.contains("index") || !j.contains("count")) return std::nullopt;
  if (!j["index"].is_number_integer() || !j["count"].is_number_integer()) return std::nullopt;
  Shard s{j["index"].get<int>(), j["count"].get<int>()};
  if (s.count < 1 || s.index < 1 || s.index > s.count) return std::nullopt;
  return s;
}

}  // namespace raylab
