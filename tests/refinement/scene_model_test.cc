// The refinement's scene model (RefinementOptions::scene_model) on an analytic scene with exact
// ground truth: a textured background plane 20 m ahead that is static, a textured box face
// 9 m ahead that moves sideways, and a camera that moves forward. Images are ray-traced from
// the plane equations; ground truth comes from the same geometry.
#include <dlf/refinement/refinement.h>

#include <gtest/gtest.h>

#include <opencv2/core.hpp>
#include <opencv2/imgproc.hpp>

#include <cmath>
#include <cstdio>
#include <functional>
#include <random>

namespace dlf::refinement {
namespace {

constexpr int kW = 256, kH = 128;
constexpr double kWallZ = 20.0, kBoxZ = 9.0;
// Box face in camera-t coordinates at t: X in [kBoxX0, kBoxX1], Y in [kBoxY0, kBoxY1].
constexpr double kBoxX0 = -3.2, kBoxX1 = -1.2, kBoxY0 = -0.8, kBoxY1 = 0.9;

double Texture(double x, double y, double seed) {
  return 0.5 + 0.18 * std::sin(7.1 * x + seed) * std::cos(5.3 * y) +
         0.12 * std::sin(17.0 * x - 11.0 * y + 2 * seed) + 0.08 * std::cos(29.0 * y + 3.0 * x);
}

calib::CameraIntrinsics Camera() {
  calib::CameraIntrinsics k;
  k.fx = k.fy = 180.0;
  k.cx = 127.5;
  k.cy = 63.5;
  k.baseline = 0.54;
  return k;
}

struct World {
  bool ground = false;  // a ground plane at Y = kBoxY1 (the box stands on it, with a shadow)
  Eigen::Vector3d ego_t{0.02, 0.0,
                        -0.8};  // camera_t1_from_camera_t translation (camera moves 0.8 m forward)
  Eigen::Vector3d box_motion{0.45, 0.0,
                             0.0};  // the box's own motion in camera-t coordinates, metres
};

// Grey value seen through pixel (c, r) by a camera at `cam_pos` (camera-t coordinates, no
// rotation), with the box shifted by `box_shift`; *depth_t is the hit's Z in that camera.
double Trace(const calib::CameraIntrinsics& k, double c, double r, const Eigen::Vector3d& cam_pos,
             const Eigen::Vector3d& box_shift, double* z_hit, bool* on_box, bool ground = false) {
  const Eigen::Vector3d dir((c - k.cx) / k.fx, (r - k.cy) / k.fy, 1.0);
  if (ground && dir.y() > 0) {  // the ground plane Y = kBoxY1, in front of the box and the wall
    const double t = (kBoxY1 - cam_pos.y()) / dir.y();
    const Eigen::Vector3d pg = cam_pos + t * dir;
    if (pg.z() < kBoxZ + box_shift.z()) {
      *z_hit = t;
      *on_box = false;
      // The box's shadow: the metre of ground in front of it looks as if it moved with it.
      const Eigen::Vector3d local = pg - box_shift;
      const bool shadow = local.x() >= kBoxX0 && local.x() <= kBoxX1 && local.z() >= kBoxZ - 1.0;
      return shadow ? Texture(0.35 * local.x(), 0.35 * local.z(), 0.9)
                    : Texture(0.35 * pg.x(), 0.35 * pg.z(), 0.3);
    }
  }
  const double zb = kBoxZ + box_shift.z() - cam_pos.z();
  const Eigen::Vector3d pb =
      cam_pos + zb * dir;  // camera-t coordinates of the hit on the box plane
  const double bx = pb.x() - box_shift.x(), by = pb.y() - box_shift.y();
  if (zb > 0 && bx >= kBoxX0 && bx <= kBoxX1 && by >= kBoxY0 && by <= kBoxY1) {
    *z_hit = zb;
    *on_box = true;
    return Texture(bx, by, 1.7);
  }
  const double zw = kWallZ - cam_pos.z();
  const Eigen::Vector3d pw = cam_pos + zw * dir;
  *z_hit = zw;
  *on_box = false;
  return Texture(0.35 * pw.x(), 0.35 * pw.y(), 0.3);
}

struct AnalyticScene {
  RefinementInput input;
  SceneFlow gt;
  cv::Mat box_mask;  // 255 on the moving box at t
};

// `ego_t`: camera_t1_from_camera_t translation (no rotation). Camera position at t+1 in
// camera-t coordinates is -ego_t.
AnalyticScene MakeAnalyticScene(const World& world, int lidar_stride) {
  const calib::CameraIntrinsics k = Camera();
  AnalyticScene s;
  s.input.camera = k;
  s.input.image0.create(kH, kW, CV_8UC3);
  s.input.image1.create(kH, kW, CV_8UC3);
  s.gt = SceneFlow::Create(kH, kW);
  s.box_mask = cv::Mat(kH, kW, CV_8UC1, cv::Scalar(0));
  const Eigen::Vector3d pos1 = -world.ego_t;
  for (int r = 0; r < kH; ++r)
    for (int c = 0; c < kW; ++c) {
      double z0, z1;
      bool box0, box1;
      const double g0 = Trace(k, c, r, Eigen::Vector3d::Zero(), Eigen::Vector3d::Zero(), &z0, &box0,
                              world.ground);
      const double g1 = Trace(k, c, r, pos1, world.box_motion, &z1, &box1, world.ground);
      const auto v0 = cv::saturate_cast<uchar>(255 * g0), v1 = cv::saturate_cast<uchar>(255 * g1);
      s.input.image0.at<cv::Vec3b>(r, c) = {v0, v0, v0};
      s.input.image1.at<cv::Vec3b>(r, c) = {v1, v1, v1};
      // Ground truth of the frame-t point.
      const Eigen::Vector3d p = k.BackProject(c, r, k.DisparityFromDepth(z0));
      const Eigen::Vector3d q =
          p + (box0 ? world.box_motion : Eigen::Vector3d::Zero()) + world.ego_t;
      const Eigen::Vector2d t = k.Project(q);
      s.gt.u.at<float>(r, c) = static_cast<float>(t.x() - c);
      s.gt.v.at<float>(r, c) = static_cast<float>(t.y() - r);
      s.gt.d0.at<float>(r, c) = static_cast<float>(k.DisparityFromDepth(z0));
      s.gt.d1.at<float>(r, c) = static_cast<float>(k.DisparityFromDepth(q.z()));
      if (box0) s.box_mask.at<uchar>(r, c) = 255;
    }
  // LiDAR at t: exact disparities on a grid; the t+1 LiDAR is not given.
  for (int r = 2; r < kH; r += lidar_stride)
    for (int c = 2; c < kW; c += lidar_stride)
      s.input.lidar0.points.push_back(
          {static_cast<float>(c), static_cast<float>(r), s.gt.d0.at<float>(r, c)});
  // Initial estimate: ground truth with a smooth error of up to 1.5 px in the flow, and a 40 x
  // 30 px block of the background whose flow failed (zero) and whose d0 is 30 % too large.
  s.input.init = s.gt.Clone();
  for (int r = 0; r < kH; ++r)
    for (int c = 0; c < kW; ++c) {
      s.input.init.u.at<float>(r, c) +=
          static_cast<float>(1.5 * std::sin(c / 23.0) * std::cos(r / 17.0));
      s.input.init.v.at<float>(r, c) += static_cast<float>(1.0 * std::cos(c / 19.0));
    }
  const cv::Rect failed(180, 70, 40, 30);
  s.input.init.u(failed).setTo(0.0f);
  s.input.init.v(failed).setTo(0.0f);
  s.input.init.d0(failed) *= 1.3;
  return s;
}

double MeanEpe(const SceneFlow& a, const SceneFlow& b, const cv::Mat& mask = cv::Mat()) {
  cv::Mat du = a.u - b.u, dv = a.v - b.v, e;
  cv::magnitude(du, dv, e);
  return cv::mean(e, mask)[0];
}

RefinementOptions TestOptions() {
  RefinementOptions o;
  o.num_threads = 2;
  o.levels = 2;
  o.finest_level = 0;
  o.iterations = {6, 4};
  o.object_min_pixels = 150;
  return o;
}

TEST(SceneModelTest, SegmentsTheMovingBoxAndRecoversBothMotions) {
  const World world;
  AnalyticScene s = MakeAnalyticScene(world, 6);
  Summary sum;
  auto out = Refine(s.input, TestOptions(), &sum);
  ASSERT_TRUE(out.ok()) << out.message();
  ASSERT_TRUE(sum.scene_model_used) << sum.scene_model_note;
  ASSERT_EQ(sum.motion_labels.size(), s.input.image0.size());
  ASSERT_EQ(sum.static_probability.type(), CV_32FC1);

  // Static labels against the truth (the box's rim pixels may go either way).
  cv::Mat rim;
  cv::Mat grown, shrunk;
  cv::dilate(s.box_mask, grown, cv::Mat::ones(7, 7, CV_8UC1));
  cv::erode(s.box_mask, shrunk, cv::Mat::ones(7, 7, CV_8UC1));
  const cv::Mat bg = grown == 0, box = shrunk > 0;
  const cv::Mat labelled_static = sum.motion_labels == 0;
  EXPECT_GT(cv::countNonZero(labelled_static & bg), 0.9 * cv::countNonZero(bg))
      << sum.BriefReport();
  EXPECT_LT(cv::countNonZero(labelled_static & box), 0.05 * cv::countNonZero(box))
      << sum.BriefReport();

  // The camera motion and the box's own motion.
  EXPECT_LT((sum.ego_motion.translation - world.ego_t).norm(), 0.03)
      << sum.ego_motion.translation.transpose();
  ASSERT_GE(sum.objects.size(), 1u) << sum.BriefReport();
  const ObjectMotion* biggest = &sum.objects[0];
  for (const auto& obj : sum.objects)
    if (obj.pixels > biggest->pixels) biggest = &obj;
  EXPECT_LT((biggest->displacement_m - world.box_motion).norm(), 0.1)
      << biggest->displacement_m.transpose();

  // The failed block of background flow and the wrong d0 are repaired.
  const cv::Rect failed(180, 70, 40, 30);
  cv::Mat fmask(s.input.image0.size(), CV_8UC1, cv::Scalar(0));
  fmask(failed).setTo(255);
  EXPECT_LT(MeanEpe(*out, s.gt, fmask), 0.5);
  EXPECT_LT(cv::mean(cv::abs(out->d0 - s.gt.d0), fmask)[0], 0.3);
  EXPECT_LT(MeanEpe(*out, s.gt), 0.5 * MeanEpe(s.input.init, s.gt));

  // Per-point motions (what pipeline::PointMotion reports per scan point): the estimate's 3D
  // point at each LiDAR pixel, P0 from d0 and P1 from the flow and d1, with the camera motion
  // removed, R^T (P1 - t) - P0: static points do not move, the box's points move with it.
  const Eigen::Matrix3d& R = sum.ego_motion.rotation;
  const Eigen::Vector3d& t = sum.ego_motion.translation;
  int static_ok = 0, static_n = 0, box_ok = 0, box_n = 0;
  for (const LidarPoint& p : s.input.lidar0.points) {
    const int c = static_cast<int>(std::lround(p.x)), r = static_cast<int>(std::lround(p.y));
    if (c < 0 || r < 0 || c >= kW || r >= kH) continue;
    const Eigen::Vector3d p0 = s.input.camera.BackProject(c, r, out->d0.at<float>(r, c));
    const Eigen::Vector3d p1 = s.input.camera.BackProject(
        c + out->u.at<float>(r, c), r + out->v.at<float>(r, c), out->d1.at<float>(r, c));
    const Eigen::Vector3d own = R.transpose() * (p1 - t) - p0;
    if (bg.at<uchar>(r, c)) {
      ++static_n;
      static_ok += own.norm() < 0.1;
    } else if (box.at<uchar>(r, c)) {
      ++box_n;
      box_ok += (own - world.box_motion).norm() < 0.15;
    }
  }
  EXPECT_GT(static_ok, 0.9 * static_n);
  // Box points on free-model pixels carry the noise of the initial flow; most are on the object.
  EXPECT_GT(box_ok, 0.6 * box_n) << sum.BriefReport();
}

// Real-frames issue, fix 4: a rigid object's segment leaks onto the road below it (its shadow
// moves with it, and the matcher drags the road's flow along). With ground_is_static_m the
// pixels on the ground plane (fitted to the static LiDAR points) go static.
TEST(SceneModelTest, TheGroundUnderAMovingObjectStaysStatic) {
  World world;
  world.ground = true;
  AnalyticScene s = MakeAnalyticScene(world, 6);
  // The ground pixels in a band below the box's bottom edge get the box's flow in the initial
  // estimate (as if dragged with it), their d0 stays right.
  cv::Mat band(kH, kW, CV_8UC1, cv::Scalar(0));
  int below = 0;
  for (int c = 0; c < kW; ++c) {
    int bottom = -1;
    for (int r = 0; r < kH; ++r)
      if (s.box_mask.at<uchar>(r, c)) bottom = r;
    if (bottom < 0) continue;
    const float bu = s.gt.u.at<float>(bottom, c), bv = s.gt.v.at<float>(bottom, c);
    for (int r = bottom + 1; r < std::min(kH, bottom + 13); ++r) {
      band.at<uchar>(r, c) = 255;
      s.input.init.u.at<float>(r, c) = bu;
      s.input.init.v.at<float>(r, c) = bv;
      ++below;
    }
  }
  ASSERT_GT(below, 200);
  auto run = [&](double ground_m, double* static_share, double* epe) {
    RefinementOptions o = TestOptions();
    o.ground_is_static_m = ground_m;
    Summary sum;
    auto out = Refine(s.input, o, &sum);
    ASSERT_TRUE(out.ok()) << out.message();
    ASSERT_TRUE(sum.scene_model_used) << sum.scene_model_note;
    *static_share = cv::countNonZero((sum.motion_labels == 0) & band) / double(below);
    *epe = MeanEpe(*out, s.gt, band);
  };
  double share_off = 0, epe_off = 0, share_on = 0, epe_on = 0;
  run(0.0, &share_off, &epe_off);
  run(0.1, &share_on, &epe_on);
  EXPECT_GT(share_on, 0.9);
  EXPECT_GT(share_on, share_off + 0.2);
  EXPECT_LT(epe_on, 0.5 * epe_off);
  EXPECT_LT(epe_on, 0.5);
}

TEST(SceneModelTest, BackgroundWithAWrongInitialFlowIsStatic) {
  // Without smoothing of the log-odds, so that each pixel's own evidence decides.
  AnalyticScene s = MakeAnalyticScene(World(), 6);
  // (1) A 60 x 40 px block of textured background whose initial flow is off by 12 px: it
  // disagrees with the camera's rigid flow, which explains the images better.
  const cv::Rect wrong(140, 10, 60, 40);
  ASSERT_EQ(cv::countNonZero(s.box_mask(wrong)), 0);
  s.input.init.u(wrong) += 12.0f;
  // (2) The left border, whose rigid targets leave the image (the camera moves forward), with
  // the zero flow a matcher returns there.
  cv::Mat leaves(s.input.image0.size(), CV_8UC1, cv::Scalar(0));
  for (int r = 0; r < kH; ++r)
    for (int c = 0; c < kW; ++c)
      if (!s.box_mask.at<uchar>(r, c) && c + s.gt.u.at<float>(r, c) < -1.5f)
        leaves.at<uchar>(r, c) = 255;
  ASSERT_GT(cv::countNonZero(leaves), 150);
  s.input.init.u.setTo(0.0f, leaves);
  s.input.init.v.setTo(0.0f, leaves);
  cv::Mat wmask(s.input.image0.size(), CV_8UC1, cv::Scalar(0));
  wmask(wrong).setTo(255);
  auto static_share = [&](const RefinementOptions& o, const cv::Mat& mask) {
    Summary sum;
    auto out = Refine(s.input, o, &sum);
    EXPECT_TRUE(out.ok()) << out.message();
    EXPECT_TRUE(sum.scene_model_used) << sum.scene_model_note;
    return cv::countNonZero((sum.motion_labels == 0) & mask) / double(cv::countNonZero(mask));
  };
  RefinementOptions on = TestOptions();
  on.static_smoothing = 0;
  EXPECT_GT(static_share(on, wmask), 0.9);
  EXPECT_GT(static_share(on, leaves), 0.85);
  // Without the discount, far less of the border whose flow cannot be checked is static (the
  // rigid initial flow near the border and the free pixels' fall-back to the background are
  // off too: either would make the border static by itself).
  RefinementOptions off = on;
  off.static_explained_scale = 0;
  off.border_rigid_px = 0;
  off.free_to_static = false;
  const double without = static_share(off, leaves);
  EXPECT_LT(without, 0.65);
  // The fall-back alone (free pixels near a LiDAR point go static) recovers most of it.
  RefinementOptions fall_back = off;
  fall_back.free_to_static = true;
  EXPECT_GT(static_share(fall_back, leaves), without + 0.1);
}

// RefinementOptions::border_rigid_px: where the camera moves forward, background near the left
// and right borders leaves the image, and a matcher's flow there falls short (here: half the
// true flow) while nothing in the image can correct it. Motion stereo from that flow puts the
// background too far; with the rigid initial flow near the border, d0 stays with the LiDAR and the
// flow is the camera's.
TEST(SceneModelTest, RigidInitialFlowNearTheBorderKeepsTheDisparity) {
  AnalyticScene s = MakeAnalyticScene(World(), 16);  // sparse LiDAR: motion stereo matters
  cv::Mat band(s.input.image0.size(), CV_8UC1, cv::Scalar(0));
  for (int r = 0; r < kH; ++r)
    for (int c = 0; c < kW; ++c) {
      const float tx = c + s.gt.u.at<float>(r, c);
      if (!s.box_mask.at<uchar>(r, c) && (tx < 0 || tx > kW - 1)) {  // leaves the image
        band.at<uchar>(r, c) = 255;
        s.input.init.u.at<float>(r, c) = 0.5f * s.gt.u.at<float>(r, c);
        s.input.init.v.at<float>(r, c) = 0.5f * s.gt.v.at<float>(r, c);
      }
    }
  ASSERT_GT(cv::countNonZero(band), 1000);
  auto errors = [&](double border_px, double* d0_err, double* epe) {
    RefinementOptions o = TestOptions();
    o.border_rigid_px = border_px;
    // The border rule measured alone: with the motion-stereo gate on as well, the border
    // rule's gain is smaller (band d0 error 0.147 -> 0.088 px instead of 0.160 -> 0.060).
    o.motion_stereo_photometric_gate = false;
    Summary sum;
    auto out = Refine(s.input, o, &sum);
    ASSERT_TRUE(out.ok()) << out.message();
    EXPECT_TRUE(sum.scene_model_used) << sum.scene_model_note;
    *d0_err = cv::mean(cv::abs(out->d0 - s.gt.d0), band)[0];
    *epe = MeanEpe(*out, s.gt, band);
    if (border_px > 0) {
      EXPECT_GT(sum.border_rigid_pixels, cv::countNonZero(band) / 2);
    } else {
      EXPECT_EQ(sum.border_rigid_pixels, 0);
    }
  };
  double d0_off, epe_off, d0_on, epe_on;
  errors(0, &d0_off, &epe_off);
  errors(15, &d0_on, &epe_on);
  // Far from every LiDAR point (here: anywhere but at the points) the initial flow stays.
  {
    RefinementOptions o = TestOptions();
    o.border_rigid_px = 15;
    Summary all, near_points;
    ASSERT_TRUE(Refine(s.input, o, &all).ok());
    o.border_rigid_max_lidar_distance_px = 0.5;
    ASSERT_TRUE(Refine(s.input, o, &near_points).ok());
    EXPECT_GT(all.border_rigid_pixels, 1000);
    EXPECT_LE(near_points.border_rigid_pixels, static_cast<int>(s.input.lidar0.points.size()));
  }
  // Measured: d0 error 0.160 -> 0.060 px, EPE 0.149 -> 0.083 px.
  EXPECT_LT(d0_on, 0.5 * d0_off) << d0_off;
  EXPECT_LT(epe_on, 0.7 * epe_off) << epe_off;
}

// Sparse LiDAR on a 16 px grid (motion stereo matters; no pixel is more than 11.3 px from a
// point) and a band of static background, the lower half without the box, whose initial flow
// is 20 % short: the error lies along the epipolar line, so motion stereo would turn it into
// a depth error.
struct ShortFlowBand {
  AnalyticScene s = MakeAnalyticScene(World(), 16);
  cv::Mat band = cv::Mat(kH, kW, CV_8UC1, cv::Scalar(0));

