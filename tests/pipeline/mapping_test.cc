// SceneFlowEstimator: LiDAR scans in the LiDAR frame + rig calibration in, per-point motion out.
#include <dlf/pipeline/mapping.h>

#include <gtest/gtest.h>
#include <Eigen/Dense>
#include <Eigen/Geometry>
#include <opencv2/imgproc.hpp>

#include <cmath>

#include "common/box_scene.h"
#include "pipeline/scene_fixture.h"

namespace dlf::pipeline {
namespace {

// LiDAR frame: x forward, y left, z up (KITTI velodyne); camera_from_lidar rotates it into
// x right, y down, z forward and shifts by (0.1, -0.2, 0.3) m.
Eigen::Matrix4d CameraFromLidar() {
  Eigen::Matrix4d t = Eigen::Matrix4d::Zero();
  t(0, 1) = -1;
  t(1, 2) = -1;
  t(2, 0) = 1;
  t(3, 3) = 1;
  t(0, 3) = 0.1;
  t(1, 3) = -0.2;
  t(2, 3) = 0.3;
  return t;
}

TEST(RigCalibrationTest, Validate) {
  RigCalibration rig;
  rig.camera = testing::SmallCamera(64, 48);
  rig.camera_from_lidar = CameraFromLidar();
  EXPECT_TRUE(rig.Validate().ok());
  RigCalibration scaled = rig;
  scaled.camera_from_lidar(0, 1) = -2;
  EXPECT_NE(scaled.Validate().message().find("not a rotation"), std::string::npos);
  RigCalibration row = rig;
  row.camera_from_lidar(3, 0) = 1;
  EXPECT_FALSE(row.Validate().ok());
  RigCalibration cam = rig;
  cam.camera.baseline = 0;
  EXPECT_FALSE(cam.Validate().ok());
}

TEST(SceneFlowEstimatorTest, PointMotionOfScans) {
  const int h = 48, w = 64;
  const FrameInput scene = testing::MakeScene(h, w, 10);
  RigCalibration rig;
  rig.camera = scene.camera;
  rig.camera_from_lidar = CameraFromLidar();
  const Eigen::Matrix4d lidar_from_camera = rig.camera_from_lidar.inverse();
  // Scan points on the surface: depth Z0 = fx B / 20 at t, Z1 = fx B / 21 at t+1, each on a
  // grid of pixels, expressed in the LiDAR frame.
  const double z0 = rig.camera.DepthFromDisparity(testing::kD0),
               z1 = rig.camera.DepthFromDisparity(testing::kD1);
  std::vector<Eigen::Vector3d> scan0, scan1;
  for (int y = 2; y < h; y += 3)
    for (int x = 2; x < w; x += 3) {
      for (auto [z, scan] : {std::pair{z0, &scan0}, std::pair{z1, &scan1}}) {
        const Eigen::Vector3d pc((x - rig.camera.cx) * z / rig.camera.fx,
                                 (y - rig.camera.cy) * z / rig.camera.fy, z);
        scan->push_back((lidar_from_camera * pc.homogeneous()).head<3>());
      }
    }
  scan0.push_back(
      (lidar_from_camera * Eigen::Vector4d(0, 0, -5, 1)).head<3>());  // behind the camera
  scan0.push_back(
      (lidar_from_camera * Eigen::Vector4d(50, 0, 5, 1)).head<3>());  // outside the image
  SceneFlowEstimator::Config config;
  config.options.methods = {Method::kConventional};
  auto est = SceneFlowEstimator::Create(config, rig);
  ASSERT_TRUE(est.ok()) << est.message();
  auto r = (*est)->Estimate(scene.image0, scene.image1, scan0, scan1, ChannelOrder::kRgb);
  ASSERT_TRUE(r.ok()) << r.message();
  ASSERT_EQ(r->estimates.size(), 1u);
  const MappingEstimate& e = r->estimates[0];
  ASSERT_EQ(e.point_motion.size(), scan0.size());
  EXPECT_EQ(r->projection0.kept, scan0.size() - 2);
  EXPECT_FALSE(e.point_motion[scan0.size() - 2].valid);
  EXPECT_FALSE(e.point_motion[scan0.size() - 1].valid);
  EXPECT_EQ(e.point_motion[scan0.size() - 1].pixel_x, -1);
  // Point 0 sits at pixel (2, 2); its motion is P1 - P0 of the analytic scene flow.
  const PointMotion& pm = e.point_motion[0];
  ASSERT_TRUE(pm.valid);
  EXPECT_EQ(pm.pixel_x, 2);
  EXPECT_EQ(pm.pixel_y, 2);
  const Eigen::Vector3d p0 = rig.camera.BackProject(2, 2, testing::kD0);
  const Eigen::Vector3d p1 = rig.camera.BackProject(2 + testing::kShift, 2, testing::kD1);
  const Eigen::Vector3d truth = p1 - p0;
  EXPECT_NEAR(pm.motion_camera.x(), truth.x(), 0.05);
  EXPECT_NEAR(pm.motion_camera.z(), truth.z(), 0.15);
  // The LiDAR-frame motion is the camera-frame motion rotated back: lidar x = camera z, etc.
  EXPECT_FLOAT_EQ(pm.motion_lidar.x(), pm.motion_camera.z());
  EXPECT_FLOAT_EQ(pm.motion_lidar.y(), -pm.motion_camera.x());
  EXPECT_FLOAT_EQ(pm.motion_lidar.z(), -pm.motion_camera.y());
  EXPECT_EQ(e.pixels.motion.size(), cv::Size(w, h));

  // A scan that misses the image entirely is an error naming it.
  std::vector<Eigen::Vector3d> away{{-10, 0, 0}};
  auto bad = (*est)->Estimate(scene.image0, scene.image1, scan0, away, ChannelOrder::kRgb);
  ASSERT_FALSE(bad.ok());
  EXPECT_NE(bad.message().find("scan at t+1"), std::string::npos);
  EXPECT_FALSE((*est)->Estimate(cv::Mat(), scene.image1, scan0, scan1, ChannelOrder::kRgb).ok());

  // The same images in B, G, R order, said so, give the same estimate.
  cv::Mat bgr0, bgr1;
  cv::cvtColor(scene.image0, bgr0, cv::COLOR_RGB2BGR);
  cv::cvtColor(scene.image1, bgr1, cv::COLOR_RGB2BGR);
  auto b = (*est)->Estimate(bgr0, bgr1, scan0, scan1, ChannelOrder::kBgr);
  ASSERT_TRUE(b.ok()) << b.message();
  EXPECT_EQ(cv::norm(b->estimates[0].flow.u, e.flow.u, cv::NORM_INF), 0.0);
  EXPECT_EQ(cv::norm(b->estimates[0].flow.d0, e.flow.d0, cv::NORM_INF), 0.0);
  // The conventional method reports its d0 confidence, in [0, 1], 1 at the LiDAR points.
  ASSERT_EQ(e.confidence.size(), cv::Size(w, h));
  double lo = 0, hi = 0;
  cv::minMaxLoc(e.confidence, &lo, &hi);
  EXPECT_GE(lo, 0.0);
  EXPECT_LE(hi, 1.0);
  EXPECT_FLOAT_EQ(e.confidence.at<float>(2, 2), 1.0f);
  EXPECT_FALSE(e.ego_motion.has_value());  // not a refined method
}

// Own-data issue, item 2, for the library route: the first frames' scans are pooled into one
// calibration check, reported once on the call that completes the pool. Box scenes through a
// rig rotated by 1 degree about the camera's y axis (and through the right rig).
TEST(SceneFlowEstimatorTest, PoolsTheFirstFramesIntoOneCalibrationCheck) {
  RigCalibration rig;
  rig.camera.fx = rig.camera.fy = dlf::testing::BoxScene::kF;
  rig.camera.cx = dlf::testing::BoxScene::kCx;
  rig.camera.cy = dlf::testing::BoxScene::kCy;
  rig.camera.baseline = 0.5;
  Eigen::Matrix4d right = Eigen::Matrix4d::Identity();
  right.topLeftCorner<3, 3>() << 0, -1, 0, 0, 0, -1, 1, 0, 0;
  std::vector<dlf::testing::BoxScene> scenes;
  std::vector<std::vector<Eigen::Vector3d>> scans;
  for (int k = 0; k < 4; ++k) {
    scenes.push_back(dlf::testing::MakeBoxScene(k));
    std::vector<Eigen::Vector3d> scan;
    for (const Eigen::Vector3d& pc : scenes.back().points)
      scan.push_back((right.inverse() * pc.homogeneous()).head<3>());
    scans.push_back(std::move(scan));
  }
  Eigen::Matrix4d tilt = Eigen::Matrix4d::Identity();
  tilt.topLeftCorner<3, 3>() =
      Eigen::AngleAxisd(3.14159265358979323846 / 180, Eigen::Vector3d::UnitY()).toRotationMatrix();
  SceneFlowEstimator::Config config;
  config.options.methods = {Method::kConventional};
  config.pooled_alignment_frames = 2;
  for (const bool wrong : {false, true}) {
    rig.camera_from_lidar = wrong ? Eigen::Matrix4d(tilt * right) : right;
    auto est = SceneFlowEstimator::Create(config, rig);
    ASSERT_TRUE(est.ok()) << est.message();
    for (int k = 0; k < 3; ++k) {
      auto r = (*est)->Estimate(scenes[k].image, scenes[k + 1].image, scans[k], scans[k + 1],
                                ChannelOrder::kRgb);
      ASSERT_TRUE(r.ok()) << r.message();
      ASSERT_TRUE(r->alignment0.has_value());
      EXPECT_EQ(r->alignment0->looks_wrong, wrong) << k;
      EXPECT_EQ(r->pooled_alignment.has_value(), k == 1) << k;  // on the 2nd call only
      if (k != 1) continue;
      EXPECT_EQ(r->pooled_alignment->frames, 2);
      EXPECT_EQ(r->pooled_alignment->looks_wrong, wrong);
      EXPECT_GT(r->pooled_alignment->edge_points, r->alignment0->edge_points);
      EXPECT_EQ(r->pooled_alignment_warning.empty(), !wrong);
      if (wrong) {
        EXPECT_NE(r->pooled_alignment_warning.find("calibration check (first 2 frames pooled)"),
                  std::string::npos)
            << r->pooled_alignment_warning;
      }
    }
  }
  config.pooled_alignment_frames = 0;  // off
  rig.camera_from_lidar = right;
  auto off = SceneFlowEstimator::Create(config, rig);
  ASSERT_TRUE(off.ok());
  for (int k = 0; k < 2; ++k) {
    auto r = (*off)->Estimate(scenes[k].image, scenes[k + 1].image, scans[k], scans[k + 1],
                              ChannelOrder::kRgb);
    ASSERT_TRUE(r.ok());
    EXPECT_FALSE(r->pooled_alignment.has_value());
  }
  config.pooled_alignment_frames = -1;
  auto bad = SceneFlowEstimator::Create(config, rig);
  ASSERT_FALSE(bad.ok());
  EXPECT_NE(bad.message().find("pooled_alignment_frames must be >= 0"), std::string::npos);
}

}  // namespace
}  // namespace dlf::pipeline
