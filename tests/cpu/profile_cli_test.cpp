// `raylab profile` from the command line, as a user meets it without a GPU: the catalog, the
// CPU counters, and one clear line with a non-zero exit for what cannot run here.
#include <gtest/gtest.h>

#include <fstream>
#include <nlohmann/json.hpp>
#include <string>

#include "profiling/gpu_devices.h"
#include "tests/support/raylab_process.h"

namespace raylab {
namespace {

using nlohmann::json;

class ProfileCli : public testing::RaylabProcessTest {
 protected:
  const std::string scene_ = RAYLAB_SOURCE_DIR "/scenes/paper-figure1.json";
};

TEST_F(ProfileCli, ListsTheCatalogWithTheTextureUnitsL2Rates) {
  const std::string out = (dir_ / "catalog.json").string();
  ASSERT_EQ(run({"profile", "--list-metrics", "--json", out}), 0) << log();
  json catalog = json::parse(std::ifstream(out))["catalog"];
  bool found = false;
  for (const json& m : catalog)
    if (m["name"] == "l2_tex_read_hit_rate") {
      found = true;
      EXPECT_EQ(m["formula"],
                "100 * lts__t_sectors_srcunit_tex_op_read_lookup_hit.sum / "
                "lts__t_sectors_srcunit_tex_op_read.sum");
      EXPECT_EQ(m["is_percentage"], true);
    }
  EXPECT_TRUE(found);
}

TEST_F(ProfileCli, CalibrationTakesNoSceneOrVariant) {
  EXPECT_EQ(run({"profile", "--calibration", "--variant", "cuda-fixed"}), 2);
  EXPECT_NE(log().find("--calibration runs its own kernels: it takes no --scene or --variant"),
            std::string::npos)
      << log();
}

TEST_F(ProfileCli, CalibrationWithoutAGpuSaysSoAndWritesNothing) {
  if (!query_gpus().devices.empty()) GTEST_SKIP() << "a GPU is here";
  const std::string out = (dir_ / "calibration.json").string();
  EXPECT_EQ(run({"profile", "--calibration", "--json", out}), 1);
  EXPECT_NE(log().find("--calibration needs a GPU: "), std::string::npos) << log();
  EXPECT_FALSE(std::filesystem::exists(out));
}

TEST_F(ProfileCli, ACpuVariantAskedForGpuMetricsIsRefused) {
  EXPECT_NE(run({"profile", "--scene", scene_, "--variant", "cpu-baseline", "--metrics", "paper"}),
            0);
  EXPECT_NE(log().find("runs on the CPU: GPU metrics do not apply"), std::string::npos) << log();
}

TEST_F(ProfileCli, ACpuVariantGetsItsCounters) {
  const std::string out = (dir_ / "cpu.json").string();
  ASSERT_EQ(run({"profile", "--scene", scene_, "--variant", "cpu-baseline", "--width", "32",
                 "--height", "18", "--spp", "1", "--json", out}),
            0)
      << log();
  json doc = json::parse(std::ifstream(out));
  EXPECT_EQ(doc["device"], "cpu");
  EXPECT_GT(doc["cpu"]["wall_ms"].get<double>(), 0);
}

}  // namespace
}  // namespace raylab
