#include <dlf/calib/kitti_calib.h>
#include <dlf/refinement/ego_motion.h>
#include <dlf/synth/dataset_writer.h>
#include <dlf/synth/generator.h>

#include "common/test_util.h"

#include <gtest/gtest.h>

#include <Eigen/Geometry>

#include <opencv2/imgcodecs.hpp>
#include <opencv2/imgproc.hpp>

#include <cmath>
#include <cstdio>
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

// A ray-cast scene in frame t's camera coordinates: a textured road 1.6 m below the camera
// and a textured wall 40 m ahead. Each image is rendered by casting its pixels' rays (camera
// t+1: the ray transformed back by the motion), so I1 is exact for the motion, independent
// of the estimator.
struct RayScene {
  calib::CameraIntrinsics cam;
  int w = 400, h = 160;
  // Depth along the ray of pixel (c, r) of frame t, the textured grey value there.
  static double Texture(const Eigen::Vector3d& p) {
    return 0.5 + 0.2 * std::sin(1.7 * p.x() + 0.3 * p.z()) * std::cos(0.9 * p.z() + 0.8 * p.y()) +
           0.15 * std::sin(4.1 * p.x() - 2.3 * p.z() + 5.0 * p.y());
  }
  // The nearer hit of the ray o + s dir (s > 0) with the road (y = 1.6) or the wall (z = 40).
  static Eigen::Vector3d Hit(const Eigen::Vector3d& o, const Eigen::Vector3d& dir) {
    double s = std::numeric_limits<double>::infinity();
    if (dir.y() > 1e-9) s = (1.6 - o.y()) / dir.y();
    if (dir.z() > 1e-9) s = std::min(s, (40.0 - o.z()) / dir.z());
    return o + s * dir;
  }
  // Frame t (R = I, t = 0) or t+1 (camera_t1_from_camera_t = R, t).
  cv::Mat Render(const Eigen::Matrix3d& R, const Eigen::Vector3d& t) const {
    cv::Mat im(h, w, CV_8UC1);
    const Eigen::Vector3d o = -R.transpose() * t;  // camera t+1's centre in frame t
    for (int r = 0; r < h; ++r)
      for (int c = 0; c < w; ++c) {
        const Eigen::Vector3d ray((c - cam.cx) / cam.fx, (r - cam.cy) / cam.fy, 1.0);
        const double g = Texture(Hit(o, R.transpose() * ray));
        im.at<uchar>(r, c) = cv::saturate_cast<uchar>(255.0 * g);
      }
    return im;
  }
  RayScene() {
    cam.cx = w / 2.0;
    cam.cy = h / 2.0 - 20;
    cam.fx = cam.fy = 300;
  }
};

TEST(EgoMotionTest, PhotometricRefinementRecoversTheMotionOfARayCastScene) {
  RayScene s;
  const Eigen::Matrix3d R =
      Eigen::AngleAxisd(0.01, Eigen::Vector3d(0.1, 1, 0.05).normalized()).toRotationMatrix();
  const Eigen::Vector3d t(0.04, -0.01, -1.0);
  const cv::Mat i0 = s.Render(Eigen::Matrix3d::Identity(), Eigen::Vector3d::Zero());
  const cv::Mat i1 = s.Render(R, t);
  SparseDepth lidar;
  lidar.width = s.w;
  lidar.height = s.h;
  for (int r = 3; r < s.h; r += 6)
    for (int c = 4; c < s.w; c += 7) {
      const Eigen::Vector3d ray((c - s.cam.cx) / s.cam.fx, (r - s.cam.cy) / s.cam.fy, 1.0);
      const Eigen::Vector3d p = RayScene::Hit(Eigen::Vector3d::Zero(), ray);
      lidar.points.push_back({float(c), float(r), float(s.cam.DisparityFromDepth(p.z()))});
    }
  // Starts: a flow's motion 20 % short and 8 cm to the side (what a flow that underestimates
  // the motion gives), and no motion at all.
  EgoMotion off, still;
  off.rotation = R;
  off.translation = Eigen::Vector3d(0.12, -0.01, -0.8);
  auto m = RefinePhotometricEgoMotion(i0, i1, lidar, s.cam, {still, off});
  ASSERT_TRUE(m.ok()) << m.message();
  EXPECT_LT((m->motion.translation - t).norm(), 0.02) << m->motion.translation.transpose();
  EXPECT_LT(Eigen::AngleAxisd(m->motion.rotation * R.transpose()).angle(), 0.001);
  EXPECT_GT(m->motion.inliers, 0.8 * m->points);
  EXPECT_LT(m->residual, 0.02);
  // A brightness change between the frames (gain 1.2, bias -0.05) is fitted, not mistaken for
  // motion.
  cv::Mat brighter;
  i1.convertTo(brighter, CV_8UC1, 1.2, -0.05 * 255);
  auto b = RefinePhotometricEgoMotion(i0, brighter, lidar, s.cam, {off});
  ASSERT_TRUE(b.ok()) << b.message();
  EXPECT_LT((b->motion.translation - t).norm(), 0.02) << b->motion.translation.transpose();
  EXPECT_NEAR(b->gain, 1.2, 0.05);
  // Colour input gives the same motion as grey.
  cv::Mat c0, c1;
  cv::Mat ch0[3] = {i0, i0, i0}, ch1[3] = {i1, i1, i1};
  cv::merge(ch0, 3, c0);
  cv::merge(ch1, 3, c1);
  auto c = RefinePhotometricEgoMotion(c0, c1, lidar, s.cam, {off});
  ASSERT_TRUE(c.ok()) << c.message();
  EXPECT_LT((c->motion.translation - t).norm(), 0.02);
}

