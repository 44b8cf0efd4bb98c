// Demo weights load as a valid network file and are deterministic per seed.
#include <dlf/pipeline/demo_weights.h>

#include <dlf/core/file_util.h>
#include <dlf/network/weights.h>

#include <gtest/gtest.h>

#include "common/test_util.h"

namespace dlf::pipeline {
namespace {

TEST(DemoWeightsTest, LoadsAndIsDeterministic) {
  const std::string dir = dlf::testing::MakeTempDir("demo_weights");
  ASSERT_TRUE(WriteDemoWeights(dir + "/a.safetensors", 5).ok());
  ASSERT_TRUE(WriteDemoWeights(dir + "/b.safetensors", 5).ok());
  ASSERT_TRUE(WriteDemoWeights(dir + "/c.safetensors", 6).ok());
  auto w = network::LoadWeights(dir + "/a.safetensors");
  ASSERT_TRUE(w.ok()) << w.message();
  EXPECT_EQ(w->widths.pyramid, (std::vector<int>{4, 4, 6, 6, 8, 8}));
  EXPECT_EQ(w->tensors.size(), network::ExpectedTensors(w->widths).size());
  EXPECT_NE(w->provenance.find("not a trained model"), std::string::npos);
  std::vector<unsigned char> a, b, c;
  ASSERT_TRUE(ReadFileBytes(dir + "/a.safetensors", &a).ok());
  ASSERT_TRUE(ReadFileBytes(dir + "/b.safetensors", &b).ok());
  ASSERT_TRUE(ReadFileBytes(dir + "/c.safetensors", &c).ok());
  EXPECT_EQ(a, b);
  EXPECT_NE(a, c);
  auto full = WriteDemoWeights(dir + "/full.safetensors", 1, /*small=*/false);
  ASSERT_TRUE(full.ok());
  auto wf = network::LoadWeights(dir + "/full.safetensors");
  ASSERT_TRUE(wf.ok());
  EXPECT_EQ(wf->tensors.size(), 257u);
  EXPECT_FALSE(WriteDemoWeights(dir + "/missing/dir/x.safetensors").ok());
}

}  // namespace
}  // namespace dlf::pipeline
