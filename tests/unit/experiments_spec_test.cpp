// Spec parsing, validation messages and sweep expansion (no rendering).
#include <gtest/gtest.h>

#include <algorithm>
#include <set>

#include "experiments/spec.h"
#include "experiments/sweep.h"
#include "profiling/metrics_collector.h"

namespace raylab {
namespace {

const char* kSmallSpec = R"({
  // comments are allowed
  "name": "small",
  "scenes": [{"generator": "paper-random", "name": "rand"}],
  "axes": {
    "variant": ["cpu-baseline", "cpu-omp"],
    "spheres": [10, 100],
    "resolution": ["32x18", {"width": 64, "height": 36}],
    "spp": [1, 4],
    "depth": 3
  },
  "repetitions": {"warmup_runs": 0, "min_runs": 2, "max_runs": 4, "min_time_s": 0},
  "references": {"same_seed": true, "converged": {"spp": 16}}
})";

std::string error_of(const std::string& text) {
  try {
    parse_spec(text, "t.json");
  } catch (const SpecError& e) {
    return e.what();
  }
  return "";
}

TEST(ExperimentSpec, ParsesASmallSpec) {
  ExperimentSpec spec = parse_spec(kSmallSpec, "t.json");
  EXPECT_EQ(spec.name, "small");
  ASSERT_EQ(spec.scenes.size(), 1u);
  EXPECT_EQ(spec.scenes[0].name, "rand");
  EXPECT_TRUE(spec.scenes[0].generated());
  EXPECT_EQ(spec.axes.variants.size(), 2u);
  EXPECT_EQ(spec.axes.resolutions[1].width, 64u);
  EXPECT_EQ(spec.axes.depth, std::vector<uint32_t>{3});
  EXPECT_EQ(spec.axes.seeds, std::vector<uint64_t>{1});  // default
  EXPECT_EQ(spec.repetitions.min_runs, 2);
  EXPECT_EQ(spec.repetitions.max_runs, 4);
  EXPECT_TRUE(spec.references.same_seed);
  EXPECT_TRUE(spec.references.converged);
  EXPECT_EQ(spec.references.converged_spp, 16u);
  EXPECT_EQ(spec.metrics_spec, "none");
  EXPECT_TRUE(spec.metrics.empty());
  EXPECT_EQ(spec.metrics_cache_control, "none");  // default: kernel replay
  EXPECT_EQ(spec.sha256.size(), 64u);
}

TEST(ExperimentSpec, ExpandsTheCartesianProduct) {
  ExperimentSpec spec = parse_spec(kSmallSpec, "t.json");
  std::vector<Point> points = expand_sweep(spec);
  ASSERT_EQ(points.size(), 2u * 2 * 2 * 2);  // spheres x variant x resolution x spp
  std::set<std::string> ids;
  for (const Point& p : points) ids.insert(p.id);
  EXPECT_EQ(ids.size(), points.size());
  EXPECT_EQ(points[0].id,
            "scene=rand;spheres=10;variant=cpu-baseline;width=32;height=18;spp=1;depth=3;seed=1");
  // Grouped by scene and sphere count, so a scene is built once per group.
  EXPECT_EQ(*points[7].spheres, 10u);
  EXPECT_EQ(*points[8].spheres, 100u);
  nlohmann::json params = points[0].params(spec);
  EXPECT_EQ(params["scene"], "rand");
  EXPECT_EQ(params["spheres"], 10);
  EXPECT_EQ(params["width"], 32);
  EXPECT_FALSE(params.contains("threads"));
}

TEST(ExperimentSpec, MetricsWithFlushedCaches) {
  ExperimentSpec spec = parse_spec(R"({"name": "m", "scenes": {"generator": "paper-random",
    "spheres": 10}, "axes": {"variant": "cuda-fixed"}, "metrics": "paper",
    "metrics_cache_control": "all"})",
                                   "m.json");
  EXPECT_EQ(spec.metrics_cache_control, "all");
  EXPECT_EQ(parse_cache_control(spec.metrics_cache_control), CacheControl::kAll);
  EXPECT_FALSE(spec.metrics.empty());
}

