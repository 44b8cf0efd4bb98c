// dlf-infer finds the default model as dlf-run does: $DLF_MODEL first, then the installed or
// source-tree models/ folder; --weights overrides.
#include "apps/tool_fixture.h"

#include <nlohmann/json.hpp>

#include <cstdio>
#include <cstdlib>

namespace dlf::tooltest {
namespace {

TEST(DlfInferTest, UsesTheDefaultModelWithoutWeights) {
  const std::string dir = MakeDataset("dlf_infer", 1, 500);
  const std::string demo = dir + "/demo.safetensors";
  ASSERT_EQ(setenv("DLF_MODEL", demo.c_str(), 1), 0);
  ToolRun r = RunTool("dlf-infer", "--root " + dir + "/data --out " + dir + "/a --threads 1", dir);
  unsetenv("DLF_MODEL");
  ASSERT_EQ(r.rc, 0) << r.err;
  EXPECT_EQ(nlohmann::json::parse(ReadText(dir + "/a/timing.json"))["weights"].get<std::string>(),
            demo);
  EXPECT_TRUE(fs::exists(dir + "/a/flow/000000_10.png"));
  // Its d0 is scored against its own LiDAR (the demo weights do not honour it: a warning with
  // the share, the same share in timing.json).
  const auto frame = nlohmann::json::parse(ReadText(dir + "/a/timing.json"))["frames"]["000000"];
  EXPECT_EQ(frame["lidar_points"].get<int>(), 500);
  const double share = frame["lidar_disagreeing_percent"].get<double>();
  char expect[64];
  std::snprintf(expect, sizeof expect, "at %.1f %% of the 500 points", share);
  EXPECT_GT(share, 5.0);
  EXPECT_NE(r.err.find(expect), std::string::npos) << r.err;
  // An explicit --weights wins; a missing file is an error naming it.
  r = RunTool("dlf-infer",
              "--root " + dir + "/data --out " + dir + "/b --weights " + dir + "/none.safetensors",
              dir);
  EXPECT_EQ(r.rc, 1);
  EXPECT_NE(r.err.find(dir + "/none.safetensors"), std::string::npos) << r.err;
}

}  // namespace
}  // namespace dlf::tooltest
