// Fuzz-style robustness: truncated and mutated versions of every shipped scene (and of its OBJ
// meshes) must either load or fail with a SceneError naming the file; never crash, hang or throw
// anything else. Deterministic (fixed seeds), so a failure reproduces.
#include <gtest/gtest.h>

#include <algorithm>
#include <chrono>
#include <filesystem>
#include <fstream>
#include <random>
#include <sstream>

#include "renderers/scene/obj_mesh.h"
#include "renderers/scene/scene_json.h"
#include "renderers/scene/validate.h"

namespace raylab {
namespace {

const std::string kScenes = std::string(RAYLAB_SOURCE_DIR) + "/scenes";

std::string read_text(const std::string& path) {
  std::ifstream in(path, std::ios::binary);
  std::stringstream ss;
  ss << in.rdbuf();
  return ss.str();
}

std::vector<std::string> files_with(const std::string& folder, const std::string& extension) {
  std::vector<std::string> files;
  for (const auto& entry : std::filesystem::recursive_directory_iterator(folder))
    if (entry.path().extension() == extension) files.push_back(entry.path().string());
  std::sort(files.begin(), files.end());
  return files;
}

// Loads `text`; fails the test on anything but success or a well-formed SceneError.
void expect_clean_outcome(const std::string& text, const std::string& base_dir,
                          const std::string& what) {
  try {
    const Scene scene = load_scene_text(text, "fuzz.json", base_dir);
    const std::vector<std::string> problems = validate_scene(scene);
    ASSERT_TRUE(problems.empty()) << what
                                  << ": loaded a scene that fails validation: " << problems[0];
  } catch (const SceneError& e) {
    const std::string message = e.what();
    ASSERT_EQ(message.rfind("fuzz.json: ", 0), 0u) << what << ": " << message;
    // Every line names the file.
    for (size_t at = message.find('\n'); at != std::string::npos; at = message.find('\n', at + 1))
      ASSERT_EQ(message.compare(at + 1, 11, "fuzz.json: "), 0) << what << ": " << message;
  } catch (const std::exception& e) {
    FAIL() << what << ": threw something other than SceneError: " << e.what();
  } catch (...) {
    FAIL() << what << ": threw a non-exception";
  }
}

// Replacements that hit the parser's and the checker's edge cases.
const char* const kTokens[] = {"",     "0",       "-1",   "1e999", "-0",       "null",
                               "true", "\"x\"",   "[]",   "{}",    "[[",       "]",
                               "}",    ",",       ":",    "\"",    "1e-60",    "4294967296",
                               "NaN",  "\\u0000", "\xff", "[1,2]", "{\"a\":1}"};

std::string mutate(const std::string& text, std::mt19937& rng) {
  std::string s = text;
  const int edits = 1 + int(rng() % 3);
  for (int e = 0; e < edits && !s.empty(); ++e) {
    const size_t at = rng() % s.size();
    switch (rng() % 6) {
      case 0:
        s[at] = char(rng() % 256);
        break;  // random byte
      case 1:
        s.erase(at, 1 + rng() % 8);
        break;  // delete a few
      case 2:
        s.insert(at, kTokens[rng() % std::size(kTokens)]);
        break;   // insert a token
      case 3: {  // replace a number
        const size_t start = s.find_first_of("0123456789", at);
        if (start == std::string::npos) break;
        const size_t end = s.find_first_not_of("0123456789.e-+", start);
        s.replace(start, (end == std::string::npos ? s.size() : end) - start,
                  kTokens[rng() % std::size(kTokens)]);
        break;
      }
      case 4: {  // duplicate a span
        const size_t length = std::min<size_t>(1 + rng() % 64, s.size() - at);
        s.insert(at, s.substr(at, length));
        break;
      }
      default: {  // swap a quoted field name for another known one
        static const char* const kNames[] = {"\"radius\"", "\"material\"", "\"center\"",
                                             "\"camera\"", "\"look_at\"",  "\"samples\"",
                                             "\"obj\"",    "\"faces\"",    "\"sphere_array\""};
        const size_t quote = s.find('"', at);
        if (quote == std::string::npos) break;
        const size_t close = s.find('"', quote + 1);
        if (close == std::string::npos) break;
        s.replace(quote, close - quote + 1, kNames[rng() % std::size(kNames)]);
        break;
      }
    }
  }
  return s;
}

TEST(SceneFuzz, TruncatedScenes) {
  for (const std::string& file : files_with(kScenes, ".json")) {
    const std::string text = read_text(file);
    const std::string folder = std::filesystem::path(file).parent_path().string();
    // Every cut for small files; evenly spread cuts (plus the ends) for large ones.
    const size_t step = std::max<size_t>(1, text.size() / 1500);
    for (size_t cut = 0; cut < text.size(); cut += step)
      expect_clean_outcome(text.substr(0, cut), folder, file + " cut at " + std::to_string(cut));
    expect_clean_outcome(text.substr(0, text.size() - 1), folder, file + " without its last byte");
  }
}

TEST(SceneFuzz, MutatedScenes) {
  const auto deadline = std::chrono::steady_clock::now() + std::chrono::seconds(60);
  for (const std::string& file : files_with(kScenes, ".json")) {
    const std::string text = read_text(file);
    const std::string folder = std::filesystem::path(file).parent_path().string();
    std::mt19937 rng(uint32_t(std::hash<std::string>{}(std::filesystem::path(file).filename())));
    const int rounds = text.size() > 20000 ? 300 : 3000;
    for (int i = 0; i < rounds; ++i) {
      expect_clean_outcome(mutate(text, rng), folder, file + " mutation " + std::to_string(i));
      if (HasFatalFailure()) return;
    }
    // A hang would show as this budget running out long before ctest's timeout.
    ASSERT_LT(std::chrono::steady_clock::now(), deadline) << "fuzzing is far too slow";
  }
}

TEST(SceneFuzz, MutatedObjMeshes) {
  for (const std::string& file : files_with(kScenes, ".obj")) {
    const std::string text = read_text(file);
    std::mt19937 rng(99);
    for (int i = 0; i < 3000; ++i) {
      const std::string mutated =
          i % 10 == 0 ? text.substr(0, rng() % (text.size() + 1)) : mutate(text, rng);
      try {
        const ObjMesh mesh = parse_obj_mesh(mutated, "fuzz.obj");
        if (!mesh.errors.empty()) {
          for (const std::string& e : mesh.errors) ASSERT_EQ(e.rfind("fuzz.obj", 0), 0u) << e;
          continue;
        }
        ASSERT_EQ(mesh.triangles.size(), mesh.triangle_line.size());
        for (const auto& t : mesh.triangles)
          for (uint32_t v : t) ASSERT_LT(v, mesh.positions.size());
      } catch (...) {
        FAIL() << file << " mutation " << i << ": parse_obj_mesh threw";
      }
    }
  }
}

}  // namespace
}  // namespace raylab