  ShortFlowBand() {
    for (int r = kH / 2; r < kH; ++r)
      for (int c = 0; c < kW; ++c) {
        if (s.box_mask.at<uchar>(r, c)) continue;
        band.at<uchar>(r, c) = 255;
        s.input.init.u.at<float>(r, c) = 0.8f * s.gt.u.at<float>(r, c);
        s.input.init.v.at<float>(r, c) = 0.8f * s.gt.v.at<float>(r, c);
      }
  }
  // Refines with the test options and the camera motion from the images (not the short flow),
  // as `edit` changes them; returns d0 and its mean error in the band.
  double BandD0Error(const std::function<void(RefinementOptions*)>& edit, cv::Mat* d0) const {
    RefinementOptions o = TestOptions();
    o.border_rigid_px = 0;
    o.ego_motion_photometric = true;
    o.ego_motion_photometric_below = 1;
    edit(&o);
    Summary sum;
    auto out = Refine(s.input, o, &sum);
    EXPECT_TRUE(out.ok()) << out.message();
    EXPECT_TRUE(sum.scene_model_used) << sum.scene_model_note;
    if (!out.ok()) return 1e9;
    if (d0) *d0 = out->d0;
    return cv::mean(cv::abs(out->d0 - s.gt.d0), band)[0];
  }
};

TEST(SceneModelTest, MotionStereoFromAFlowTheImagesContradictLeavesTheDisparity) {
  // The images contradict the band's flow; with the photometric gate motion stereo leaves d0
  // there to the LiDAR.
  const ShortFlowBand b;
  auto gate = [](bool on) {
    return [on](RefinementOptions* o) { o->motion_stereo_photometric_gate = on; };
  };
  const double off = b.BandD0Error(gate(false), nullptr), on = b.BandD0Error(gate(true), nullptr);
  // Measured: 0.154 px off, 0.018 px on.
  EXPECT_LT(on, 0.7 * off) << "d0 error in the band: gate off " << off << " px, on " << on;
}

TEST(SceneModelTest, MotionStereoGateAppliesOnlyNearTheLidar) {
  // motion_stereo_gate_max_lidar_distance_px: beyond that distance from every LiDAR point the
  // gate does not apply. A limit of 30 px changes nothing on the 16 px grid, a limit of 4 px
  // ungates most of the band, and motion stereo moves d0 with the short flow again.
  const ShortFlowBand b;
  auto limit = [](double px) {
    return [px](RefinementOptions* o) { o->motion_stereo_gate_max_lidar_distance_px = px; };
  };
  cv::Mat everywhere, far_limit;
  const double e_all = b.BandD0Error(limit(0), &everywhere),
               e_far = b.BandD0Error(limit(30), &far_limit),
               e_near = b.BandD0Error(limit(4), nullptr);
  EXPECT_EQ(cv::norm(everywhere, far_limit, cv::NORM_INF), 0.0);
  EXPECT_EQ(e_all, e_far);
  EXPECT_GT(e_near, 2 * e_all) << "d0 error in the band: gated " << e_all << " px, 4 px limit "
                               << e_near << " px";
}

TEST(SceneModelTest, FixedMotionsKeepTheRansacEstimates) {
  // solve_motions = false holds every pose constant, including poses no residual uses
  // (a regression: holding an unused pose constant aborted inside Ceres).
  AnalyticScene s = MakeAnalyticScene(World(), 6);
  RefinementOptions o = TestOptions();
  o.solve_motions = false;
  o.photometric_weight = 0;  // few residuals touch the poses
  Summary sum;
  auto out = Refine(s.input, o, &sum);
  ASSERT_TRUE(out.ok()) << out.message();
  EXPECT_TRUE(sum.scene_model_used) << sum.scene_model_note;
}

TEST(SceneModelTest, TooFewLidarPointsFallBackToTheFreeModel) {
  AnalyticScene s = MakeAnalyticScene(World(), 6);
  s.input.lidar0.points.resize(5);
  Summary sum;
  auto out = Refine(s.input, TestOptions(), &sum);
  ASSERT_TRUE(out.ok()) << out.message();
  EXPECT_FALSE(sum.scene_model_used);
  EXPECT_NE(sum.scene_model_note.find("free model"), std::string::npos) << sum.scene_model_note;
  EXPECT_TRUE(sum.motion_labels.empty());
  EXPECT_LE(sum.photometric_energy_refined, sum.photometric_energy_initial);
}

TEST(SceneModelTest, StaticCameraFallsBackToTheFreeModel) {
  World world;
  world.ego_t.setZero();
  AnalyticScene s = MakeAnalyticScene(world, 6);
  Summary sum;
  auto out = Refine(s.input, TestOptions(), &sum);
  ASSERT_TRUE(out.ok()) << out.message();
  EXPECT_FALSE(sum.scene_model_used) << sum.BriefReport() << sum.ego_motion.translation.transpose();
  EXPECT_NE(sum.scene_model_note.find("static camera"), std::string::npos) << sum.BriefReport();
  EXPECT_LE(sum.photometric_energy_refined, sum.photometric_energy_initial);
}

TEST(SceneModelTest, IncoherentMotionEverywhereFallsBackToTheFreeModel) {
  // A fully dynamic scene as the flow sees it: every pixel's initial flow is an independent
  // random motion, so no camera motion agrees with enough of the LiDAR points. Judged by the
  // flow alone (ego_motion_photometric off), the refinement falls back to the free model.
  AnalyticScene s = MakeAnalyticScene(World(), 6);
  std::mt19937 rng(5);
  std::uniform_real_distribution<float> jump(-12.0f, 12.0f);
  for (int r = 0; r < kH; r += 4)
    for (int c = 0; c < kW; c += 4) {
      const cv::Rect blk(c, r, 4, 4);
      s.input.init.u(blk).setTo(jump(rng));
      s.input.init.v(blk).setTo(jump(rng));
    }
  RefinementOptions o = TestOptions();
  o.ego_motion_photometric = false;
  Summary sum;
  auto out = Refine(s.input, o, &sum);
  ASSERT_TRUE(out.ok()) << out.message();
  EXPECT_FALSE(sum.scene_model_used) << sum.BriefReport();
  EXPECT_FALSE(sum.scene_model_note.empty());
  EXPECT_LE(sum.photometric_energy_refined, sum.photometric_energy_initial);
  // The images, though, show a static world (all but the box) under the camera motion: the
  // photometric ego-motion finds that motion despite the flow, and the scene
  // model runs.
  RefinementOptions po = TestOptions();
  po.ego_motion_photometric = true;
  Summary ps;
  auto pout = Refine(s.input, po, &ps);
  ASSERT_TRUE(pout.ok()) << pout.message();
  EXPECT_TRUE(ps.ego_motion_photometric);
  EXPECT_TRUE(ps.scene_model_used) << ps.BriefReport();
  EXPECT_LT((ps.ego_motion_initial.translation - World().ego_t).norm(), 0.02)
      << ps.ego_motion_initial.translation.transpose();
  EXPECT_LT(Eigen::AngleAxisd(ps.ego_motion_initial.rotation).angle(), 0.002);
}

// A flow 4 % short everywhere: most LiDAR points still agree with its PnP motion (within
// 1.5 px), so that motion is kept, but it is short too. Polished against the images at full
// resolution (ego_motion_photometric_polish), it becomes the true motion.
TEST(SceneModelTest, AKeptFlowMotionIsPolishedAgainstTheImages) {
  const World world;
  AnalyticScene s = MakeAnalyticScene(world, 6);
  s.input.init.u = 0.96 * s.gt.u;
  s.input.init.v = 0.96 * s.gt.v;
  auto run = [&](bool polish, Summary* sum) {
    RefinementOptions o = TestOptions();
    o.ego_motion_photometric_polish = polish;
    auto out = Refine(s.input, o, sum);
    ASSERT_TRUE(out.ok()) << out.message();
    ASSERT_TRUE(sum->ego_motion_used) << sum->BriefReport();
  };
  Summary kept, polished;
  run(false, &kept);
  run(true, &polished);
  EXPECT_FALSE(kept.ego_motion_photometric);
  EXPECT_GE(kept.ego_motion_inliers, 0.5 * kept.ego_motion_points);  // the flow's motion is kept
  EXPECT_TRUE(polished.ego_motion_photometric);
  EXPECT_TRUE(polished.ego_motion_polished);
  const double e_kept = (kept.ego_motion_initial.translation - world.ego_t).norm();
  const double e_polished = (polished.ego_motion_initial.translation - world.ego_t).norm();
  EXPECT_GT(e_kept, 0.015) << kept.ego_motion_initial.translation.transpose();
  EXPECT_LT(e_polished, 0.005) << polished.ego_motion_initial.translation.transpose();
}

TEST(SceneModelTest, AnObjectTheCameraMotionExplainsIsStaticBackground) {
  // A static world whose initial flow is wrong on one region in a coherent, rigid way (as a
  // network's flow can be): the flow fits a rigid "object" there, but the camera motion
  // explains the images of that region better, so it stays static background.
  World world;
  world.box_motion = Eigen::Vector3d::Zero();  // the box stands still
  AnalyticScene s = MakeAnalyticScene(world, 6);
  const cv::Rect wrong(kW / 2 - 40, kH / 2 - 20, 80, 40);
  cv::Mat region = s.input.init.u(wrong);
  region += 6.0f;  // a rigid-looking shift of 6 px on that region
  // Without the photometric evidence in the static probability (its scale made huge, and no
  // discount of the flow evidence the images contradict), the flow alone calls the region
  // moving; the object check alone must undo it.
  RefinementOptions o = TestOptions();
  o.static_explained_scale = 0;
  o.static_photometric_scale = 1e6;
  o.object_min_photometric_gain = -1;  // off: the region is fitted as an object
  Summary off;
  auto out_off = Refine(s.input, o, &off);
  ASSERT_TRUE(out_off.ok()) << out_off.message();
  o.object_min_photometric_gain = 0.1;
  Summary on;
  auto out = Refine(s.input, o, &on);
  ASSERT_TRUE(out.ok()) << out.message();
  ASSERT_TRUE(off.scene_model_used && on.scene_model_used) << off.BriefReport();
  // Off, the region ends outside the background (its fitted motion was later rejected, so
  // its pixels went free; the flow selection then repairs most of their flow here, not on
  // real frames); on, it is static background and its flow is the static world's.
  EXPECT_GT(off.object_pixels + off.free_pixels, wrong.area() / 2) << off.BriefReport();
  EXPECT_EQ(on.object_pixels + on.free_pixels, 0) << on.BriefReport();
  auto region_epe = [&](const SceneFlow& f) {
    cv::Mat du = f.u(wrong) - s.gt.u(wrong), dv = f.v(wrong) - s.gt.v(wrong), e;
    cv::magnitude(du, dv, e);
    return cv::mean(e)[0];
  };
  EXPECT_LT(region_epe(*out), 0.5);
}

TEST(SceneModelTest, OptionsAreValidated) {
  // Each bad value is refused with a message that names its field.
  auto refused = [](void (*set)(RefinementOptions*), const char* field) {
    RefinementOptions o;
    set(&o);
    EXPECT_NE(o.Validate().message().find(field), std::string::npos) << field;
  };
  refused([](RefinementOptions* o) { o->static_flow_px = 0; }, "static_flow_px");
  refused([](RefinementOptions* o) { o->object_min_inlier_fraction = 1.5; },
          "object_min_inlier_fraction");
  refused([](RefinementOptions* o) { o->object_min_lidar_points = 3; }, "object_min_lidar_points");
  refused([](RefinementOptions* o) { o->static_explained_scale = -1; }, "static_explained_scale");
  refused([](RefinementOptions* o) { o->motion_stereo_gate_min_confidence = -0.1; },
          "motion_stereo_gate_min_confidence");
  refused([](RefinementOptions* o) { o->motion_stereo_gate_max_lidar_distance_px = -1; },
          "motion_stereo_gate_max_lidar_distance_px");
  refused([](RefinementOptions* o) { o->ego_motion_photometric_below = 2; },
          "ego_motion_photometric_below");
  refused([](RefinementOptions* o) { o->object_min_photometric_gain = 1; },
          "object_min_photometric_gain");
  refused([](RefinementOptions* o) { o->free_to_static_min_confidence = 1.2; },
          "free_to_static_min_confidence");
  refused([](RefinementOptions* o) { o->free_to_static_min_confidence = std::nan(""); },
          "free_to_static_min_confidence");
}

}  // namespace
}  // namespace dlf::refinement
