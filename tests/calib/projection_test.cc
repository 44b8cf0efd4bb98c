#include <dlf/calib/projection.h>

#include <gtest/gtest.h>
#include <Eigen/Geometry>

#include <cmath>
#include <limits>
#include <map>
#include <vector>

namespace dlf::calib {
namespace {

CameraIntrinsics SimpleCamera() {
  CameraIntrinsics c;
  c.fx = 500;
  c.fy = 500;
  c.cx = 320;
  c.cy = 240;
  c.baseline = 0.5;
  return c;
}

// Velodyne axes (x forward, y left, z up) -> camera axes (x right, y down, z forward), with the
// sensor 8 cm above and 27 cm behind the camera: cam = (-vy, -vz - 0.08, vx - 0.27).
Eigen::Matrix4d SimpleCameraFromVelodyne() {
  Eigen::Matrix4d t = Eigen::Matrix4d::Identity();
  t.topLeftCorner<3, 3>() << 0, -1, 0, 0, 0, -1, 1, 0, 0;
  t.topRightCorner<3, 1>() << 0, -0.08, -0.27;
  return t;
}

TEST(ProjectionTest, AnalyticCameraPoint) {
  ProjectionSummary s;
  auto r = ProjectCameraPoints({{1.0, 0.5, 10.0}}, SimpleCamera(), 640, 480, {}, &s);
  ASSERT_TRUE(r.ok()) << r.message();
  ASSERT_EQ(r->points.size(), 1u);
  const LidarPoint& p = r->points[0];
  // x = 500 * 1 / 10 + 320, y = 500 * 0.5 / 10 + 240, d = 500 * 0.5 / 10.
  EXPECT_FLOAT_EQ(p.x, 370.0f);
  EXPECT_FLOAT_EQ(p.y, 265.0f);
  EXPECT_FLOAT_EQ(p.d, 25.0f);
  EXPECT_FLOAT_EQ(p.X, 1.0f);
  EXPECT_FLOAT_EQ(p.Y, 0.5f);
  EXPECT_FLOAT_EQ(p.Z, 10.0f);
  EXPECT_EQ(r->width, 640);
  EXPECT_EQ(r->height, 480);
  EXPECT_EQ(s.input, 1u);
  EXPECT_EQ(s.kept, 1u);
}

TEST(ProjectionTest, AnalyticVelodynePoint) {
  // velodyne (10.27, -1, -0.42) -> camera (1, 0.34, 10) -> pixel (370, 257), d = 25.
  std::vector<VelodynePoint> scan = {{10.27f, -1.0f, -0.42f, 0.5f}};
  auto r = ProjectScan(scan, SimpleCamera(), SimpleCameraFromVelodyne(), 640, 480);
  ASSERT_TRUE(r.ok()) << r.message();
  ASSERT_EQ(r->points.size(), 1u);
  EXPECT_NEAR(r->points[0].x, 370.0, 1e-4);
  EXPECT_NEAR(r->points[0].y, 257.0, 1e-4);
  EXPECT_NEAR(r->points[0].d, 25.0, 1e-4);
  EXPECT_NEAR(r->points[0].Z, 10.0, 1e-5);

  KittiCalibration calib;
  calib.camera = SimpleCamera();
  calib.camera_from_velodyne = SimpleCameraFromVelodyne();
  auto k = ProjectScan(scan, calib, 640, 480);
  ASSERT_TRUE(k.ok());
  ASSERT_EQ(k->points.size(), 1u);
  EXPECT_EQ(k->points[0].x, r->points[0].x);
  EXPECT_EQ(k->points[0].d, r->points[0].d);
}

TEST(ProjectionTest, ZBufferKeepsNearestInEitherOrder) {
  // Both on the ray through (370, 265): Z = 10 (d = 25) and Z = 20 (d = 12.5).
  const Eigen::Vector3d nearp(1.0, 0.5, 10.0), farp(2.0, 1.0, 20.0);
  for (const auto& pts :
       {std::vector<Eigen::Vector3d>{nearp, farp}, std::vector<Eigen::Vector3d>{farp, nearp}}) {
    ProjectionSummary s;
    auto r = ProjectCameraPoints(pts, SimpleCamera(), 640, 480, {}, &s);
    ASSERT_TRUE(r.ok());
    ASSERT_EQ(r->points.size(), 1u);
    EXPECT_FLOAT_EQ(r->points[0].d, 25.0f);
    EXPECT_FLOAT_EQ(r->points[0].Z, 10.0f);
    EXPECT_EQ(s.occluded, 1u);
    EXPECT_EQ(s.kept, 1u);
  }
  // Different sub-pixel positions in the same rounded pixel also compete.
  // x = 370.3 at Z = 20 (X = 50.3 * 20 / 500) and x = 369.8 at Z = 10 (X = 49.8 * 10 / 500).
  auto r = ProjectCameraPoints({{2.012, 0, 20}, {0.996, 0, 10}}, SimpleCamera(), 640, 480);
  ASSERT_TRUE(r.ok());
  ASSERT_EQ(r->points.size(), 1u);
  EXPECT_NEAR(r->points[0].x, 369.8, 1e-4);
  EXPECT_FLOAT_EQ(r->points[0].d, 25.0f);
}

TEST(ProjectionTest, BehindFarOutsideAndNonFiniteDropped) {
  const double nan = std::numeric_limits<double>::quiet_NaN();
  ProjectionOptions o;
  o.max_depth = 50;
  ProjectionSummary s;
  auto r = ProjectCameraPoints({{1, 0.5, -10},  // behind (would project to 270, 215)
                                {0, 0, 0},      // at the centre
                                {0, 0, 0.05},   // closer than min_depth 0.1
                                {0, 0, 60},     // beyond max_depth
                                {10, 0, 10},    // x = 820 > 640
                                {nan, 0, 10},   // non-finite
                                {0, 0, 5}},     // kept: (320, 240)
                               SimpleCamera(), 640, 480, o, &s);
  ASSERT_TRUE(r.ok());
  ASSERT_EQ(r->points.size(), 1u);
  EXPECT_FLOAT_EQ(r->points[0].x, 320.0f);
  EXPECT_FLOAT_EQ(r->points[0].d, 50.0f);
  EXPECT_EQ(s.input, 7u);
  EXPECT_EQ(s.behind, 3u);
  EXPECT_EQ(s.too_far, 1u);
  EXPECT_EQ(s.outside, 1u);
  EXPECT_EQ(s.non_finite, 1u);
  EXPECT_EQ(s.kept, 1u);
}

TEST(ProjectionTest, ImageBorderFollowsRounding) {
  // Z = 10: x = 50 * X + 320. Pixel 0 covers (-0.5, 0.5), pixel 639 covers [638.5, 639.5).
  auto at = [](double x_px, double y_px) {
    return Eigen::Vector3d((x_px - 320) / 50.0, (y_px - 240) / 50.0, 10.0);
  };
  auto r = ProjectCameraPoints({at(-0.4, 10), at(-0.6, 20), at(639.4, 30), at(639.6, 40),
                                at(100, -0.4), at(100, 479.6), at(200, 479.4)},
                               SimpleCamera(), 640, 480);
  ASSERT_TRUE(r.ok());
  ASSERT_EQ(r->points.size(), 4u);
  // Row-major order: (100, -0.4) row 0, (-0.4, 10), (639.4, 30), (200, 479.4).
  EXPECT_NEAR(r->points[0].y, -0.4, 1e-4);
  EXPECT_NEAR(r->points[1].x, -0.4, 1e-4);
  EXPECT_NEAR(r->points[2].x, 639.4, 1e-4);
  EXPECT_NEAR(r->points[3].y, 479.4, 1e-4);
  const cv::Mat raster = r->ToRaster();
  EXPECT_FLOAT_EQ(raster.at<float>(0, 100), 25.0f);
  EXPECT_FLOAT_EQ(raster.at<float>(10, 0), 25.0f);
  EXPECT_FLOAT_EQ(raster.at<float>(30, 639), 25.0f);
  EXPECT_FLOAT_EQ(raster.at<float>(479, 200), 25.0f);
  EXPECT_EQ(cv::countNonZero(raster), 4);
}

TEST(ProjectionTest, SnapToPixelCentres) {
  ProjectionOptions o;
  o.snap_to_pixel_centres = true;
  auto r =
      ProjectCameraPoints({{1.01, 0.49, 10.0}}, SimpleCamera(), 640, 480, o);  // (370.5, 264.5)
  ASSERT_TRUE(r.ok());
  ASSERT_EQ(r->points.size(), 1u);
  EXPECT_EQ(r->points[0].x, 371.0f);  // lround rounds halves away from zero
  EXPECT_EQ(r->points[0].y, 265.0f);
}

// A synthetic cloud built from known pixels and depths, moved into a rotated, offset
// velodyne frame, with decoys that must disappear: behind the camera, outside the image and
// farther points on the same rays.
TEST(ProjectionTest, SyntheticCloudProjectsToItsPixels) {
  const CameraIntrinsics cam;  // KITTI-like defaults
  const int w = 1242, h = 375;
  Eigen::Matrix4d cam_from_velo = Eigen::Matrix4d::Identity();
  cam_from_velo.topLeftCorner<3, 3>() = (Eigen::AngleAxisd(0.02, Eigen::Vector3d::UnitX()) *
                                         Eigen::AngleAxisd(-0.01, Eigen::Vector3d::UnitY()))
                                            .toRotationMatrix() *
                                        SimpleCameraFromVelodyne().topLeftCorner<3, 3>();
  cam_from_velo.topRightCorner<3, 1>() << 0.06, -0.076, -0.272;
  const Eigen::Matrix4d velo_from_cam = cam_from_velo.inverse();
  std::vector<VelodynePoint> scan;
  std::map<std::pair<int, int>, double> truth;  // (row, col) -> disparity
  auto add = [&](const Eigen::Vector3d& pc) {
    const Eigen::Vector4d pv = velo_from_cam * pc.homogeneous();
    scan.push_back({float(pv.x()), float(pv.y()), float(pv.z()), 0.f});
  };
  for (int r = 3; r < h; r += 11)
    for (int c = 5; c < w; c += 17) {
      const double d = 2.0 + (r * 7 + c * 3) % 90;  // 2 .. 91 px, i.e. Z 4.2 .. 192 m
      truth[{r, c}] = d;
      add(cam.BackProject(c, r, d));
      add(cam.BackProject(c, r, d * 0.5));  // farther on the same ray
      add(-cam.BackProject(c, r, d));       // mirrored behind the camera
    }
  add(cam.BackProject(-5, 100, 10));     // left of the image
  add(cam.BackProject(w + 3, 100, 10));  // right of it
  add(cam.BackProject(300, h + 1, 10));  // below
  ProjectionSummary s;
  auto r = ProjectScan(scan, cam, cam_from_velo, w, h, {}, &s);
  ASSERT_TRUE(r.ok()) << r.message();
  ASSERT_EQ(r->points.size(), truth.size());
  EXPECT_EQ(s.occluded, truth.size());
  EXPECT_EQ(s.behind, truth.size());
  EXPECT_EQ(s.outside, 3u);
  size_t i = 0;
  for (const auto& [rc, d] : truth) {  // std::map order is row-major, like the output
    const LidarPoint& p = r->points[i++];
    EXPECT_NEAR(p.x, rc.second, 2e-3);
    EXPECT_NEAR(p.y, rc.first, 2e-3);
    EXPECT_NEAR(p.d, d, 1e-5 * d);
    EXPECT_NEAR(p.Z, cam.DepthFromDisparity(d), 1e-5 * p.Z);
  }
}

TEST(ProjectionTest, FillCameraPointsBackProjects) {
  SparseDepth s;
  s.width = 640;
  s.height = 480;
  s.points = {{370.f, 265.f, 25.f}, {10.f, 10.f, 0.f}};
  FillCameraPoints(SimpleCamera(), &s);
  EXPECT_FLOAT_EQ(s.points[0].X, 1.0f);
  EXPECT_FLOAT_EQ(s.points[0].Y, 0.5f);
  EXPECT_FLOAT_EQ(s.points[0].Z, 10.0f);
  EXPECT_TRUE(std::isnan(s.points[1].Z));
}

TEST(ProjectionTest, InvalidArgumentsAreErrors) {
  EXPECT_FALSE(ProjectCameraPoints({}, SimpleCamera(), 0, 480).ok());
  EXPECT_FALSE(ProjectCameraPoints({}, SimpleCamera(), 640, -1).ok());
  ProjectionOptions o;
  o.min_depth = 0;
  EXPECT_FALSE(ProjectCameraPoints({}, SimpleCamera(), 640, 480, o).ok());
  o.min_depth = 5;
  o.max_depth = 4;
  EXPECT_FALSE(o.Validate().ok());
  CameraIntrinsics bad = SimpleCamera();
  bad.fx = std::numeric_limits<double>::quiet_NaN();
  EXPECT_FALSE(ProjectCameraPoints({}, bad, 640, 480).ok());
  Eigen::Matrix4d t = Eigen::Matrix4d::Identity();
  t(0, 3) = std::numeric_limits<double>::infinity();
  EXPECT_FALSE(ProjectScan({}, SimpleCamera(), t, 640, 480).ok());
  EXPECT_TRUE(ProjectionOptions{}.Validate().ok());
}

}  // namespace
}  // namespace dlf::calib
