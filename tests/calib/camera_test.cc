#include <dlf/calib/camera.h>

#include <gtest/gtest.h>

#include <limits>

namespace dlf::calib {
namespace {

CameraIntrinsics Make(double fx, double fy, double cx, double cy, double b) {
  CameraIntrinsics c;
  c.fx = fx;
  c.fy = fy;
  c.cx = cx;
  c.cy = cy;
  c.baseline = b;
  return c;
}

TEST(CameraTest, DisparityDepthRelation) {
  const CameraIntrinsics c = Make(500, 400, 250, 150, 0.5);
  // Z = fx * B / d = 500 * 0.5 / 25.
  EXPECT_DOUBLE_EQ(c.DepthFromDisparity(25.0), 10.0);
  EXPECT_DOUBLE_EQ(c.DisparityFromDepth(10.0), 25.0);
  EXPECT_DOUBLE_EQ(c.DisparityFromDepth(c.DepthFromDisparity(37.25)), 37.25);
  // KITTI: fx = 721.5377, B = 0.5327: 1 px of disparity is 384.37 m.
  const CameraIntrinsics k;
  EXPECT_NEAR(k.DepthFromDisparity(1.0), 721.5377 * 0.5327, 1e-9);
}

TEST(CameraTest, BackProjectAndProjectByHand) {
  const CameraIntrinsics c = Make(500, 400, 250, 150, 0.5);
  // (300, 200, d = 25): Z = 10, X = 50 * 10 / 500 = 1, Y = 50 * 10 / 400 = 1.25.
  const Eigen::Vector3d p = c.BackProject(300, 200, 25);
  EXPECT_DOUBLE_EQ(p.x(), 1.0);
  EXPECT_DOUBLE_EQ(p.y(), 1.25);
  EXPECT_DOUBLE_EQ(p.z(), 10.0);
  const Eigen::Vector2d q = c.Project({-2.0, 0.5, 4.0});  // 500 * -0.5 + 250, 400 * 0.125 + 150
  EXPECT_DOUBLE_EQ(q.x(), 0.0);
  EXPECT_DOUBLE_EQ(q.y(), 200.0);
  const Eigen::Vector2d back = c.Project(c.BackProject(12.3, 45.6, 7.8));
  EXPECT_NEAR(back.x(), 12.3, 1e-12);
  EXPECT_NEAR(back.y(), 45.6, 1e-12);
  const Eigen::Matrix3d k = c.K();
  EXPECT_EQ(k(0, 0), 500);
  EXPECT_EQ(k(1, 1), 400);
  EXPECT_EQ(k(0, 2), 250);
  EXPECT_EQ(k(1, 2), 150);
  EXPECT_EQ(k(2, 2), 1);
  EXPECT_EQ(k(1, 0), 0);
  // K * P / Z is the projection.
  const Eigen::Vector3d h = k * Eigen::Vector3d(-2.0, 0.5, 4.0) / 4.0;
  EXPECT_DOUBLE_EQ(h.x(), 0.0);
  EXPECT_DOUBLE_EQ(h.y(), 200.0);
}

TEST(CameraTest, Validate) {
  const double nan = std::numeric_limits<double>::quiet_NaN();
  EXPECT_TRUE(CameraIntrinsics{}.Validate().ok());
  EXPECT_FALSE(Make(0, 500, 1, 1, 0.5).Validate().ok());
  EXPECT_FALSE(Make(500, -1, 1, 1, 0.5).Validate().ok());
  EXPECT_FALSE(Make(500, 500, nan, 1, 0.5).Validate().ok());
  EXPECT_FALSE(Make(500, 500, 1, 1, 0).Validate().ok());
  const Status s = Make(500, 500, 1, 1, nan).Validate();
  ASSERT_FALSE(s.ok());
  EXPECT_NE(s.message().find("baseline"), std::string::npos) << s.message();
}

}  // namespace
}  // namespace dlf::calib
