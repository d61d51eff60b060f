// --shard K/N: a deterministic part of a sweep, so that N separate jobs (cluster array jobs,
// several machines) run disjoint parts whose results `raylab merge` puts back together.
// Shards are numbered from 1. Point i of the plan (0-based, in expansion order after the
// spec's filters and --only) belongs to shard (i mod N) + 1: every point is in exactly one
// shard, shard sizes differ by at most one, and the costly points (expansion order keeps
// similar points together) are spread over all shards rather than left to the last one.
// Every shard must be run with the same spec and the same --only patterns.
#pragma once

#include <cstddef>
#include <nlohmann/json.hpp>
#include <optional>
#include <string>

namespace raylab {

struct Shard {
  int index = 1;  // 1..count
  int count = 1;
  bool contains(size_t position) const { return int(position % size_t(count)) + 1 == index; }
  std::string text() const { return std::to_string(index) + "/" + std::to_string(count); }
  bool operator==(const Shard&) const = default;
};

// "2/4" -> {2, 4}. Throws std::invalid_argument saying what is wrong.
Shard parse_shard(const std::string& text);

// {"index": K, "count": N}, as the results header records it; from_json returns nullopt for
// null or anything else that is not such an object.
nlohmann::json to_json(const Shard& shard);
std::optional<Shard> shard_from_json(const nlohmann::json& j);

}  // namespace raylab
