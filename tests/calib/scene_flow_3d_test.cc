#include <dlf/calib/scene_flow_3d.h>

#include <gtest/gtest.h>

#include <cmath>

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

TEST(SceneFlow3DTest, AnalyticPixel) {
  // Pixel (370, 265) with d0 = 25 sees P0 = (1, 0.5, 10). It moves to P1 = (1.5, 0.5, 8):
  // x1 = 500 * 1.5 / 8 + 320 = 413.75, y1 = 500 * 0.5 / 8 + 240 = 271.25, d1 = 250 / 8.
  SceneFlow f = SceneFlow::Create(480, 640);
  f.u.at<float>(265, 370) = 43.75f;
  f.v.at<float>(265, 370) = 6.25f;
  f.d0.at<float>(265, 370) = 25.0f;
  f.d1.at<float>(265, 370) = 31.25f;
  auto r = SceneFlowTo3D(f, SimpleCamera());
  ASSERT_TRUE(r.ok()) << r.message();
  const cv::Vec3f p0 = r->points_t.at<cv::Vec3f>(265, 370);
  const cv::Vec3f p1 = r->points_t1.at<cv::Vec3f>(265, 370);
  const cv::Vec3f m = r->motion.at<cv::Vec3f>(265, 370);
  EXPECT_FLOAT_EQ(p0[0], 1.0f);
  EXPECT_FLOAT_EQ(p0[1], 0.5f);
  EXPECT_FLOAT_EQ(p0[2], 10.0f);
  EXPECT_FLOAT_EQ(p1[0], 1.5f);
  EXPECT_FLOAT_EQ(p1[1], 0.5f);
  EXPECT_FLOAT_EQ(p1[2], 8.0f);
  EXPECT_NEAR(m[0], 0.5f, 1e-6);
  EXPECT_NEAR(m[1], 0.0f, 1e-6);
  EXPECT_NEAR(m[2], -2.0f, 1e-6);
  // Every other pixel is NaN.
  EXPECT_TRUE(std::isnan(r->points_t.at<cv::Vec3f>(0, 0)[0]));
  EXPECT_TRUE(std::isnan(r->motion.at<cv::Vec3f>(265, 371)[2]));

  // The inverse, from P0 and the motion.
  cv::Mat pts(480, 640, CV_32FC3, cv::Scalar::all(kInvalid)), mot = pts.clone();
  pts.at<cv::Vec3f>(265, 370) = cv::Vec3f(1.0f, 0.5f, 10.0f);
  mot.at<cv::Vec3f>(265, 370) = cv::Vec3f(0.5f, 0.0f, -2.0f);
  auto b = SceneFlowFrom3D(pts, mot, SimpleCamera());
  ASSERT_TRUE(b.ok()) << b.message();
  EXPECT_FLOAT_EQ(b->u.at<float>(265, 370), 43.75f);
  EXPECT_FLOAT_EQ(b->v.at<float>(265, 370), 6.25f);
  EXPECT_FLOAT_EQ(b->d0.at<float>(265, 370), 25.0f);
  EXPECT_FLOAT_EQ(b->d1.at<float>(265, 370), 31.25f);
  EXPECT_TRUE(std::isnan(b->u.at<float>(0, 0)));
}

TEST(SceneFlow3DTest, PerPixelHelpersInvertEachOther) {
  const CameraIntrinsics cam;  // KITTI-like
  Eigen::Vector3d p0, p1;
  BackProjectSceneFlow(cam, 800, 200, -12.5, 3.25, 40.0, 44.0, &p0, &p1);
  EXPECT_NEAR(p0.z(), cam.fx * cam.baseline / 40.0, 1e-12);
  EXPECT_NEAR(p1.z(), cam.fx * cam.baseline / 44.0, 1e-12);
  const Eigen::Vector4d f = SceneFlowFromMotion(cam, 800, 200, p0, p1 - p0);
  EXPECT_NEAR(f[0], -12.5, 1e-9);
  EXPECT_NEAR(f[1], 3.25, 1e-9);
  EXPECT_NEAR(f[2], 40.0, 1e-9);
  EXPECT_NEAR(f[3], 44.0, 1e-9);
}

TEST(SceneFlow3DTest, RoundTripToFloatPrecision) {
  const CameraIntrinsics cam;
  const int h = 60, w = 90;
  SceneFlow f = SceneFlow::Create(h, w);
  cv::RNG rng(7);
  for (int r = 0; r < h; ++r)
    for (int c = 0; c < w; ++c) {
      f.u.at<float>(r, c) = static_cast<float>(rng.uniform(-60.0, 60.0));
      f.v.at<float>(r, c) = static_cast<float>(rng.uniform(-20.0, 20.0));
      f.d0.at<float>(r, c) = static_cast<float>(rng.uniform(1.0, 120.0));
      f.d1.at<float>(r, c) = static_cast<float>(rng.uniform(1.0, 120.0));
    }
  auto s3 = SceneFlowTo3D(f, cam);
  ASSERT_TRUE(s3.ok());
  auto back = SceneFlowFrom3D(s3->points_t, s3->motion, cam);
  ASSERT_TRUE(back.ok());
  // The 3D planes are float32 (relative precision 6e-8): P1 = P0 + M carries an absolute error
  // of about 6e-8 * (|P0| + |M|) metres, i.e. 6e-8 * fx * (|P0| + |M|) / Z1 pixels. Allow 16x.
  const double eps = 16 * 6e-8;
  int checked = 0;
  for (int r = 0; r < h; ++r)
    for (int c = 0; c < w; ++c) {
      const cv::Vec3f p0 = s3->points_t.at<cv::Vec3f>(r, c), m = s3->motion.at<cv::Vec3f>(r, c);
      const double z1 = p0[2] + m[2];
      const double tol_px = eps * cam.fx * (cv::norm(p0) + cv::norm(m)) / z1 + 1e-5;
      const double tol_rel = eps * (cv::norm(p0) + cv::norm(m)) / z1 + 1e-6;
      EXPECT_NEAR(back->u.at<float>(r, c), f.u.at<float>(r, c), tol_px);
      EXPECT_NEAR(back->v.at<float>(r, c), f.v.at<float>(r, c), tol_px);
      EXPECT_NEAR(back->d0.at<float>(r, c) / f.d0.at<float>(r, c), 1.0, 1e-6);
      EXPECT_NEAR(back->d1.at<float>(r, c) / f.d1.at<float>(r, c), 1.0, tol_rel);
      ++checked;
    }
  EXPECT_EQ(checked, h * w);

  // And the other way: 3D -> scene flow -> 3D.
  auto again = SceneFlowTo3D(*back, cam);
  ASSERT_TRUE(again.ok());
  EXPECT_LT(cv::norm(again->motion, s3->motion, cv::NORM_INF), 1e-2);  // metres, Z up to 384 m
  cv::Mat rel;
  cv::absdiff(again->points_t, s3->points_t, rel);
  for (int r = 0; r < h; ++r)
    for (int c = 0; c < w; ++c) {
      const cv::Vec3f p = s3->points_t.at<cv::Vec3f>(r, c);
      EXPECT_LT(rel.at<cv::Vec3f>(r, c)[2], 1e-5 * p[2]);
    }
}

