// libFuzzer target: the results reader, as a document and as JSON lines (fuzz_checks.h says
// what it must do).
#include <cstdio>
#include <cstdlib>

#include "tests/fuzz/fuzz_checks.h"

extern "C" int LLVMFuzzerTestOneInput(const uint8_t* data, size_t size) {
  const std::string problem =
      raylab::fuzz::check_results(std::string(reinterpret_cast<const char*>(data), size));
  if (!problem.empty()) {
    std::fprintf(stderr, "results_fuzzer: %s\n", problem.c_str());
    std::abort();
  }
  return 0;
}
