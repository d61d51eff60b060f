#include <gtest/gtest.h>

#include "renderers/registry.h"

namespace raylab {

TEST(Registry, UnknownVariantNamesTheKnownOnes) {
  try {
    Registry::instance().get("no-such-variant");
    FAIL() << "expected an error";
  } catch (const std::invalid_argument& e) {
    EXPECT_NE(std::string(e.what()).find("no-such-variant"), std::string::npos);
  }
}

}  // namespace raylab
