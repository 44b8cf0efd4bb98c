// LiDAR-image edge alignment: an analytic scene, real KITTI frames with a right and a wrong
// calibration, and bad input.
#include <dlf/calib/alignment.h>
#include <dlf/calib/kitti_calib.h>
#include <dlf/synth/lidar_sampling.h>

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
// wall; a "scan" of a point per pixel of every row_step-th row (2: dense; 6: a ring scan, whose
// rings are farther apart than the check's vertical neighbours).
struct Scene {
  CameraIntrinsics cam;
  cv::Mat image;
  std::vector<LidarPoint> points;
};

Scene BoxScene(int row_step = 2) {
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
  for (int r = 0; r < h; r += row_step)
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
  // What the perturbation found does to a point at the boxes' depth (a rotation about x also
  // moves it up or down): it moves the point back up, part of the way (measured: 6.5 of the
  // 12 cm; the greedy search stops at the first round that does not improve).
  const Eigen::Vector3d rv = moved->best_rotation_deg * kPi / 180;
  const Eigen::Matrix3d r = rv.norm() > 0
                                ? Eigen::AngleAxisd(rv.norm(), rv.normalized()).toRotationMatrix()
                                : Eigen::Matrix3d::Identity();
  const Eigen::Vector3d at_boxes(0, 0, 7.5);
  const double dy = (r * at_boxes + moved->best_translation_m - at_boxes).y();
  EXPECT_LT(dy, -0.03) << moved->BestPerturbationText();
  EXPECT_GT(dy, -0.20) << moved->BestPerturbationText();
}

// Rings 6 px apart: the boxes' tops and bottoms lie between two rings (gap contours), their
// sides give too few depth-edge points along the rings for the first test. A rotation about x
// moves every contour off its horizontal image edge; the gap test finds it back.
TEST(AlignmentTest, GapContoursOfARingScanSeeAVerticalError) {
  const Scene s = BoxScene(6);
  auto right = CheckLidarAlignment(s.image, s.cam, s.points);
  ASSERT_TRUE(right.ok()) << right.message();
  EXPECT_FALSE(right->edges_checked) << right->edge_points;
  ASSERT_TRUE(right->gaps.checked) << right->gaps.contours;
  EXPECT_TRUE(right->checked);
  // Every column of each box's top and bottom (the bottom of the box that reaches row 279 lies
  // below the last ring inside it, 276, and above the wall's ring at 282).
  EXPECT_EQ(right->gaps.contours, 2 * (120 + 90 + 110));
  EXPECT_LT(right->gaps.gain, 1.01);  // the right calibration is its own best, but for blur
  EXPECT_FALSE(right->looks_wrong);

  // 1 degree about x: about 9 px up or down at every depth, more than the rings' gap.
  auto tilted = CheckLidarAlignment(
      s.image, s.cam, Transformed(s.cam, s.points, Rotation(0, 1.0), Eigen::Vector3d::Zero()));
  ASSERT_TRUE(tilted.ok()) << tilted.message();
  EXPECT_TRUE(tilted->gaps.looks_wrong) << tilted->gaps.gain;
  EXPECT_TRUE(tilted->looks_wrong);
  EXPECT_TRUE(tilted->GapsDecide());
  EXPECT_LT(tilted->gaps.best_rotation_deg.x(), -0.4) << tilted->BestPerturbationText();
  EXPECT_TRUE(Contains(tilted->BestPerturbationText(), "x axis") ||
              Contains(tilted->BestPerturbationText(), "rotation vector"))
      << tilted->BestPerturbationText();
  // The same scan every second row has no gaps between rings: no gap contour at all.
  auto dense = CheckLidarAlignment(s.image, s.cam, BoxScene(2).points);
  ASSERT_TRUE(dense.ok());
  EXPECT_EQ(dense->gaps.contours, 0);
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
  o = {};
  o.noise_gain = -1;
  EXPECT_TRUE(Contains(o.Validate().message(), "noise_gain")) << o.Validate().message();
  CameraIntrinsics cam = s.cam;
  cam.fx = 0;
  EXPECT_FALSE(CheckLidarAlignment(s.image, cam, s.points).ok());
}

