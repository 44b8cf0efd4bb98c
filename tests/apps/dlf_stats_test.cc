// dlf-stats end to end: the statistics of a generated dataset agree with the library's on the
// same frames; a folder without ground truth and files of mismatched sizes are errors that
// name the folder or file.
#include <dlf/core/dataset.h>
#include <dlf/core/kitti_png.h>
#include <dlf/core/statistics.h>

#include <gtest/gtest.h>

#include <nlohmann/json.hpp>

#include <filesystem>

#include "tool_fixture.h"

namespace dlf::tooltest {
namespace {

TEST(DlfStatsTest, PrintsAndWritesTheStatisticsOfADataset) {
  if (!fs::exists(BinDir() + "/dlf-stats")) GTEST_SKIP() << "SKIPPED: dlf-stats not built";
  const std::string dir = MakeDataset("stats_tool", 2, 300);
  const ToolRun run =
      RunTool("dlf-stats", "--root " + dir + "/data --json " + dir + "/s.json", dir);
  ASSERT_EQ(run.rc, 0) << run.err;
  EXPECT_NE(run.out.find("flow magnitude"), std::string::npos) << run.out;
  EXPECT_NE(run.out.find("2 frames"), std::string::npos) << run.out;
  const nlohmann::json j = nlohmann::json::parse(ReadText(dir + "/s.json"));
  // Independent of the tool: the same frames through the library.
  GroundTruthStatisticsAccumulator acc;
  for (const std::string id : {"000000", "000001"}) {
    auto gt = ReadOccGroundTruth(dir + "/data", id);
    ASSERT_TRUE(gt.ok()) << gt.message();
    ASSERT_TRUE(acc.Add(gt->u, gt->v, gt->d0, gt->d1).ok());
  }
  const GroundTruthStatistics s = acc.Summary();
  EXPECT_EQ(j.at("frames").get<int>(), 2);
  EXPECT_EQ(j.at("flow_magnitude").at("pixels").get<int64_t>(), s.flow.count);
  EXPECT_GT(s.flow.count,
            2 * 320 * 96 * 9 / 10);  // dense GT: flow everywhere but behind the camera
  EXPECT_DOUBLE_EQ(j.at("d0").at("p50").get<double>(), s.d0.p50);
  EXPECT_DOUBLE_EQ(j.at("flow_above_40").get<double>(), s.flow_above_40);
  // --frames selects.
  const ToolRun one = RunTool("dlf-stats", "--root " + dir + "/data --frames 000001", dir);
  ASSERT_EQ(one.rc, 0) << one.err;
  EXPECT_NE(one.out.find("1 frames"), std::string::npos) << one.out;
}

TEST(DlfStatsTest, FolderWithoutGroundTruthOrWithMismatchedSizesIsAnError) {
  if (!fs::exists(BinDir() + "/dlf-stats")) GTEST_SKIP() << "SKIPPED: dlf-stats not built";
  const std::string dir = testing::MakeTempDir("stats_bad");
  fs::create_directories(dir + "/empty/image_2");
  ToolRun run = RunTool("dlf-stats", "--root " + dir + "/empty", dir);
  EXPECT_EQ(run.rc, 1);
  EXPECT_NE(run.err.find("no ground truth"), std::string::npos) << run.err;
  EXPECT_NE(run.err.find(dir + "/empty"), std::string::npos) << run.err;
  run = RunTool("dlf-stats", "--root " + dir + "/missing", dir);
  EXPECT_EQ(run.rc, 1);
  EXPECT_NE(run.err.find("not found"), std::string::npos) << run.err;

  const std::string bad = dir + "/bad";
  fs::create_directories(bad + "/disp_occ_0");
  fs::create_directories(bad + "/disp_occ_1");
  const cv::Mat a(10, 20, CV_32FC1, cv::Scalar(5.0f)), b(11, 20, CV_32FC1, cv::Scalar(5.0f));
  ASSERT_TRUE(WriteKittiDisparity(bad + "/disp_occ_0/000000_10.png", a).ok());
  ASSERT_TRUE(WriteKittiDisparity(bad + "/disp_occ_1/000000_10.png", b).ok());
  run = RunTool("dlf-stats", "--root " + bad, dir);
  EXPECT_EQ(run.rc, 1);
  EXPECT_NE(run.err.find("disp_occ_1/000000_10.png"), std::string::npos) << run.err;
  EXPECT_NE(run.err.find("20x11"), std::string::npos) << run.err;
  // A corrupt file is named too.
  testing::WriteBytes(bad + "/disp_occ_1/000000_10.png", {1, 2, 3});
  run = RunTool("dlf-stats", "--root " + bad, dir);
  EXPECT_EQ(run.rc, 1);
  EXPECT_NE(run.err.find("disp_occ_1/000000_10.png"), std::string::npos) << run.err;
}

}  // namespace
}  // namespace dlf::tooltest
