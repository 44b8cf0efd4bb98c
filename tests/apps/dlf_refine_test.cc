// dlf-refine end to end: it refines an estimate folder written by dlf-run, and its summary
// records every option that shaped the result (the one-truth issue, item 3).
#include "apps/tool_fixture.h"

#include <nlohmann/json.hpp>

#include <gtest/gtest.h>

namespace dlf::tooltest {
namespace {

TEST(DlfRefineTest, RefinesAnEstimateFolderAndRecordsItsOptions) {
  const std::string dir = MakeDataset("dlf_refine", 1);
  ToolRun r = RunTool("dlf-run",
                      "--root " + dir + "/data --out " + dir + "/run " + FastFlags(dir) +
                          " --methods conventional",
                      dir);
  ASSERT_EQ(r.rc, 0) << r.err;
  r = RunTool("dlf-refine",
              "--root " + dir + "/data --init " + dir + "/run/conventional --out " + dir +
                  "/refined --levels 1 --iterations 2 --threads 1",
              dir);
  ASSERT_EQ(r.rc, 0) << r.err;
  EXPECT_TRUE(fs::is_regular_file(dir + "/refined/flow/000000_10.png"));
  EXPECT_TRUE(fs::is_regular_file(dir + "/refined/disp_1/000000_10.png"));
  const auto j = nlohmann::json::parse(ReadText(dir + "/refined/refine/000000.json"));
  EXPECT_EQ(j["options"]["refinement"]["levels"].get<int>(), 1);
  EXPECT_EQ(j["options"]["refinement"]["anchor_d0_tolerance_px"].get<double>(), 0.5);
  EXPECT_EQ(j["options"]["anchor_densify"].get<std::string>(), "geonn");  // the pipeline's default
  EXPECT_TRUE(j["refinement"].is_object());
}

}  // namespace
}  // namespace dlf::tooltest
