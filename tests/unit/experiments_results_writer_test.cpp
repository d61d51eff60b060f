#include <gtest/gtest.h>
#include <unistd.h>

#include <filesystem>
#include <fstream>

#include "experiments/results_writer.h"

namespace raylab {
namespace {

namespace fs = std::filesystem;

class ResultsWriterTest : public ::testing::Test {
 protected:
  void SetUp() override {
    dir_ = fs::temp_directory_path() /
           ("raylab_rw_" + std::to_string(::getpid()) + "_" +
            ::testing::UnitTest::GetInstance()->current_test_info()->name());
    fs::remove_all(dir_);
    fs::create_directories(dir_);
    path_ = (dir_ / "r.json").string();
  }
  void TearDown() override { fs::remove_all(dir_); }
  nlohmann::json header() const {
    return {{"schema", "raylab-results"},
            {"schema_version", 1},
            {"experiment", {{"name", "t"}}},
            {"environment", {{"date", "x"}}}};
  }
  fs::path dir_;
  std::string path_;
};

TEST_F(ResultsWriterTest, JsonLinesWhileRunningThenADocument) {
  {
    ResultsWriter w(path_, header());
    w.append({{"id", "a"}, {"status", "ok"}});
    w.append({{"id", "b"}, {"status", "failed"}, {"error", "why"}});
    ASSERT_TRUE(fs::exists(jsonl_path_for(path_)));
    ResultsFile partial = read_results(path_);
    EXPECT_TRUE(partial.from_jsonl);
    ASSERT_EQ(partial.records.size(), 2u);
    EXPECT_EQ(partial.header["experiment"]["name"], "t");
    w.finish({{"clocks", {{"throttled", false}}}}, true);
  }
  EXPECT_FALSE(fs::exists(jsonl_path_for(path_)));
  ResultsFile done = read_results(path_);
  EXPECT_FALSE(done.from_jsonl);
  EXPECT_TRUE(done.complete);
  ASSERT_EQ(done.records.size(), 2u);
  EXPECT_EQ(done.records[1]["error"], "why");
  EXPECT_EQ(done.header["environment"]["date"], "x");
  EXPECT_EQ(done.header["environment"]["clocks"]["throttled"], false);
}

TEST_F(ResultsWriterTest, ACutShortLastLineIsSkipped) {
  {
    ResultsWriter w(path_, header(), {{{"id", "a"}}});
    w.append({{"id", "b"}});
  }
  std::ofstream(jsonl_path_for(path_), std::ios::app) << R"({"id": "c", "stat)";
  ResultsFile f = read_results(path_);
  EXPECT_EQ(f.records.size(), 2u);
  EXPECT_EQ(f.skipped_lines, 1u);
}

TEST_F(ResultsWriterTest, MissingOrForeignFilesAreErrorsNamingTheFile) {
  EXPECT_FALSE(results_exist(path_));
  try {
    read_results(path_);
    FAIL();
  } catch (const std::runtime_error& e) {
    EXPECT_NE(std::string(e.what()).find(path_), std::string::npos);
  }
  std::ofstream(path_) << R"({"schema": "other"})";
  EXPECT_THROW(read_results(path_), std::runtime_error);
}

// Fields of the wrong type, and numbers no double holds, are errors naming the file, not
// nlohmann's type or range errors (found by scripts/fuzz.sh; tests/fuzz/regressions/results/
// holds the inputs).
TEST(ResultsReader, WrongTypesAreErrorsNamingTheFile) {
  for (const char* text :
       {R"({"schema": 1})", R"({"schema": "raylab-results", "records": [1]})",
        R"({"schema": "raylab-results", "records": [{"id": 3}]})",
        R"({"schema": "raylab-results", "records": [{"status": "ok"}]})",
        R"({"schema": "raylab-results", "records": {"id": "a"}})",
        R"({"schema": "raylab-results", "complete": "yes"})",
        R"({"schema": "raylab-results", "records": [{"id": "a", "x": 1e999}]})"}) {
    try {
      parse_results_document(text, "r.json");
      ADD_FAILURE() << text;
    } catch (const std::runtime_error& e) {
      EXPECT_EQ(std::string(e.what()).rfind("r.json: ", 0), 0u) << e.what();
    }
  }
  EXPECT_THROW(parse_results_jsonl("{\"schema\": [1]}\n", "r.jsonl"), std::runtime_error);
  // In JSON lines a line that is not an object with a string id is skipped, as a cut-short one is.
  const ResultsFile f = parse_results_jsonl(
      "{\"schema\": \"raylab-results\"}\n{\"id\": 2}\n[1]\n{\"id\": \"a\"}\n", "r.jsonl");
  ASSERT_EQ(f.records.size(), 1u);
  EXPECT_EQ(f.records[0]["id"], "a");
  EXPECT_EQ(f.skipped_lines, 2u);
}

}  // namespace
}  // namespace raylab
