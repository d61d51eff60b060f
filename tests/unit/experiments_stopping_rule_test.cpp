#include <gtest/gtest.h>

#include "experiments/sha256.h"
#include "experiments/stopping_rule.h"

namespace raylab {
namespace {

TEST(StoppingRule, Stats) {
  SampleStats s = compute_stats({3, 1, 2, 4});
  EXPECT_DOUBLE_EQ(s.median, 2.5);
  EXPECT_DOUBLE_EQ(s.mean, 2.5);
  EXPECT_DOUBLE_EQ(s.min, 1);
  EXPECT_DOUBLE_EQ(s.max, 4);
  EXPECT_NEAR(s.stddev, 1.2909944, 1e-6);
  EXPECT_NEAR(s.rel_noise, 1.2909944 / 2.5, 1e-6);
  EXPECT_DOUBLE_EQ(compute_stats({5}).stddev, 0);
  EXPECT_THROW(compute_stats({}), std::invalid_argument);
}

TEST(StoppingRule, NeedsMinRunsMinTimeAndLowNoise) {
  StoppingRule rule{1, 3, 10, 0.01, 0.05, 60};
  EXPECT_FALSE(should_stop(rule, {10, 10}, 0.1, 0.01).stop);  // fewer than min_runs
  StopDecision d = should_stop(rule, {10, 10, 10}, 0.1, 0.01);
  EXPECT_TRUE(d.stop);
  EXPECT_FALSE(d.timed_out);
  EXPECT_EQ(d.reason, "target noise reached");
  EXPECT_FALSE(should_stop(rule, {10, 20, 5}, 0.1, 0.01).stop);  // noisy: keep going
  rule.min_time_s = 1;
  EXPECT_FALSE(should_stop(rule, {10, 10, 10}, 0.1, 0.01).stop);  // 30 ms < 1 s measured
}

TEST(StoppingRule, MaxRunsAndTimeLimit) {
  StoppingRule rule{0, 2, 4, 0, 0.0001, 1.0};
  EXPECT_EQ(should_stop(rule, {10, 20, 5, 7}, 0.1, 0.01).reason, "max runs reached");
  // The next run would end past the limit: stop before it.
  StopDecision d = should_stop(rule, {300, 500, 400}, 0.8, 0.4);
  EXPECT_TRUE(d.stop);
  EXPECT_FALSE(d.timed_out);
  EXPECT_NE(d.reason.find("time limit reached"), std::string::npos);
  // Not even min_runs fit: the point failed.
  StopDecision t = should_stop(rule, {900}, 0.9, 0.9);
  EXPECT_TRUE(t.stop);
  EXPECT_TRUE(t.timed_out);
  EXPECT_EQ(t.reason.rfind("timeout:", 0), 0u);
}

TEST(Sha256, KnownDigests) {
  EXPECT_EQ(sha256_hex(""), "e3b0c44298fc1c149afbf4c8996fb92427ae41e4649b934ca495991b7852b855");
  EXPECT_EQ(sha256_hex("abc"), "ba7816bf8f01cfea414140de5dae2223b00361a396177a9cb410ff61f20015ad");
  EXPECT_EQ(sha256_hex(std::string(1000, 'a')),
            "41edece42d63e8d9bf515a9ba6932e1c20cbc9f5a5d134645adb5db1b9737ea3");
}

}  // namespace
}  // namespace raylab
