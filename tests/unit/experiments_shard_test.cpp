// --shard K/N: parsing, and that the shards of a plan cover every point exactly once.
#include <gtest/gtest.h>

#include <map>
#include <set>
#include <stdexcept>

#include "experiments/runner.h"
#include "experiments/shard.h"
#include "experiments/spec.h"

namespace raylab {
namespace {

// 2 scenes x 3 variants x 2 spp x 2 seeds, less the excluded ones: 22 points, not a multiple of
// most shard counts.
const char* kSpec = R"({
  "name": "sharded",
  "scenes": [{"generator": "paper-random", "name": "a", "spheres": [10, 20]}],
  "axes": {"variant": ["cpu-baseline", "cpu-omp", "cpu-bvh"], "resolution": "8x8",
           "spp": [1, 2], "seed": [1, 2]},
  "exclude": [{"variant": "cpu-bvh", "spheres": 20, "spp": 2}]
})";

TEST(Shard, ParsesKOverN) {
  EXPECT_EQ(parse_shard("1/1"), (Shard{1, 1}));
  EXPECT_EQ(parse_shard("3/4"), (Shard{3, 4}));
  EXPECT_EQ(parse_shard("4/4").text(), "4/4");
  for (const char* bad :
       {"0/4", "5/4", "1/0", "4", "/4", "1/", "a/b", " 1/4", "1/4x", "-1/4", "+1/4", "1//4", ""})
    EXPECT_THROW(parse_shard(bad), std::invalid_argument) << bad;
  try {
    parse_shard("0/3");
  } catch (const std::invalid_argument& e) {
    EXPECT_NE(std::string(e.what()).find("count from 1"), std::string::npos) << e.what();
  }
}

TEST(Shard, JsonRoundTrip) {
  EXPECT_EQ(shard_from_json(to_json(Shard{2, 5})), (Shard{2, 5}));
  EXPECT_EQ(shard_from_json(nullptr), std::nullopt);
  EXPECT_EQ(shard_from_json({{"index", 6}, {"count", 5}}), std::nullopt);
}

TEST(Shard, EveryPointInExactlyOneShard) {
  ExperimentSpec spec = parse_spec(kSpec, "sharded.json");
  RunOptions whole_options;
  Plan whole = make_plan(spec, whole_options);
  ASSERT_EQ(whole.points.size(), 22u);
  for (int n = 1; n <= 9; ++n) {
    SCOPED_TRACE("N = " + std::to_string(n));
    std::map<std::string, int> seen;
    size_t smallest = SIZE_MAX, largest = 0;
    for (int k = 1; k <= n; ++k) {
      RunOptions options;
      options.shard = Shard{k, n};
      Plan part = make_plan(spec, options);
      EXPECT_EQ(part.shard, options.shard);
      EXPECT_EQ(part.points_before_shard, whole.points.size());
      for (const Point& p : part.points) ++seen[p.id];
      smallest = std::min(smallest, part.points.size());
      largest = std::max(largest, part.points.size());
    }
    ASSERT_EQ(seen.size(), whole.points.size());  // no gaps (and no stray ids)
    for (const Point& p : whole.points) EXPECT_EQ(seen[p.id], 1) << p.id;  // no overlaps
    EXPECT_LE(largest - smallest, 1u);                                     // balanced
  }
}

TEST(Shard, AppliesAfterOnly) {
  ExperimentSpec spec = parse_spec(kSpec, "sharded.json");
  RunOptions only;
  only.only_patterns = {"variant=cpu-omp"};
  Plan filtered = make_plan(spec, only);
  ASSERT_EQ(filtered.points.size(), 8u);
  std::set<std::string> covered;
  for (int k = 1; k <= 3; ++k) {
    RunOptions options = only;
    options.shard = Shard{k, 3};
    for (const Point& p : make_plan(spec, options).points) {
      EXPECT_NE(p.id.find("variant=cpu-omp"), std::string::npos) << p.id;
      EXPECT_TRUE(covered.insert(p.id).second) << p.id;
    }
  }
  EXPECT_EQ(covered.size(), 8u);
}

}  // namespace
}  // namespace raylab
