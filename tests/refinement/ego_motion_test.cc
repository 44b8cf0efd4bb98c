#include <dlf/refinement/ego_motion.h>

#include <gtest/gtest.h>

#include <Eigen/Geometry>

#include <random>

namespace dlf::refinement {
namespace {

TEST(EgoMotionTest, RecoversRigidMotionDespiteMovingPoints) {
  std::mt19937 rng(3);
  std::uniform_real_distribution<double> ux(-10, 10), uy(-2, 2), uz(4, 40);
  const Eigen::Matrix3d R =
      Eigen::AngleAxisd(0.03, Eigen::Vector3d(0.1, 1, 0.05).normalized()).toRotationMatrix();
  const Eigen::Vector3d t(0.05, -0.02, -0.9);
  std::vector<Eigen::Vector3d> a, b;
  for (int i = 0; i < 400; ++i) {
    const Eigen::Vector3d p(ux(rng), uy(rng), uz(rng));
    a.push_back(p);
    Eigen::Vector3d q = R * p + t;
    if (i % 4 == 0) q += Eigen::Vector3d(1.5, 0, 2.0);  // 25 % independently moving points
    b.push_back(q);
  }
  auto m = EstimateEgoMotion(a, b);
  ASSERT_TRUE(m.ok()) << m.message();
  EXPECT_LT((m->rotation - R).norm(), 1e-6);
  EXPECT_LT((m->translation - t).norm(), 1e-6);
  EXPECT_EQ(m->inliers, 300);
}

TEST(EgoMotionTest, RigidSceneFlowMatchesProjection) {
  calib::CameraIntrinsics cam;
  EgoMotion m;
  m.translation = Eigen::Vector3d(0, 0, -1.0);  // camera moves 1 m forward: points come 1 m closer
  cv::Mat d0(10, 20, CV_32FC1, cv::Scalar(float(cam.DisparityFromDepth(10.0))));
  SceneFlow s = RigidSceneFlow(d0, m, cam);
  // Pixel (c, r) at Z = 10 moves to Z = 9: x' = cx + (c - cx) * 10 / 9.
  const int c = 15, r = 4;
  EXPECT_NEAR(s.u.at<float>(r, c), (c - cam.cx) * (10.0 / 9.0 - 1.0), 1e-3);
  EXPECT_NEAR(s.v.at<float>(r, c), (r - cam.cy) * (10.0 / 9.0 - 1.0), 1e-3);
  EXPECT_NEAR(s.d1.at<float>(r, c), cam.DisparityFromDepth(9.0), 1e-3);
}

// Scene flow of a static scene under a known camera motion, built by projection (independent
// of the estimator), with 70 % of the LiDAR points given wrong flow (independently moving or
// mismatched): the PnP RANSAC estimate must recover the motion.
TEST(EgoMotionTest, FromSceneFlowRecoversTheMotionWithMostFlowWrong) {
  calib::CameraIntrinsics cam;
  const int w = 400, h = 160;
  const Eigen::Matrix3d R =
      Eigen::AngleAxisd(0.02, Eigen::Vector3d(0.05, 1, 0.02).normalized()).toRotationMatrix();
  const Eigen::Vector3d t(0.08, -0.01, -1.2);
  SceneFlow est = SceneFlow::Create(h, w, 0.0f);
  SparseDepth lidar;
  lidar.width = w;
  lidar.height = h;
  std::mt19937 rng(5);
  std::uniform_real_distribution<double> uz(5, 80), wrong(-40, 40);
  int n = 0;
  for (int r = 2; r < h; r += 4)
    for (int c = 3; c < w; c += 5) {
      const double z = uz(rng);
      const double d = cam.DisparityFromDepth(z);
      const Eigen::Vector3d q = R * cam.BackProject(c, r, d) + t;
      const Eigen::Vector2d p = cam.Project(q);
      double u = p.x() - c, v = p.y() - r;
      if (n++ % 10 < 7) {  // 70 % wrong flow
        u += wrong(rng);
        v += wrong(rng) / 4;
      }
      est.u.at<float>(r, c) = static_cast<float>(u);
      est.v.at<float>(r, c) = static_cast<float>(v);
      est.d1.at<float>(r, c) = static_cast<float>(cam.DisparityFromDepth(q.z()));
      lidar.points.push_back({float(c), float(r), float(d)});
    }
  auto m = EstimateEgoMotionFromSceneFlow(lidar, est, cam);
  ASSERT_TRUE(m.ok()) << m.message();
  EXPECT_LT((m->rotation - R).norm(), 1e-4);
  EXPECT_LT((m->translation - t).norm(), 1e-3);
  // The 30 % right points, and the few wrong ones that land within 1.5 px by chance.
  EXPECT_GE(m->inliers, n * 3 / 10);
  EXPECT_LT(m->inliers, n * 3 / 10 + n / 50);
  // Too few points: an error naming the count.
  SparseDepth few = lidar;
  few.points.resize(4);
  auto bad = EstimateEgoMotionFromSceneFlow(few, est, cam);
  ASSERT_FALSE(bad.ok());
  EXPECT_NE(bad.message().find("at least 6"), std::string::npos) << bad.message();
}

TEST(EgoMotionTest, TooFewPointsIsAnError) {
  std::vector<Eigen::Vector3d> a = {{0, 0, 5}, {1, 0, 5}}, b = a;
  auto m = EstimateEgoMotion(a, b);
  EXPECT_FALSE(m.ok());
  EXPECT_NE(m.message().find("at least 3"), std::string::npos);
  std::vector<Eigen::Vector3d> c = {{0, 0, 5}};
  EXPECT_FALSE(EstimateEgoMotion(a, c).ok());
}

}  // namespace
}  // namespace dlf::refinement