// Real frames: KITTI 2012's ground-truth disparity is accumulated Velodyne scans projected
// with the right calibration, so back-projecting it gives a dense set of points that lines up
// with the image. The error of a rig written from velo_to_cam alone leaves the points in
// camera 0's unrectified frame: p = R_rect_00^T (p_2 - T_2), with R_rect_00 of the KITTI raw
// drives of 2011_09_26 (about 0.7 degrees in all) and T_2 camera 2's offset
// P_rect_02[:, 3] / fx = (6.22, 0.03, 0.0003) cm.
struct RealFrame {
  CameraIntrinsics cam;
  cv::Mat image;
  cv::Mat disparity;  ///< the ground truth, CV_32FC1, 0 = none
  std::vector<LidarPoint> points;
};

// The ground truth `disp` (KITTI uint16 PNG) as the frame's disparity and points.
void SetGroundTruth(const cv::Mat& disp, RealFrame* f) {
  disp.convertTo(f->disparity, CV_32F, 1.0 / 256);
  for (int r = 0; r < disp.rows; ++r)
    for (int c = 0; c < disp.cols; ++c) {
      const double d = f->disparity.at<float>(r, c);
      if (d > 0) f->points.push_back(Point(f->cam, f->cam.BackProject(c, r, d)));
    }
}

bool LoadKitti2012(const std::string& dir, const std::string& id, RealFrame* f) {
  auto cam = ReadKittiStereoCamera(dir + "/calib/" + id + ".txt");
  if (!cam.ok()) return false;
  f->cam = *cam;
  f->image = cv::imread(dir + "/image_0/" + id + "_10.png", cv::IMREAD_GRAYSCALE);
  const cv::Mat disp = cv::imread(dir + "/disp_occ/" + id + "_10.png", cv::IMREAD_UNCHANGED);
  if (f->image.empty() || disp.empty() || !(f->cam.fx > 0 && f->cam.baseline > 0)) return false;
  SetGroundTruth(disp, f);
  return true;
}

// A single scan of a scanning LiDAR emulated from the ground truth (synth::SampleScanLines:
// evenly spaced rings seen from a sensor 8 cm above and 27 cm behind the camera, as KITTI's
// Velodyne sits; per ring and firing azimuth the nearest pixel). The ground truth covers
// elevations below about +2 degrees only (it was recorded with an HDL-64E), so the emulated
// 32- and 16-ring scans lack their upper rings.
struct Sensor {
  const char* name;
  synth::ScanLineOptions scan;
};

std::vector<Sensor> Sensors() {
  Sensor h64{"HDL-64E", {}};  // (a) the defaults: 64 rings +2 ... -24.8 degrees, 0.08 degrees
  Sensor h32{"HDL-32E", {}};
  h32.scan.rings = 32;
  h32.scan.elevation_max_deg = 10.67;
  h32.scan.elevation_min_deg = -30.67;
  h32.scan.azimuth_step_deg = 0.16;
  Sensor v16{"VLP-16", {}};
  v16.scan.rings = 16;
  v16.scan.elevation_max_deg = 15;
  v16.scan.elevation_min_deg = -15;
  v16.scan.azimuth_step_deg = 0.2;
  Sensor h64t{"HDL-64E(b)", {}};  // rings 1.5 px thick
  h64t.scan.elevation_tolerance_px = 0.75;
  Sensor h64a{"HDL-64E(c)", {}};  // 0.16 degrees azimuth (20 Hz)
  h64a.scan.azimuth_step_deg = 0.16;
  return {h64, h32, v16, h64t, h64a};
}

std::vector<LidarPoint> RingScan(const RealFrame& f, const Sensor& sensor) {
  auto s = synth::SampleScanLines(f.disparity, f.cam, sensor.scan);
  EXPECT_TRUE(s.ok()) << s.message();
  return s.ok() ? s->points : std::vector<LidarPoint>{};
}

struct KittiErrors {
  Eigen::Matrix3d velo_only;
  Eigen::Vector3d velo_only_t;
};

// The rig written from velo_to_cam alone (see above): p' = R_rect_00^T (p - T_2).
KittiErrors VeloToCamOnly() {
  Eigen::Matrix3d r_rect;
  r_rect << 9.999239e-01, 9.837760e-03, -7.445048e-03, -9.869795e-03, 9.999421e-01, -4.278459e-03,
      7.402527e-03, 4.351614e-03, 9.999631e-01;
  const Eigen::Vector3d t2(4.485728e+01 / 7.215377e+02, 2.163791e-01 / 7.215377e+02, 2.745884e-03);
  return {r_rect.transpose(), -(r_rect.transpose() * t2)};
}