TEST(ExperimentSpec, SourceAmongTheMetricsAsksForSourceProfiles) {
  auto parse = [](const std::string& metrics) {
    return parse_spec(R"({"name": "s", "scenes": {"generator": "paper-random", "spheres": 10},
      "axes": {"variant": "cuda-fixed"}, "metrics": )" +
                          metrics + "}",
                      "s.json");
  };
  ExperimentSpec alone = parse(R"("source")");
  EXPECT_TRUE(alone.source_profile);
  EXPECT_TRUE(alone.metrics.empty());  // no range-profiler pass of its own
  ExperimentSpec both = parse(R"(["paper", "source"])");
  EXPECT_TRUE(both.source_profile);
  EXPECT_FALSE(both.metrics.empty());
  EXPECT_EQ(std::count(both.metrics.begin(), both.metrics.end(), "source"), 0);
  EXPECT_FALSE(parse(R"("paper")").source_profile);
  EXPECT_THROW(parse(R"("source,nope")"), SpecError);
}

TEST(ExperimentSpec, ExcludeAndOnlyFilters) {
  std::string text = R"({"name": "f", "scenes": {"generator": "paper-random"},
    "axes": {"variant": ["cpu-baseline", "cpu-omp", "cuda-fixed"],
             "spheres": {"from": 10, "to": 100000, "per_decade": 1}},
    "exclude": [{"variant": "cpu-*", "spheres": {"min": 10000}}],
    "only": {"spheres": [10, 1000, 100000]}})";
  ExperimentSpec spec = parse_spec(text, "f.json");
  EXPECT_EQ(spec.axes.spheres, (std::vector<uint32_t>{10, 100, 1000, 10000, 100000}));
  std::vector<Point> points = expand_sweep(spec);
  // spheres 10 and 1000: 3 variants each; 100000: only cuda-fixed.
  ASSERT_EQ(points.size(), 7u);
  EXPECT_EQ(points.back().variant, "cuda-fixed");
  EXPECT_EQ(*points.back().spheres, 100000u);
}

TEST(ExperimentSpec, RangesThreadsAndSceneFiles) {
  std::string text = R"({"name": "r", "scenes": [{"file": "scenes/paper-figure1.json"},
      {"generator": "paper-random", "spheres": [5, 7], "seed": 3}],
    "axes": {"variant": "cpu-omp", "depth": {"from": 1, "to": 10, "step": 3},
             "threads": [1, 2], "seed": [1, 2]},
    "repetitions": 3, "images": true})";
  ExperimentSpec spec = parse_spec(text, "r.json");
  EXPECT_EQ(spec.axes.depth, (std::vector<uint32_t>{1, 4, 7, 10}));
  EXPECT_EQ(spec.scenes[0].name, "paper-figure1");
  EXPECT_EQ(spec.scenes[1].scene_seed, 3u);
  EXPECT_EQ(spec.repetitions.min_runs, 3);
  EXPECT_EQ(spec.repetitions.max_runs, 3);
  EXPECT_TRUE(spec.images.keep);
  std::vector<Point> points = expand_sweep(spec);
  // file scene: 4 depths x 2 threads x 2 seeds; generated: x 2 sphere counts.
  EXPECT_EQ(points.size(), 16u + 32u);
  EXPECT_EQ(points[0].id,
            "scene=paper-figure1;variant=cpu-omp;width=1280;height=720;spp=1;depth=1;seed=1;"
            "threads=1");
  EXPECT_FALSE(points[0].spheres.has_value());
}

