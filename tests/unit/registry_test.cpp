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

namespace raylab {

TEST(Registry, EveryRegisteredVariantIsKnownWithItsDevice) {
  for (const VariantInfo& v : Registry::instance().variants()) {
    SCOPED_TRACE(v.name);
    const KnownVariant* known = find_known_variant(v.name);
    ASSERT_NE(known, nullptr) << "add it to known_variants() in renderers/registry.cpp";
    EXPECT_EQ(known->device, v.device);
  }
  EXPECT_NE(find_known_variant("cpu-embree"), nullptr);  // known in every build
  EXPECT_NE(find_known_variant("cuda-fixed"), nullptr);
  EXPECT_EQ(find_known_variant("cpu-nope"), nullptr);
}

TEST(Registry, SimilarNamesAreTyposOfKnownOnes) {
  EXPECT_EQ(similar_variant_names("cpu-nope"), std::vector<std::string>{"cpu-omp"});
  EXPECT_EQ(similar_variant_names("cuda-fixd"), std::vector<std::string>{"cuda-fixed"});
  EXPECT_EQ(similar_variant_names("cuda-bvh-generl"), std::vector<std::string>{"cuda-bvh-general"});
  EXPECT_TRUE(similar_variant_names("completely-different").empty());
}

}  // namespace raylab