const char* const kRealIds[5] = {"000027", "000074", "000138", "000151", "000174"};

// One HDL-64E scan per frame, as KITTI's own drives have: each frame alone (too few depth
// edges along its rings to be checked), and the five pooled as one drive (the same error
// applied to each).
TEST(AlignmentTest, RealScansRightAndWrongCalibrations) {
  DLF_REQUIRE_SHARED_DATA("kitti-2012-flow");
  const std::string dir = shared_dir + "/kitti-2012-flow";
  const KittiErrors k = VeloToCamOnly();
  const Sensor hdl64 = Sensors()[0];
  struct Case {
    const char* name;
    Eigen::Matrix3d r;
    Eigen::Vector3d t;
  };
  constexpr int kCases = 7;
  const Case cases[kCases] = {
      {"right", Eigen::Matrix3d::Identity(), Eigen::Vector3d::Zero()},
      {"velo_to_cam only", k.velo_only, k.velo_only_t},
      {"0.5 deg about y", Rotation(1, 0.5), Eigen::Vector3d::Zero()},
      {"0.25 deg about y", Rotation(1, 0.25), Eigen::Vector3d::Zero()},
      {"6 cm along x", Eigen::Matrix3d::Identity(), Eigen::Vector3d(0.06, 0, 0)},
      {"1 deg about x", Rotation(0, 1.0), Eigen::Vector3d::Zero()},
      {"0.5 deg about z", Rotation(2, 0.5), Eigen::Vector3d::Zero()}};
  std::vector<RealFrame> frames(5);
  std::vector<std::vector<LidarPoint>> scans(5);
  for (int i = 0; i < 5; ++i) {
    ASSERT_TRUE(LoadKitti2012(dir, kRealIds[i], &frames[i])) << kRealIds[i];
    scans[i] = RingScan(frames[i], hdl64);
  }
  int found[kCases] = {};
  bool pooled_found[kCases] = {};
  bool gaps_decide[kCases] = {};
  for (int c = 0; c < kCases; ++c) {
    std::vector<AlignmentFrame> drive;
    for (int i = 0; i < 5; ++i) {
      drive.push_back({frames[i].image, frames[i].cam,
                       Transformed(frames[i].cam, scans[i], cases[c].r, cases[c].t)});
      auto one = CheckLidarAlignment(drive.back().image, drive.back().camera, drive.back().points);
      ASSERT_TRUE(one.ok()) << one.message();
      EXPECT_FALSE(one->edges_checked) << kRealIds[i] << " " << one->edge_points;
      std::printf(
          "%-16s frame %s: %zu points, %d edge points, gain %.3f (warns at %.3f), %d gap "
          "contours%s\n",
          cases[c].name, kRealIds[i], drive.back().points.size(), one->edge_points, one->gain,
          one->warn_threshold, one->gaps.contours,
          one->looks_wrong ? one->BestPerturbationText().c_str() : "");
      found[c] += one->looks_wrong;
    }
    auto pooled = CheckLidarAlignment(drive);
    ASSERT_TRUE(pooled.ok()) << pooled.message();
    EXPECT_EQ(pooled->frames, 5);
    std::printf(
        "%-16s pooled: %d edge points, gain %.3f (warns at %.3f); %d gap contours, gain %.3f "
        "(warns at %.3f)%s %s\n",
        cases[c].name, pooled->edge_points, pooled->gain, pooled->warn_threshold,
        pooled->gaps.contours, pooled->gaps.gain, pooled->gaps.warn_threshold,
        pooled->looks_wrong ? ": warned" : "", pooled->BestPerturbationText().c_str());
    pooled_found[c] = pooled->looks_wrong;
    gaps_decide[c] = pooled->GapsDecide();
  }
  // Measured (docs/robustness.md): pooled, no false warning, and every one of these errors
  // found; the vertical ones (about x and z) by the gap contours only.
  EXPECT_EQ(found[0], 0);
  EXPECT_FALSE(pooled_found[0]);
  for (int c = 1; c < kCases; ++c) EXPECT_TRUE(pooled_found[c]) << cases[c].name;
  EXPECT_TRUE(gaps_decide[5]);
  EXPECT_TRUE(gaps_decide[6]);
}

