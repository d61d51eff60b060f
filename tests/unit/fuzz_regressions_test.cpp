// Every input the loaders' fuzzers ever broke (scripts/fuzz.sh; tests/fuzz/regressions/TARGET/,
// one file each, named after what it broke), replayed through the same checks the fuzz targets
// make (tests/fuzz/fuzz_checks.h): each must now keep the loader's promise.
#include <gtest/gtest.h>

#include <algorithm>
#include <filesystem>
#include <fstream>
#include <sstream>

#include "tests/fuzz/fuzz_checks.h"

namespace raylab {
namespace {

const std::string kRegressions = std::string(RAYLAB_SOURCE_DIR) + "/tests/fuzz/regressions/";

std::vector<std::filesystem::path> inputs(const std::string& target) {
  std::vector<std::filesystem::path> files;
  if (!std::filesystem::is_directory(kRegressions + target)) return files;  // none found yet
  for (const auto& e : std::filesystem::directory_iterator(kRegressions + target))
    if (e.is_regular_file() && e.path().filename().string()[0] != '.') files.push_back(e.path());
  std::sort(files.begin(), files.end());
  return files;
}

std::string read_bytes(const std::filesystem::path& path) {
  std::ifstream in(path, std::ios::binary);
  std::stringstream ss;
  ss << in.rdbuf();
  return ss.str();
}

TEST(FuzzRegressions, SceneJson) {
  for (const auto& f : inputs("scene_json"))
    EXPECT_EQ(fuzz::check_scene_json(read_bytes(f), std::string(RAYLAB_SOURCE_DIR) + "/scenes"), "")
        << f.filename();
}

TEST(FuzzRegressions, Obj) {
  for (const auto& f : inputs("obj")) EXPECT_EQ(fuzz::check_obj(read_bytes(f)), "") << f.filename();
}

TEST(FuzzRegressions, Results) {
  for (const auto& f : inputs("results"))
    EXPECT_EQ(fuzz::check_results(read_bytes(f)), "") << f.filename();
}

// The checks themselves can fail: a SceneError that names no file, an OBJ error without the
// file, a results reader that throws a type error, are what they exist to catch.
TEST(FuzzRegressions, ChecksCanFail) {
  EXPECT_EQ(fuzz::check_scene_json("{}", "."), "");  // a SceneError naming fuzz.json: fine
  EXPECT_FALSE(fuzz::every_line_names("other.json: x\nfuzz.json: y", "fuzz.json: "));
  EXPECT_TRUE(fuzz::every_line_names("fuzz.json: x\nfuzz.json: y", "fuzz.json: "));
  EXPECT_EQ(fuzz::check_obj("v 0 0 0\nv 1 0 0\nv 0 1 0\nf 1 2 3\n"), "");
  EXPECT_EQ(fuzz::check_results(R"({"schema": "raylab-results", "records": []})"), "");
}

}  // namespace
}  // namespace raylab
