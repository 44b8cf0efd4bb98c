// The KITTI scene-flow submission layout: file names, round trip, errors naming the file.
#include <dlf/core/kitti_scene_flow.h>

#include <dlf/core/kitti_png.h>

#include <gtest/gtest.h>

#include <opencv2/imgcodecs.hpp>

#include <cmath>
#include <filesystem>
#include <string>

#include "common/test_util.h"

namespace dlf {
namespace {

namespace fs = std::filesystem;
using testing::Contains;

SceneFlow Sample(int h, int w) {
  SceneFlow s = SceneFlow::Create(h, w, 0.0f);
  for (int r = 0; r < h; ++r)
    for (int c = 0; c < w; ++c) {
      s.u.at<float>(r, c) = 0.25f * c - 3.0f;  // multiples of 1/64 and 1/256: stored exactly
      s.v.at<float>(r, c) = -0.5f * r;
      s.d0.at<float>(r, c) = 10.0f + 0.5f * c;
      s.d1.at<float>(r, c) = 9.0f + 0.25f * r;
    }
  s.u.at<float>(1, 2) = kInvalid;  // invalid flow pixel (u and v both read back NaN)
  s.d1.at<float>(0, 0) = kInvalid;
  return s;
}

TEST(KittiSceneFlowTest, FileNamesAreTheKittiSubmissionLayout) {
  EXPECT_EQ(KittiPlaneFile(KittiPlane::kFlow, "000007"), "flow/000007_10.png");
  EXPECT_EQ(KittiPlaneFile(KittiPlane::kDisp0, "000007"), "disp_0/000007_10.png");
  EXPECT_EQ(KittiPlaneFile(KittiPlane::kDisp1, "000007"), "disp_1/000007_10.png");
}

TEST(KittiSceneFlowTest, RoundTripThroughTheThreePngs) {
  const std::string dir = testing::MakeTempDir("kitti_sf") + "/est";
  const SceneFlow s = Sample(5, 7);
  EXPECT_FALSE(KittiSceneFlowExists(dir, "000003"));
  ASSERT_TRUE(WriteKittiSceneFlow(dir, "000003", s).ok());
  EXPECT_TRUE(KittiSceneFlowExists(dir, "000003"));
  // Each file is the plain KITTI PNG of its plane (read back with the single-plane readers).
  auto d0 = ReadKittiDisparity(dir + "/disp_0/000003_10.png");
  ASSERT_TRUE(d0.ok()) << d0.message();
  EXPECT_FLOAT_EQ(d0->at<float>(2, 3), 11.5f);
  auto back = ReadKittiSceneFlow(dir, "000003", cv::Size(7, 5));
  ASSERT_TRUE(back.ok()) << back.message();
  for (int r = 0; r < 5; ++r)
    for (int c = 0; c < 7; ++c) {
      if (r == 1 && c == 2) {
        EXPECT_TRUE(std::isnan(back->u.at<float>(r, c)) && std::isnan(back->v.at<float>(r, c)));
      } else {
        EXPECT_EQ(back->u.at<float>(r, c), s.u.at<float>(r, c));
        EXPECT_EQ(back->v.at<float>(r, c), s.v.at<float>(r, c));
      }
      EXPECT_EQ(back->d0.at<float>(r, c), s.d0.at<float>(r, c));
      if (r == 0 && c == 0)
        EXPECT_TRUE(std::isnan(back->d1.at<float>(r, c)));
      else
        EXPECT_EQ(back->d1.at<float>(r, c), s.d1.at<float>(r, c));
    }
}

TEST(KittiSceneFlowTest, ErrorsNameTheFile) {
  const std::string dir = testing::MakeTempDir("kitti_sf_err");
  ASSERT_TRUE(WriteKittiSceneFlow(dir, "000001", Sample(5, 7)).ok());
  // Wrong expected size: the flow file is named.
  auto r = ReadKittiSceneFlow(dir, "000001", cv::Size(8, 5));
  ASSERT_FALSE(r.ok());
  EXPECT_TRUE(Contains(r.message(), dir + "/flow/000001_10.png")) << r.message();
  EXPECT_TRUE(Contains(r.message(), "7x5")) << r.message();
  // A disparity of another size than the flow.
  ASSERT_TRUE(WriteKittiDisparity(dir + "/disp_1/000001_10.png",
                                  cv::Mat(4, 7, CV_32FC1, cv::Scalar(3.0f)))
                  .ok());
  r = ReadKittiSceneFlow(dir, "000001");
  ASSERT_FALSE(r.ok());
  EXPECT_TRUE(Contains(r.message(), dir + "/disp_1/000001_10.png")) << r.message();
  // A missing plane.
  fs::remove(dir + "/disp_0/000001_10.png");
  EXPECT_FALSE(KittiSceneFlowExists(dir, "000001"));
  r = ReadKittiSceneFlow(dir, "000001");
  ASSERT_FALSE(r.ok());
  EXPECT_TRUE(Contains(r.message(), dir + "/disp_0/000001_10.png")) << r.message();
  // Planes of different sizes are refused before anything is written.
  SceneFlow bad = Sample(5, 7);
  bad.d1 = cv::Mat(5, 6, CV_32FC1, cv::Scalar(1.0f));
  const std::string fresh = dir + "/fresh";
  EXPECT_FALSE(WriteKittiSceneFlow(fresh, "000002", bad).ok());
  EXPECT_FALSE(fs::exists(fresh));
}

}  // namespace
}  // namespace dlf