TEST(AlignmentTest, PooledCheckNamesTheBadFrameAndCountsFrames) {
  const Scene s = BoxScene();
  auto none = CheckLidarAlignment(std::vector<AlignmentFrame>{});
  ASSERT_TRUE(none.ok());
  EXPECT_FALSE(none->checked);
  EXPECT_EQ(none->frames, 0);
  // A frame without depth edges adds nothing; the pooled check equals the one-frame one.
  std::vector<LidarPoint> wall;
  for (int r = 0; r < 320; r += 2)
    for (int c = 0; c < 640; c += 2)
      wall.push_back(Point(s.cam, s.cam.BackProject(c, r, s.cam.DisparityFromDepth(20.0))));
  auto one = CheckLidarAlignment(s.image, s.cam, s.points);
  auto two = CheckLidarAlignment({{s.image, s.cam, s.points}, {s.image, s.cam, wall}});
  ASSERT_TRUE(one.ok() && two.ok());
  EXPECT_EQ(two->frames, 1);
  EXPECT_EQ(two->edge_points, one->edge_points);
  EXPECT_DOUBLE_EQ(two->score, one->score);
  auto bad = CheckLidarAlignment({{s.image, s.cam, s.points}, {cv::Mat(), s.cam, s.points}});
  ASSERT_FALSE(bad.ok());
  EXPECT_TRUE(Contains(bad.message(), "frame 1")) << bad.message();
}

// A frame not used to choose the defaults: KITTI 2015 training frame 000046 (colour), its
// ground truth back-projected (and an HDL-64E scan emulated from it) with the intrinsics of the
// 2011_09_26 drives. Its own calibration is not in ../shared/data; back-projection and
// projection use the same intrinsics, so the right calibration is exact either way. Measured
// (docs/robustness.md): no false warning; velo_to_cam only, 0.5 and 0.25 degrees about y and
// 6 cm along x found; 1 degree about x missed (vertical errors show in depth edges up and down,
// which the check uses only 2 px deep). An HDL-64E scan of it alone has too few depth edges
// to be checked.
TEST(AlignmentTest, HeldOutKitti2015ColourFrame) {
  DLF_REQUIRE_SHARED_DATA("kitti-2015-disparity");
  const std::string dir = shared_dir + "/kitti-2015-disparity";
  RealFrame f;
  f.cam.fx = f.cam.fy = 721.5377;
  f.cam.cx = 609.5593;
  f.cam.cy = 172.854;
  f.cam.baseline = 0.5327;
  f.image = cv::imread(dir + "/image_2_000046_10.png", cv::IMREAD_COLOR);
  const cv::Mat disp = cv::imread(dir + "/disp_occ_0_000046_10.png", cv::IMREAD_UNCHANGED);
  ASSERT_FALSE(f.image.empty() || disp.empty());
  SetGroundTruth(disp, &f);
  const KittiErrors k = VeloToCamOnly();
  struct Case {
    const char* name;
    Eigen::Matrix3d r;
    Eigen::Vector3d t;
    bool wrong;
  };
  const Case cases[6] = {
      {"right", Eigen::Matrix3d::Identity(), Eigen::Vector3d::Zero(), false},
      {"velo_to_cam only", k.velo_only, k.velo_only_t, true},
      {"0.5 deg about y", Rotation(1, 0.5), Eigen::Vector3d::Zero(), true},
      {"1 deg about x", Rotation(0, 1.0), Eigen::Vector3d::Zero(), false},
      {"0.25 deg about y", Rotation(1, 0.25), Eigen::Vector3d::Zero(), true},
      {"6 cm along x", Eigen::Matrix3d::Identity(), Eigen::Vector3d(0.06, 0, 0), true}};
  for (const Case& c : cases) {
    auto check = CheckLidarAlignment(f.image, f.cam, Transformed(f.cam, f.points, c.r, c.t));
    ASSERT_TRUE(check.ok()) << check.message();
    ASSERT_TRUE(check->checked);
    std::printf("%s: %zu points, %d edge points, gain %.3f (warns at %.3f)\n", c.name,
                f.points.size(), check->edge_points, check->gain, check->warn_threshold);
    EXPECT_EQ(check->looks_wrong, c.wrong) << c.name;
  }
  auto scan = CheckLidarAlignment(f.image, f.cam, RingScan(f, Sensors()[0]));
  ASSERT_TRUE(scan.ok());
  EXPECT_FALSE(scan->checked) << scan->edge_points;
}

