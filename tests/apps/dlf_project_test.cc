// Runs build/bin/dlf-project on a hand-made scan and calibration and checks the sparse
// disparity it writes against pixels and disparities worked out by hand.
#include <dlf/calib/kitti_calib.h>
#include <dlf/core/kitti_png.h>
#include <dlf/core/velodyne.h>

#include "common/test_util.h"

#include <opencv2/core.hpp>

#include <algorithm>
#include <cmath>
#include <cstdlib>
#include <filesystem>
#include <fstream>
#include <sstream>
#include <string>

namespace dlf {
namespace {

namespace fs = std::filesystem;

std::string Binary() { return testing::BinDir() + "/dlf-project"; }

using testing::ReadText;
using testing::ToolRun;

ToolRun RunTool(const std::string& args, const std::string& dir) {
  return testing::RunTool("dlf-project", args, dir);
}

class DlfProjectTest : public ::testing::Test {
 protected:
  void SetUp() override {
    if (!fs::exists(Binary())) GTEST_SKIP() << "SKIPPED: " << Binary() << " not built";
    dir_ = testing::MakeTempDir("dlf_project");
    calib::CameraIntrinsics cam;
    cam.fx = cam.fy = 40;
    cam.cx = 20;
    cam.cy = 15;
    cam.baseline = 0.5;
    // camera = (-vy, -vz - 0.08, vx - 0.27): velodyne 8 cm above, 27 cm behind the camera.
    Eigen::Matrix4d t = Eigen::Matrix4d::Identity();
    t.topLeftCorner<3, 3>() << 0, -1, 0, 0, 0, -1, 1, 0, 0;
    t.topRightCorner<3, 1>() << 0, -0.08, -0.27;
    ASSERT_TRUE(calib::WriteKittiCalibration(dir_ + "/cam.txt", dir_ + "/velo.txt", cam, t, 1242, 375).ok());
    const std::vector<VelodynePoint> scan = {
        {10.27f, -1.0f, -0.42f,
         0.f},  // camera (1, 0.34, 10): pixel (24, 16.36), d = 40 * 0.5 / 10 = 2
        {20.27f, -2.0f, -0.76f, 0.f},  // camera (2, 0.68, 20): same pixel, farther (d = 1): hidden
        {5.27f, 0.5f, 0.42f, 0.f},     // camera (-0.5, -0.5, 5): pixel (16, 11), d = 4
        {-5.0f, 0.0f, 0.0f, 0.f},      // behind the camera
        {10.27f, -30.0f, 0.0f, 0.f}};  // camera x = 30 at Z = 10: column 140, outside
    ASSERT_TRUE(WriteVelodyneBin(dir_ + "/scan.bin", scan).ok());
    ASSERT_TRUE(
        WriteRgbImage(dir_ + "/image.png", cv::Mat(30, 40, CV_8UC3, cv::Scalar(90, 90, 90))).ok());
  }
  std::string dir_;
};

TEST_F(DlfProjectTest, WritesHandComputedDisparities) {
  const ToolRun r =
      RunTool("--velodyne " + dir_ + "/scan.bin --calib_cam_to_cam " + dir_ + "/cam.txt" +
                  " --calib_velo_to_cam " + dir_ + "/velo.txt --image " + dir_ + "/image.png" +
                  " --out_disparity " + dir_ + "/disp.png --out_overlay " + dir_ + "/overlay.png",
              dir_);
  ASSERT_EQ(r.rc, 0) << r.err;
  EXPECT_NE(r.out.find("5 points: 2 kept, 1 behind"), std::string::npos) << r.out;
  EXPECT_NE(r.out.find("1 occluded"), std::string::npos) << r.out;
  auto d = ReadKittiDisparity(dir_ + "/disp.png");
  ASSERT_TRUE(d.ok()) << d.message();
  ASSERT_EQ(d->rows, 30);
  ASSERT_EQ(d->cols, 40);
  int valid = 0;
  for (int y = 0; y < 30; ++y)
    for (int x = 0; x < 40; ++x)
      if (std::isfinite(d->at<float>(y, x))) ++valid;
  EXPECT_EQ(valid, 2);
  // The PNG stores multiples of 1/256 px (and the float32 scan moves d by 1e-7).
  EXPECT_NEAR(d->at<float>(16, 24), 2.0f, 1.0 / 256);
  EXPECT_NEAR(d->at<float>(11, 16), 4.0f, 1.0 / 256);
  auto overlay = ReadRgbImage(dir_ + "/overlay.png");
  ASSERT_TRUE(overlay.ok()) << overlay.message();
  EXPECT_EQ(overlay->size(), cv::Size(40, 30));
  // The point's disc changes the grey background; a far corner stays grey.
  EXPECT_NE(overlay->at<cv::Vec3b>(11, 16), cv::Vec3b(90, 90, 90));
  EXPECT_EQ(overlay->at<cv::Vec3b>(0, 39), cv::Vec3b(90, 90, 90));
}

TEST_F(DlfProjectTest, ErrorsAreOneLineAndWriteNothing) {
  const std::string out = dir_ + "/never.png";
  ToolRun r = RunTool("--velodyne " + dir_ + "/missing.bin --calib_cam_to_cam " + dir_ +
                          "/cam.txt" + " --calib_velo_to_cam " + dir_ +
                          "/velo.txt --width 40 --height 30 --out_disparity " + out,
                      dir_);
  EXPECT_EQ(r.rc, 1);
  EXPECT_NE(r.err.find("missing.bin"), std::string::npos) << r.err;
  EXPECT_EQ(std::count(r.err.begin(), r.err.end(), '\n'), 1) << r.err;
  // The two-file calibration given as a single file: no P2 key.
  r = RunTool("--velodyne " + dir_ + "/scan.bin --calib " + dir_ +
                  "/cam.txt --width 40 --height 30 --out_disparity " + out,
              dir_);
  EXPECT_EQ(r.rc, 1);
  EXPECT_NE(r.err.find("missing key 'P2'"), std::string::npos) << r.err;
  r = RunTool("--velodyne " + dir_ + "/scan.bin --calib " + dir_ + "/cam.txt --out_overlay " + out,
              dir_);
  EXPECT_EQ(r.rc, 1);
  EXPECT_NE(r.err.find("--image"), std::string::npos) << r.err;
  EXPECT_FALSE(fs::exists(out));
}

}  // namespace
}  // namespace dlf