TEST(ExperimentSpec, ErrorsNameTheFileAndTheField) {
  const std::string base = R"("scenes": {"generator": "paper-random", "spheres": 10})";
  struct Case {
    std::string text, expected;
  } cases[] = {
      {"{", "t.json: not valid JSON"},
      {R"({"name": "x", "seed": 1e999})", "t.json: not valid JSON"},  // nlohmann's out_of_range
      {R"({"scenes": [], "axes": {}})", "t.json: name: missing"},
      {R"({"name": "x", "axes": {"variant": "a"}})", "t.json: scenes: missing"},
      {R"({"name": "x", )" + base + "}", "t.json: axes: missing"},
      {R"({"name": "x", )" + base + R"(, "axes": {}})", "t.json: axes.variant: missing"},
      {R"({"name": "x", )" + base + R"(, "axes": {"variant": "a", "spp": [1, 0]}})",
       "t.json: axes.spp[1]: 0 is out of range"},
      {R"({"name": "x", )" + base + R"(, "axes": {"variant": "a", "spp": [2, 2]}})",
       "t.json: axes.spp: value 2 appears twice"},
      {R"({"name": "x", )" + base + R"(, "axes": {"variant": "a", "sppp": 1}})",
       "t.json: axes.sppp: unknown field"},
      {R"({"name": "x", )" + base + R"(, "axes": {"variant": "a", "resolution": "12x"}})",
       "t.json: axes.resolution: expected \"WIDTHxHEIGHT\""},
      {R"({"name": "x", )" + base + R"(, "axes": {"variant": "a", "depth": 1.5}})",
       "t.json: axes.depth: expected a whole number"},
      {R"({"name": "x", "scenes": {"generator": "paper-random"}, "axes": {"variant": "a"}})",
       "t.json: scenes.spheres: a generated scene needs a sphere count"},
      {R"({"name": "x", "scenes": [{"generator": "nope"}], "axes": {"variant": "a"}})",
       "t.json: scenes[0].generator: unknown generator 'nope'"},
      {R"({"name": "x", "scenes": [{"file": "a.json", "spheres": 3}], "axes": {"variant": "a"}})",
       "t.json: scenes[0].spheres: only a generated scene"},
      {R"({"name": "x", )" + base + R"(, "axes": {"variant": "a"}, "exclude": [{"colour": 1}]})",
       "t.json: exclude[0].colour: unknown field"},
      {R"({"name": "x", )" + base +
           R"(, "axes": {"variant": "a"}, "repetitions": {"min_runs": 5, "max_runs": 2}})",
       "t.json: repetitions.max_runs: smaller than min_runs"},
      {R"({"name": "x", )" + base +
           R"(, "axes": {"variant": "a"}, "repetitions": {"interleave": "yes"}})",
       "t.json: repetitions.interleave: expected true or false"},
      {R"({"name": "x", )" + base + R"(, "axes": {"variant": "a"}, "metrics": "no_such_metric"})",
       "t.json: metrics: "},
      {R"({"name": "x", )" + base +
           R"(, "axes": {"variant": "a"}, "metrics_cache_control": "some"})",
       "t.json: metrics_cache_control: unknown cache control 'some': use none"},
      {R"({"name": "x", )" + base + R"(, "axes": {"variant": "a"}, "images": {"format": "jpg"}})",
       "t.json: images.format: 'jpg' is not one of"},
      {R"({"name": "x", )" + base + R"(, "axes": {"variant": "a"}, "colour": 1})",
       "t.json: colour: unknown field"},
      {R"({"name": "x", )" + base + R"(, "axes": {"variant": ["a", "b"]}, "baseline": "c"})",
       "t.json: baseline: 'c' is not one of axes.variant"},
      {R"({"name": "x", )" + base + R"(, "axes": {"variant": "a"}, "baseline": 3})",
       "t.json: baseline: "},
  };
  for (const Case& c : cases) {
    std::string message = error_of(c.text);
    EXPECT_EQ(message.rfind(c.expected, 0), 0u)
        << "spec: " << c.text << "\nexpected: " << c.expected << "\ngot: " << message;
  }
}