TEST(SceneFlow3DTest, InvalidInputsPropagatePerPixel) {
  SceneFlow f = SceneFlow::Create(2, 3, 10.0f);
  f.d1.at<float>(0, 0) = kInvalid;  // P0 ok, P1 and motion NaN
  f.d0.at<float>(0, 1) = 0.0f;      // P0 invalid (d0 must be > 0), P1 ok
  f.u.at<float>(0, 2) = kInvalid;   // P1 invalid
  f.d1.at<float>(1, 0) = -3.0f;     // P1 invalid
  auto r = SceneFlowTo3D(f, SimpleCamera());
  ASSERT_TRUE(r.ok());
  EXPECT_FALSE(std::isnan(r->points_t.at<cv::Vec3f>(0, 0)[2]));
  EXPECT_TRUE(std::isnan(r->points_t1.at<cv::Vec3f>(0, 0)[2]));
  EXPECT_TRUE(std::isnan(r->motion.at<cv::Vec3f>(0, 0)[0]));
  EXPECT_TRUE(std::isnan(r->points_t.at<cv::Vec3f>(0, 1)[2]));
  EXPECT_FALSE(std::isnan(r->points_t1.at<cv::Vec3f>(0, 1)[2]));
  EXPECT_TRUE(std::isnan(r->motion.at<cv::Vec3f>(0, 1)[1]));
  EXPECT_TRUE(std::isnan(r->points_t1.at<cv::Vec3f>(0, 2)[2]));
  EXPECT_TRUE(std::isnan(r->points_t1.at<cv::Vec3f>(1, 0)[2]));
  EXPECT_FALSE(std::isnan(r->motion.at<cv::Vec3f>(1, 1)[2]));

  // Inverse: a point moving behind the camera keeps only d0.
  cv::Mat pts(1, 2, CV_32FC3, cv::Scalar(0.0f, 0.0f, 5.0f)),
      mot(1, 2, CV_32FC3, cv::Scalar(0, 0, -6.0f));
  mot.at<cv::Vec3f>(0, 1) = cv::Vec3f(0, 0, 1);
  auto b = SceneFlowFrom3D(pts, mot, SimpleCamera());
  ASSERT_TRUE(b.ok());
  EXPECT_FLOAT_EQ(b->d0.at<float>(0, 0), 50.0f);
  EXPECT_TRUE(std::isnan(b->d1.at<float>(0, 0)));
  EXPECT_TRUE(std::isnan(b->u.at<float>(0, 0)));
  EXPECT_FLOAT_EQ(b->d1.at<float>(0, 1), 250.0f / 6.0f);
}

TEST(SceneFlow3DTest, ShapeAndTypeErrors) {
  SceneFlow f = SceneFlow::Create(4, 5, 1.0f);
  f.v = cv::Mat(4, 6, CV_32FC1, cv::Scalar(1));
  auto r = SceneFlowTo3D(f, SimpleCamera());
  ASSERT_FALSE(r.ok());
  EXPECT_NE(r.message().find("plane v"), std::string::npos) << r.message();
  f = SceneFlow::Create(4, 5, 1.0f);
  f.d1 = cv::Mat(4, 5, CV_64FC1, cv::Scalar(1));
  EXPECT_FALSE(SceneFlowTo3D(f, SimpleCamera()).ok());
  EXPECT_FALSE(SceneFlowTo3D(SceneFlow{}, SimpleCamera()).ok());
  CameraIntrinsics bad = SimpleCamera();
  bad.baseline = -1;
  EXPECT_FALSE(SceneFlowTo3D(SceneFlow::Create(2, 2, 1.0f), bad).ok());

  cv::Mat a(3, 3, CV_32FC3, cv::Scalar::all(1)), b(3, 4, CV_32FC3, cv::Scalar::all(1));
  EXPECT_FALSE(SceneFlowFrom3D(a, b, SimpleCamera()).ok());
  EXPECT_FALSE(SceneFlowFrom3D(cv::Mat(3, 3, CV_32FC1), a, SimpleCamera()).ok());
  EXPECT_FALSE(SceneFlowFrom3D(cv::Mat(), cv::Mat(), SimpleCamera()).ok());
}

}  // namespace
}  // namespace dlf::calib