// A generated driving frame (test split 000004: the camera 0.51 m forward, a van 9 m ahead
// that moves forward almost as fast) on which the coarse-to-fine solve pulls a start 5 %
// short of the true motion to about 0.25-0.30 m; the finest level alone keeps it. Found when
// a model's flow put 49.6 % of the LiDAR points on the flow's motion, under the 50 % that
// sends the pipeline to this refinement, and network + refined SF went from 7 to 51 %.
TEST(EgoMotionTest, PhotometricRefinementKeepsARightStartTheCoarseLevelsPullAway) {
  auto f = synth::GenerateFrame(synth::SplitSeed(synth::Split::kTest, 4));
  ASSERT_TRUE(f.ok()) << f.message();
  const Eigen::Matrix3d R = f->camera_t1_from_camera_t.topLeftCorner<3, 3>();
  const Eigen::Vector3d t = f->camera_t1_from_camera_t.topRightCorner<3, 1>();
  ASSERT_GT(t.norm(), 0.45);
  EgoMotion short_start, still;
  short_start.rotation = R;
  short_start.translation = 0.95 * t;
  auto m =
      RefinePhotometricEgoMotion(f->image0, f->image1, f->lidar0, f->camera, {still, short_start});
  ASSERT_TRUE(m.ok()) << m.message();
  EXPECT_LT((m->motion.translation - t).norm(), 0.05)
      << m->motion.translation.transpose() << " (true " << t.transpose() << ")";
  EXPECT_EQ(m->start, 1);
}

// A generated driving frame (test split 000015) with a 1000-point ring LiDAR: 18 % of the
// points lie on moving cars. Under the default Cauchy scale, nearly quadratic at these
// residuals, they pull the fit from no motion to a wrong minimum about 7 cm off; refined and
// compared under the tight scale they are outliers, and the fit finds the camera's motion.
TEST(EgoMotionTest, PhotometricRefinementUnderTheTightScaleIgnoresMovingCars) {
  synth::GeneratorOptions g;
  g.lidar.pattern = synth::LidarOptions::Pattern::kRaycast;
  g.lidar.num_points = 1000;
  auto f = synth::GenerateFrame(synth::SplitSeed(synth::Split::kTest, 15), g);
  ASSERT_TRUE(f.ok()) << f.message();
  const Eigen::Vector3d t = f->camera_t1_from_camera_t.topRightCorner<3, 1>();
  PhotometricEgoMotionOptions o;
  o.tight_loss_scale = 0;
  auto wide =
      RefinePhotometricEgoMotion(f->image0, f->image1, f->lidar0, f->camera, {EgoMotion{}}, o);
  o.tight_loss_scale = 0.005;
  auto tight =
      RefinePhotometricEgoMotion(f->image0, f->image1, f->lidar0, f->camera, {EgoMotion{}}, o);
  ASSERT_TRUE(wide.ok()) << wide.message();
  ASSERT_TRUE(tight.ok()) << tight.message();
  EXPECT_GT((wide->motion.translation - t).norm(), 0.04) << wide->motion.translation.transpose();
  EXPECT_LT((tight->motion.translation - t).norm(), 0.01)
      << tight->motion.translation.transpose() << " (true " << t.transpose() << ")";
}

TEST(EgoMotionTest, PhotometricRefinementRejectsBadInput) {
  RayScene s;
  const cv::Mat i0 = s.Render(Eigen::Matrix3d::Identity(), Eigen::Vector3d::Zero());
  SparseDepth lidar;
  for (int k = 0; k < 100; ++k) lidar.points.push_back({float(10 + 3 * k), 100.0f, 20.0f});
  auto none = RefinePhotometricEgoMotion(i0, i0, lidar, s.cam, {});
  ASSERT_FALSE(none.ok());
  EXPECT_NE(none.message().find("no start"), std::string::npos) << none.message();
  cv::Mat small;
  cv::resize(i0, small, cv::Size(), 0.5, 0.5);
  auto sizes = RefinePhotometricEgoMotion(i0, small, lidar, s.cam, {EgoMotion{}});
  ASSERT_FALSE(sizes.ok());
  EXPECT_NE(sizes.message().find("one size"), std::string::npos) << sizes.message();
  cv::Mat f;
  i0.convertTo(f, CV_32FC1);
  EXPECT_FALSE(RefinePhotometricEgoMotion(f, f, lidar, s.cam, {EgoMotion{}}).ok());
  SparseDepth few = lidar;
  few.points.resize(10);
  auto fp = RefinePhotometricEgoMotion(i0, i0, few, s.cam, {EgoMotion{}});
  ASSERT_FALSE(fp.ok());
  EXPECT_NE(fp.message().find("at least 20"), std::string::npos) << fp.message();
  SparseDepth nan = lidar;
  for (auto& p : nan.points) p.d = std::nanf("");
  EXPECT_FALSE(RefinePhotometricEgoMotion(i0, i0, nan, s.cam, {EgoMotion{}}).ok());
  PhotometricEgoMotionOptions o;
  o.levels = 0;
  EXPECT_FALSE(RefinePhotometricEgoMotion(i0, i0, lidar, s.cam, {EgoMotion{}}, o).ok());
  o = {};
  o.inlier_grey = std::nan("");
  EXPECT_FALSE(o.Validate().ok());
  o = {};
  o.tight_loss_scale = -0.01;
  const Status tight = o.Validate();
  ASSERT_FALSE(tight.ok());
  EXPECT_NE(tight.message().find("tight_loss_scale"), std::string::npos) << tight.message();
}

