// LiDAR-image edge alignment: an analytic scene, real KITTI frames with a right and a wrong
// calibration, and bad input.
#include <dlf/calib/alignment.h>
#include <dlf/calib/kitti_calib.h>

#include <gtest/gtest.h>

#include <Eigen/Geometry>
#include <opencv2/imgcodecs.hpp>
#include <opencv2/imgproc.hpp>

#include <cmath>
#include <string>
#include <vector>

#include "common/test_util.h"

namespace dlf::calib {
namespace {

using dlf::testing::Contains;

constexpr double kPi = 3.14159265358979323846;

// Points of the camera frame (X, Y, Z) with their pixels, as a projection gives them.
LidarPoint Point(const CameraIntrinsics& cam, const Eigen::Vector3d& p) {
  const Eigen::Vector2d x = cam.Project(p);
  LidarPoint q;
  q.x = static_cast<float>(x.x());
  q.y = static_cast<float>(x.y());
  q.d = static_cast<float>(cam.DisparityFromDepth(p.z()));
  q.X = static_cast<float>(p.x());
  q.Y = static_cast<float>(p.y());
  q.Z = static_cast<float>(p.z());
  return q;
}

std::vector<LidarPoint> Transformed(const CameraIntrinsics& cam, const std::vector<LidarPoint>& pts,
                                    const Eigen::Matrix3d& r, const Eigen::Vector3d& t) {
  std::vector<LidarPoint> out;
  for (const auto& p : pts) {
    const Eigen::Vector3d q = r * Eigen::Vector3d(p.X, p.Y, p.Z) + t;
    if (q.z() > 0.1) out.push_back(Point(cam, q));
  }
  return out;
}

Eigen::Matrix3d Rotation(int axis, double deg) {
  return Eigen::AngleAxisd(deg * kPi / 180, Eigen::Vector3d::Unit(axis)).toRotationMatrix();
}

// A textureless wall at 20 m with three boxes at 6-9 m in front of it, drawn brighter than the
// wall; a dense "scan" of every pixel (a point per pixel, like a scan line's neighbours).
struct Scene {
  CameraIntrinsics cam;
  cv::Mat image;
  std::vector<LidarPoint> points;
};

Scene BoxScene() {
  Scene s;
  s.cam.fx = s.cam.fy = 500;
  s.cam.cx = 319.5;
  s.cam.cy = 159.5;
  const int w = 640, h = 320;
  s.image = cv::Mat(h, w, CV_8UC1, cv::Scalar(60));
  cv::Mat depth(h, w, CV_64F, cv::Scalar(20.0));
  const cv::Rect boxes[3] = {{80, 60, 120, 150}, {300, 120, 90, 160}, {470, 40, 110, 110}};
  const double z[3] = {6, 8, 9};
  for (int i = 0; i < 3; ++i) {
    s.image(boxes[i]).setTo(160 + 30 * i);
    depth(boxes[i]).setTo(z[i]);
  }
  cv::GaussianBlur(s.image, s.image, cv::Size(), 0.8);
  for (int r = 0; r < h; r += 2)
    for (int c = 0; c < w; ++c) {
      const double zz = depth.at<double>(r, c);
      s.points.push_back(Point(s.cam, s.cam.BackProject(c, r, s.cam.DisparityFromDepth(zz))));
    }
  return s;
}

TEST(AlignmentTest, RightCalibrationIsItsOwnBestAndARotatedOneIsFoundOut) {
  const Scene s = BoxScene();
  auto right = CheckLidarAlignment(s.image, s.cam, s.points);
  ASSERT_TRUE(right.ok()) << right.message();
  ASSERT_TRUE(right->checked);
  EXPECT_GT(right->edge_points, 300);
  EXPECT_GT(right->lift, 2.0);  // the boxes' contours are the only edges of the image
  EXPECT_DOUBLE_EQ(right->gain, 1.0);
  EXPECT_FALSE(right->looks_wrong);
  EXPECT_EQ(right->BestPerturbationText(), "");

  // The scan rotated by 1 degree about the camera's y axis (about 9 px at these depths): the
  // check finds the rotation back.
  auto wrong = CheckLidarAlignment(
      s.image, s.cam, Transformed(s.cam, s.points, Rotation(1, 1.0), Eigen::Vector3d::Zero()));
  ASSERT_TRUE(wrong.ok()) << wrong.message();
  ASSERT_TRUE(wrong->checked);
  EXPECT_TRUE(wrong->looks_wrong) << wrong->gain;
  EXPECT_DOUBLE_EQ(wrong->best_rotation_deg.y(), -1.0);
  EXPECT_EQ(wrong->BestPerturbationText(),
            "rotating the scan by -1.00 degrees about the camera's y axis");

  // Moved 12 cm down (the points' y grows): moving them back up scores best.
  auto moved = CheckLidarAlignment(
      s.image, s.cam,
      Transformed(s.cam, s.points, Eigen::Matrix3d::Identity(), Eigen::Vector3d(0, 0.12, 0)));
  ASSERT_TRUE(moved.ok()) << moved.message();
  EXPECT_TRUE(moved->looks_wrong) << moved->gain;
  EXPECT_LT(moved->best_translation_m.y() + moved->best_rotation_deg.x(), 0.0)
      << moved->BestPerturbationText();
}

TEST(AlignmentTest, ColourImagesUseTheChannelMean) {
  const Scene s = BoxScene();
  cv::Mat bgr;
  cv::cvtColor(s.image, bgr, cv::COLOR_GRAY2BGR);
  auto grey = CheckLidarAlignment(s.image, s.cam, s.points);
  auto colour = CheckLidarAlignment(bgr, s.cam, s.points);
  ASSERT_TRUE(grey.ok() && colour.ok());
  EXPECT_NEAR(colour->score, grey->score, 1e-6);
}

TEST(AlignmentTest, FlatOrSparseScansAreNotChecked) {
  Scene s = BoxScene();
  // A flat wall: no depth edge at all.
  std::vector<LidarPoint> wall;
  for (int r = 0; r < 320; r += 2)
    for (int c = 0; c < 640; c += 2)
      wall.push_back(Point(s.cam, s.cam.BackProject(c, r, s.cam.DisparityFromDepth(20.0))));
  auto flat = CheckLidarAlignment(s.image, s.cam, wall);
  ASSERT_TRUE(flat.ok());
  EXPECT_FALSE(flat->checked);
  EXPECT_EQ(flat->edge_points, 0);
  EXPECT_FALSE(flat->looks_wrong);
  // Points without 3D coordinates (a raster's) are skipped.
  for (auto& p : s.points) p.X = p.Y = p.Z = kInvalid;
  auto raster = CheckLidarAlignment(s.image, s.cam, s.points);
  ASSERT_TRUE(raster.ok());
  EXPECT_FALSE(raster->checked);
}

TEST(AlignmentTest, BadInputIsRefused) {
  const Scene s = BoxScene();
  auto empty = CheckLidarAlignment(cv::Mat(), s.cam, s.points);
  ASSERT_FALSE(empty.ok());
  EXPECT_TRUE(Contains(empty.message(), "CV_8UC1 or CV_8UC3")) << empty.message();
  cv::Mat f32;
  s.image.convertTo(f32, CV_32F);
  EXPECT_FALSE(CheckLidarAlignment(f32, s.cam, s.points).ok());
  AlignmentOptions o;
  o.depth_jump = 1.0;
  auto bad = CheckLidarAlignment(s.image, s.cam, s.points, o);
  ASSERT_FALSE(bad.ok());
  EXPECT_TRUE(Contains(bad.message(), "depth_jump")) << bad.message();
  o = {};
  o.rotation_steps_deg.clear();
  EXPECT_FALSE(o.Validate().ok());
  o = {};
  o.warn_gain = std::nan("");
  EXPECT_FALSE(o.Validate().ok());
  CameraIntrinsics cam = s.cam;
  cam.fx = 0;
  EXPECT_FALSE(CheckLidarAlignment(s.image, cam, s.points).ok());
}

// Real frames: KITTI 2012's ground-truth disparity is accumulated Velodyne scans projected
// with the right calibration, so back-projecting it gives a dense scan that lines up with the
// image. Each frame is checked as it is, with the error of a rig written from velo_to_cam
// alone (the points left in camera 0's unrectified frame: p = R_rect_00^T (p_2 - T_2), with
// R_rect_00 of the KITTI raw drives of 2011_09_26, about 0.7 degrees in all, and T_2 camera
// 2's offset P_rect_02[:, 3] / fx = (6.22, 0.03, 0.0003) cm), and rotated 0.5 degrees about y.
struct RealFrame {
  CameraIntrinsics cam;
  cv::Mat image;
  std::vector<LidarPoint> points;
};

bool LoadKitti2012(const std::string& dir, const std::string& id, RealFrame* f) {
  auto cam = ReadKittiStereoCamera(dir + "/calib/" + id + ".txt");
  if (!cam.ok()) return false;
  f->cam = *cam;
  f->image = cv::imread(dir + "/image_0/" + id + "_10.png", cv::IMREAD_GRAYSCALE);
  const cv::Mat disp = cv::imread(dir + "/disp_occ/" + id + "_10.png", cv::IMREAD_UNCHANGED);
  if (f->image.empty() || disp.empty() || !(f->cam.fx > 0 && f->cam.baseline > 0)) return false;
  for (int r = 0; r < disp.rows; ++r)
    for (int c = 0; c < disp.cols; ++c) {
      const double d = disp.at<uint16_t>(r, c) / 256.0;
      if (d > 0) f->points.push_back(Point(f->cam, f->cam.BackProject(c, r, d)));
    }
  return true;
}

TEST(AlignmentTest, RealFramesRightAndWrongCalibrations) {
  DLF_REQUIRE_SHARED_DATA("kitti-2012-flow");
  const std::string dir = shared_dir + "/kitti-2012-flow";
  Eigen::Matrix3d r_rect;
  r_rect << 9.999239e-01, 9.837760e-03, -7.445048e-03, -9.869795e-03, 9.999421e-01, -4.278459e-03,
      7.402527e-03, 4.351614e-03, 9.999631e-01;
  const Eigen::Vector3d t2(4.485728e+01 / 7.215377e+02, 2.163791e-01 / 7.215377e+02, 2.745884e-03);
  const Eigen::Matrix3d velo_only = r_rect.transpose();
  int velo_only_found = 0;
  for (const char* id : {"000027", "000074", "000138", "000151", "000174"}) {
    RealFrame f;
    ASSERT_TRUE(LoadKitti2012(dir, id, &f)) << id;
    auto right = CheckLidarAlignment(f.image, f.cam, f.points);
    auto wrong = CheckLidarAlignment(f.image, f.cam,
                                     Transformed(f.cam, f.points, velo_only, -(velo_only * t2)));
    auto rot_y = CheckLidarAlignment(
        f.image, f.cam, Transformed(f.cam, f.points, Rotation(1, 0.5), Eigen::Vector3d::Zero()));
    ASSERT_TRUE(right.ok() && wrong.ok() && rot_y.ok()) << id;
    ASSERT_TRUE(right->checked && wrong->checked && rot_y->checked) << id;
    std::printf(
        "frame %s: edge points %d, lift %.2f, gain right %.3f, velo_to_cam-only %.3f (%s),"
        " 0.5 deg about y %.3f (%s)\n",
        id, right->edge_points, right->lift, right->gain, wrong->gain,
        wrong->BestPerturbationText().c_str(), rot_y->gain, rot_y->BestPerturbationText().c_str());
    EXPECT_FALSE(right->looks_wrong)
        << id << ": " << right->gain << " " << right->BestPerturbationText();
    EXPECT_TRUE(rot_y->looks_wrong) << id << ": " << rot_y->gain;
    velo_only_found += wrong->looks_wrong;
  }
  // Measured: found on 4 of the 5 frames (gains 1.06-1.21; docs/robustness.md).
  EXPECT_GE(velo_only_found, 4);
}

}  // namespace
}  // namespace dlf::calib
