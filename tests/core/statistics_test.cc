#include <dlf/core/statistics.h>

#include <dlf/core/dataset.h>
#include <dlf/core/kitti_png.h>

#include <gtest/gtest.h>

#include <cmath>
#include <filesystem>

#include "common/test_util.h"

namespace dlf {
namespace {

cv::Mat Plane(int rows, int cols, float v) { return cv::Mat(rows, cols, CV_32FC1, cv::Scalar(v)); }

// Values 1, 2, ..., 100 px: nearest-rank p10 = 10, p50 = 50, p90 = 90, p99 = 99, mean 50.5.
TEST(StatisticsTest, NearestRankPercentilesOfKnownValues) {
  cv::Mat d0(10, 10, CV_32FC1);
  for (int i = 0; i < 100; ++i) d0.at<float>(i / 10, i % 10) = static_cast<float>(i + 1);
  GroundTruthStatisticsAccumulator acc;
  ASSERT_TRUE(acc.Add(cv::Mat(), cv::Mat(), d0, cv::Mat()).ok());
  const GroundTruthStatistics s = acc.Summary();
  EXPECT_EQ(s.frames, 1);
  EXPECT_EQ(s.d0.count, 100);
  EXPECT_DOUBLE_EQ(s.d0.mean, 50.5);
  const double tol = 1.0 / 512;
  EXPECT_NEAR(s.d0.p10, 10, tol);
  EXPECT_NEAR(s.d0.p50, 50, tol);
  EXPECT_NEAR(s.d0.p90, 90, tol);
  EXPECT_NEAR(s.d0.p99, 99, tol);
  EXPECT_DOUBLE_EQ(s.d0_above_100, 0.0);  // strictly above: 100 itself does not count
  EXPECT_EQ(s.flow.count, 0);
  EXPECT_TRUE(std::isnan(s.flow.p50));
  EXPECT_TRUE(std::isnan(s.flow_above_40));
}

// Flow (3, 4) -> 5 px, (30, 40) -> 50 px, (0, 120) -> 120 px; NaN pixels are skipped;
// |d1 - d0| from both planes where both are finite.
TEST(StatisticsTest, FlowMagnitudeDisparityChangeAndShares) {
  cv::Mat u = Plane(1, 4, 3), v = Plane(1, 4, 4);
  u.at<float>(0, 1) = 30, v.at<float>(0, 1) = 40;
  u.at<float>(0, 2) = 0, v.at<float>(0, 2) = 120;
  u.at<float>(0, 3) = kInvalid;
  cv::Mat d0 = Plane(1, 4, 20), d1 = Plane(1, 4, 21.5f);
  d1.at<float>(0, 0) = kInvalid;
  d0.at<float>(0, 3) = 150;
  GroundTruthStatisticsAccumulator acc;
  ASSERT_TRUE(acc.Add(u, v, d0, d1).ok());
  const GroundTruthStatistics s = acc.Summary();
  EXPECT_EQ(s.flow.count, 3);
  EXPECT_NEAR(s.flow.mean, (5.0 + 50.0 + 120.0) / 3, 1e-6);
  EXPECT_NEAR(s.flow.p50, 50, 1.0 / 512);
  EXPECT_NEAR(s.flow.p99, 120, 1.0 / 512);
  EXPECT_DOUBLE_EQ(s.flow_above_40, 2.0 / 3);
  EXPECT_DOUBLE_EQ(s.flow_above_100, 1.0 / 3);
  EXPECT_EQ(s.disparity_change.count, 3);
  EXPECT_NEAR(s.disparity_change.p50, 1.5, 1.0 / 512);
  EXPECT_EQ(s.d0.count, 4);
  EXPECT_DOUBLE_EQ(s.d0_above_100, 0.25);
  // Frames accumulate.
  ASSERT_TRUE(acc.Add(u, v, d0, d1).ok());
  EXPECT_EQ(acc.Summary().flow.count, 6);
  EXPECT_EQ(acc.Summary().frames, 2);
  EXPECT_NE(FormatStatisticsTable(s).find("flow magnitude"), std::string::npos);
  EXPECT_NE(StatisticsJson(s).find("\"flow_above_100\""), std::string::npos);
}

TEST(StatisticsTest, MismatchedSizesAndTypesAreErrors) {
  GroundTruthStatisticsAccumulator acc;
  Status st = acc.Add(Plane(2, 3, 1), Plane(2, 3, 1), Plane(3, 2, 1), cv::Mat());
  ASSERT_FALSE(st.ok());
  EXPECT_NE(st.message().find("2x3"), std::string::npos) << st.message();  // d0 is 2 wide, 3 high
  EXPECT_FALSE(acc.Add(Plane(2, 3, 1), cv::Mat(), cv::Mat(), cv::Mat()).ok());
  EXPECT_FALSE(
      acc.Add(cv::Mat(2, 2, CV_64FC1, cv::Scalar(1)), cv::Mat(2, 2, CV_64FC1), cv::Mat(), cv::Mat())
          .ok());
  EXPECT_EQ(acc.Summary().frames, 0);
}

// The real KITTI 2015 disparity ground truth (frame 000046): 55068 valid pixels in about
// 4.87 ... 65.74 px (../shared/data/README.md), read through the KITTI-layout reader.
TEST(StatisticsTest, RealKittiDisparityGroundTruth) {
  DLF_REQUIRE_SHARED_DATA("kitti-2015-disparity");
  const std::string root = testing::MakeTempDir("stats_kitti");
  std::filesystem::create_directories(root + "/disp_occ_0");
  std::filesystem::copy_file(shared_dir + "/kitti-2015-disparity/disp_occ_0_000046_10.png",
                             root + "/disp_occ_0/000046_10.png");
  ASSERT_EQ(ListGroundTruthFrames(root), std::vector<std::string>{"000046"});
  auto gt = ReadOccGroundTruth(root, "000046");
  ASSERT_TRUE(gt.ok()) << gt.message();
  GroundTruthStatisticsAccumulator acc;
  ASSERT_TRUE(acc.Add(gt->u, gt->v, gt->d0, gt->d1).ok());
  const GroundTruthStatistics s = acc.Summary();
  EXPECT_EQ(s.d0.count, 55068);
  EXPECT_GE(s.d0.p10, 4.87);
  EXPECT_LE(s.d0.p99, 65.75);
  EXPECT_LT(s.d0.p10, s.d0.p50);
  EXPECT_EQ(s.flow.count, 0);
  // A frame without any ground-truth file is an error that names the folder and the id.
  auto none = ReadOccGroundTruth(root, "000047");
  ASSERT_FALSE(none.ok());
  EXPECT_NE(none.message().find("000047"), std::string::npos);
  EXPECT_NE(none.message().find(root), std::string::npos);
}

TEST(StatisticsTest, GroundTruthFilesOfDifferentSizesAreNamed) {
  const std::string root = testing::MakeTempDir("stats_sizes");
  std::filesystem::create_directories(root + "/disp_occ_0");
  std::filesystem::create_directories(root + "/flow_occ");
  ASSERT_TRUE(WriteKittiDisparity(root + "/disp_occ_0/000000_10.png", Plane(10, 20, 5)).ok());
  ASSERT_TRUE(
      WriteKittiFlow(root + "/flow_occ/000000_10.png", Plane(10, 21, 1), Plane(10, 21, 1)).ok());
  auto gt = ReadOccGroundTruth(root, "000000");
  ASSERT_FALSE(gt.ok());
  EXPECT_NE(gt.message().find("flow_occ/000000_10.png"), std::string::npos) << gt.message();
  EXPECT_NE(gt.message().find("21x10"), std::string::npos) << gt.message();
}

}  // namespace
}  // namespace dlf