// The table of docs/robustness.md ("Calibration check"): accumulated ground truth and
// emulated HDL-64E, HDL-32E and VLP-16 scans, eight calibration errors, one frame at a time and
// pooled (all five, and each four). About 30 s; run with --gtest_also_run_disabled_tests.
TEST(AlignmentTest, DISABLED_SensorTable) {
  DLF_REQUIRE_SHARED_DATA("kitti-2012-flow");
  const std::string dir = shared_dir + "/kitti-2012-flow";
  const KittiErrors k = VeloToCamOnly();
  AlignmentOptions opt;
  auto sensors = Sensors();
  Sensor dense{"dense", {}};
  dense.scan.rings = 0;  // every ground-truth point
  sensors.insert(sensors.begin(), dense);
  struct Case {
    const char* name;
    Eigen::Matrix3d r;
    Eigen::Vector3d t;
  };
  std::vector<Case> cases = {{"right", Eigen::Matrix3d::Identity(), Eigen::Vector3d::Zero()},
                             {"velo", k.velo_only, k.velo_only_t},
                             {"ry.5", Rotation(1, 0.5), Eigen::Vector3d::Zero()},
                             {"rx1", Rotation(0, 1.0), Eigen::Vector3d::Zero()},
                             {"rz.5", Rotation(2, 0.5), Eigen::Vector3d::Zero()},
                             {"tx6", Eigen::Matrix3d::Identity(), Eigen::Vector3d(0.06, 0, 0)},
                             {"ty6", Eigen::Matrix3d::Identity(), Eigen::Vector3d(0, 0.06, 0)},
                             {"ry.25", Rotation(1, 0.25), Eigen::Vector3d::Zero()}};
  for (const auto& sensor : sensors) {
    std::vector<RealFrame> fr(5);
    std::vector<std::vector<LidarPoint>> scans(5);
    for (int i = 0; i < 5; ++i) {
      ASSERT_TRUE(LoadKitti2012(dir, kRealIds[i], &fr[i]));
      scans[i] = sensor.scan.rings == 0 ? fr[i].points : RingScan(fr[i], sensor);
    }
    for (const auto& cs : cases) {
      std::printf("%-8s %-6s single:", sensor.name, cs.name);
      std::vector<AlignmentFrame> all;
      for (int i = 0; i < 5; ++i) {
        AlignmentFrame af{fr[i].image, fr[i].cam, Transformed(fr[i].cam, scans[i], cs.r, cs.t)};
        auto c = CheckLidarAlignment(af.image, af.camera, af.points, opt);
        std::printf(" %.3f%s(%d)/%.3f%s(%d)", c->gain,
                    !c->edges_checked              ? "-"
                    : c->gain >= c->warn_threshold ? "W"
                                                   : " ",
                    c->edge_points, c->gaps.gain,
                    !c->gaps.checked      ? "-"
                    : c->gaps.looks_wrong ? "W"
                                          : " ",
                    c->gaps.contours);
        all.push_back(af);
      }
      auto pooled = CheckLidarAlignment(all, opt);
      std::printf(" | pooled %.3f%s thr %.3f gaps %.3f%s thr %.3f |", pooled->gain,
                  pooled->edges_checked && pooled->gain >= pooled->warn_threshold ? "W" : " ",
                  pooled->warn_threshold, pooled->gaps.gain, pooled->gaps.looks_wrong ? "W" : " ",
                  pooled->gaps.warn_threshold);
      for (int leave = 0; leave < 5; ++leave) {
        std::vector<AlignmentFrame> four;
        for (int i = 0; i < 5; ++i)
          if (i != leave) four.push_back(all[i]);
        auto c = CheckLidarAlignment(four, opt);
        std::printf(" %.3f%s/%.3f%s", c->gain,
                    !c->edges_checked              ? "-"
                    : c->gain >= c->warn_threshold ? "W"
                                                   : " ",
                    c->gaps.gain,
                    !c->gaps.checked      ? "-"
                    : c->gaps.looks_wrong ? "W"
                                          : " ");
      }
      std::printf("\n");
    }
  }
}

}  // namespace
}  // namespace dlf::calib