// Real frames: the five static KITTI 2012 scenes. The truth is the PnP fit of the ground-truth
// flow at every ground-truth disparity pixel. The photometric refinement sees only the images
// and 5000 points sampled from the ground-truth disparity (as the paper samples its LiDAR),
// and starts from a motion 15 % short and 5 cm to the side (the error of a flow that
// underestimates the motion) and from no motion.
TEST(EgoMotionTest, PhotometricRefinementOnRealFrames) {
  DLF_REQUIRE_SHARED_DATA("kitti-2012-flow");
  const std::string dir = shared_dir + "/kitti-2012-flow";
  for (const char* id : {"000027", "000074", "000138", "000151", "000174"}) {
    auto cam_or = calib::ReadKittiStereoCamera(dir + "/calib/" + id + ".txt");
    ASSERT_TRUE(cam_or.ok()) << id << ": " << cam_or.message();
    const calib::CameraIntrinsics cam = *cam_or;
    const cv::Mat i0 =
        cv::imread(dir + "/image_0/" + std::string(id) + "_10.png", cv::IMREAD_GRAYSCALE);
    const cv::Mat i1 =
        cv::imread(dir + "/image_0/" + std::string(id) + "_11.png", cv::IMREAD_GRAYSCALE);
    const cv::Mat disp =
        cv::imread(dir + "/disp_occ/" + std::string(id) + "_10.png", cv::IMREAD_UNCHANGED);
    const cv::Mat flow =
        cv::imread(dir + "/flow_occ/" + std::string(id) + "_10.png", cv::IMREAD_UNCHANGED);
    ASSERT_FALSE(i0.empty() || i1.empty() || disp.empty() || flow.empty()) << id;
    SceneFlow gt = SceneFlow::Create(i0.rows, i0.cols);
    SparseDepth all;
    for (int r = 0; r < disp.rows; ++r)
      for (int c = 0; c < disp.cols; ++c) {
        const double d = disp.at<uint16_t>(r, c) / 256.0;
        const cv::Vec3w f = flow.at<cv::Vec3w>(r, c);  // B, G, R = valid, v, u
        if (!(d > 0) || f[0] == 0) continue;
        gt.u.at<float>(r, c) = (f[2] - 32768.0f) / 64.0f;
        gt.v.at<float>(r, c) = (f[1] - 32768.0f) / 64.0f;
        all.points.push_back({float(c), float(r), float(d)});
      }
    EgoMotionOptions eo;
    eo.inlier_flow_px = 1.0;
    auto truth = EstimateEgoMotionFromSceneFlow(all, gt, cam, eo);
    ASSERT_TRUE(truth.ok()) << id << ": " << truth.message();
    std::mt19937 rng(11);
    std::shuffle(all.points.begin(), all.points.end(), rng);
    SparseDepth lidar = all;
    lidar.points.resize(5000);
    EgoMotion off = *truth;
    off.translation = 0.85 * truth->translation + Eigen::Vector3d(0.05, 0, 0);
    auto m = RefinePhotometricEgoMotion(i0, i1, lidar, cam, {EgoMotion{}, off});
    ASSERT_TRUE(m.ok()) << id << ": " << m.message();
    const double dt = (m->motion.translation - truth->translation).norm();
    const double dr = Eigen::AngleAxisd(m->motion.rotation * truth->rotation.transpose()).angle();
    std::printf(
        "frame %s: |t| %.3f m, translation error %.3f m, rotation error %.4f deg, start %d, "
        "inliers %d of %d, residual %.4f, gain %.3f\n",
        id, truth->translation.norm(), dt, dr * 180 / M_PI, m->start, m->motion.inliers, m->points,
        m->residual, m->gain);
    // Measured: 0.007-0.032 m (000074, the longest motion, the largest), 0.013-0.047 degrees.
    EXPECT_LT(dt, 0.05) << id;
    EXPECT_LT(dr * 180 / M_PI, 0.1) << id;
    EXPECT_GT(m->motion.inliers, 0.5 * m->points) << id;
  }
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