TEST(ExperimentSpec, BaselineNamesOneOfTheVariants) {
  ExperimentSpec spec = parse_spec(
      R"({"name": "x", "scenes": [{"file": "a.json"}], "axes": {"variant": ["a", "b"]},
          "baseline": "b"})",
      "t.json");
  EXPECT_EQ(spec.baseline, "b");
  EXPECT_EQ(spec.document.value("baseline", ""), "b");  // the reports read it from the header
}

TEST(ExperimentSpec, ShippedSpecsParse) {
  for (const char* name :
       {"paper-table2", "paper-table1", "sweep-spheres", "sweep-depth", "sweep-spp", "quick",
        "quick-gpu", "sweep-spp-paper", "spawn-cost-cpu", "spawn-cost-gpu"}) {
    std::string path = std::string(RAYLAB_SOURCE_DIR) + "/experiments/specs/" + name + ".json";
    ExperimentSpec spec;
    ASSERT_NO_THROW(spec = load_spec_file(path)) << path;
    EXPECT_NO_THROW(check_variant_names(spec)) << path;
    EXPECT_EQ(spec.name, name);
    EXPECT_FALSE(expand_sweep(spec).empty()) << path;
  }
}

// A typo is refused (with the nearest known names); a known variant this build may lack is not.
TEST(ExperimentSpec, UnknownVariantNamesAreRefusedWithADidYouMean) {
  auto check = [](const std::string& axes, const std::string& refs = "false") {
    ExperimentSpec spec = parse_spec(R"({"name": "v", "scenes": {"file": "x.json"}, "axes": {)" +
                                         axes + R"(}, "references": )" + refs + "}",
                                     "t.json");
    spec.path = "t.json";
    try {
      check_variant_names(spec);
    } catch (const SpecError& e) {
      return std::string(e.what());
    }
    return std::string();
  };
  std::string e = check(R"("variant": ["cpu-omp", "cpu-nope"])");
  EXPECT_EQ(
      e.rfind("t.json: axes.variant[1]: unknown variant 'cpu-nope' (did you mean cpu-omp?)", 0), 0u)
      << e;
  EXPECT_NE(e.find("known variants: "), std::string::npos) << e;
  EXPECT_EQ(
      check(R"("variant": "cuda-fixd")")
          .rfind("t.json: axes.variant: unknown variant 'cuda-fixd' (did you mean cuda-fixed?)", 0),
      0u);
  EXPECT_EQ(check(R"("variant": "cpu-omp")", R"({"converged": {"variant": "refrence"}})")
                .rfind("t.json: references.converged.variant: unknown variant 'refrence' (did "
                       "you mean reference?)",
                       0),
            0u);
  EXPECT_EQ(check(R"("variant": "zzz")").find("did you mean"), std::string::npos);
  // Known to raylab, whatever this build has: not refused (their points fail if not built).
  EXPECT_EQ(check(R"("variant": ["cpu-embree", "cuda-bvh-general", "cuda-baseline"])"), "");
}

TEST(ExperimentSpec, OnlyPatternsMatchIds) {
  std::string id = "scene=rand;spheres=10;variant=cpu-omp;width=32;height=18;spp=1;depth=3;seed=1";
  EXPECT_TRUE(id_matches_pattern(id, "variant=cpu-omp"));
  EXPECT_TRUE(id_matches_pattern(id, "spheres=10;*spp=1"));
  EXPECT_FALSE(id_matches_pattern(id, "variant=cuda"));
  EXPECT_FALSE(id_matches_pattern(id, "spheres=100;"));
  EXPECT_FALSE(id_matches_pattern(id, "spheres=1"));  // whole values: not a prefix of 10
  EXPECT_FALSE(id_matches_pattern(id, "variant=cpu"));
  EXPECT_TRUE(id_matches_pattern(id, "variant=cpu-*"));
  EXPECT_TRUE(id_matches_pattern(id, "seed=1"));
  EXPECT_TRUE(id_matches_pattern(id, "scene=rand"));
}

}  // namespace
}  // namespace raylab
