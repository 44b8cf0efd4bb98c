#include "scene_model.h"

#include "constants.h"

#include <ceres/rotation.h>
#include <Eigen/Eigenvalues>

#include <opencv2/imgproc.hpp>
#include <opencv2/ximgproc.hpp>

#include <algorithm>
#include <cmath>
#include <limits>
#include <optional>
#include <random>

namespace dlf::refinement::internal {

Pose PoseFromMotion(const EgoMotion& m) {
  Pose p{};
  ceres::RotationMatrixToAngleAxis(m.rotation.data(),
                                   p.data());  // Eigen is column-major, as Ceres expects
  for (int k = 0; k < 3; ++k) p[3 + k] = m.translation(k);
  return p;
}

EgoMotion MotionFromPose(const Pose& p) {
  EgoMotion m;
  ceres::AngleAxisToRotationMatrix(p.data(), m.rotation.data());
  m.translation = Eigen::Vector3d(p[3], p[4], p[5]);
  return m;
}

RigidCamera LevelCamera(const calib::CameraIntrinsics& cam, double sx, double sy) {
  RigidCamera k;
  k.fx = cam.fx * sx;
  k.fy = cam.fy * sy;
  k.cx = (cam.cx + 0.5) * sx - 0.5;
  k.cy = (cam.cy + 0.5) * sy - 0.5;
  k.fb = k.fx * cam.baseline;
  return k;
}

cv::Mat LabelsAtLevel(const cv::Mat& labels, int w, int h) {
  if (labels.cols == w && labels.rows == h) return labels.clone();
  cv::Mat o;
  cv::resize(labels, o, cv::Size(w, h), 0, 0, cv::INTER_NEAREST);
  return o;
}

void InduceRigidFlow(const cv::Mat& labels, const std::vector<Pose>& poses, const RigidCamera& cam,
                     std::vector<double>* x) {
  ParallelRows(labels.rows, [&](int r) {
    for (int c = 0; c < labels.cols; ++c) {
      const int l = labels.at<int>(r, c);
      if (l < 0 || l >= static_cast<int>(poses.size())) continue;
      double* p = &(*x)[4 * (static_cast<size_t>(r) * labels.cols + c)];
      double col, row, z1;
      if (!RigidTarget(cam, c, r, p[2], poses[l].data(), &col, &row, &z1)) continue;
      p[0] = col - c;
      p[1] = row - r;
      p[3] = cam.fb / z1;
    }
  });
}

void FinalizeRigidPixels(const SceneFlow& init, const RefinementOptions& o, SceneModel* m,
                         SceneFlow* solved) {
  const int w = solved->width(), h = solved->height();
  const EgoMotion ego = MotionFromPose(m->poses[0]);
  // New label of each old label: 0 stays, kept objects are renumbered, dropped ones become -1.
  std::vector<int> relabel(m->poses.size(), -1);
  relabel[0] = 0;
  std::vector<ObjectMotion> kept;
  std::vector<Pose> poses{m->poses[0]};
  for (ObjectMotion obj : m->objects) {
    const EgoMotion fit = MotionFromPose(m->poses[obj.label]);
    const Eigen::Vector3d at_t1 = fit.rotation * obj.centroid_m + fit.translation;
    const Eigen::Vector3d ransac_t1 = obj.motion.rotation * obj.centroid_m + obj.motion.translation;
    if (!(OwnDisplacement(ego, fit, obj.centroid_m).norm() <= o.object_max_speed_m) ||
        !((at_t1 - ransac_t1).norm() <= o.object_max_refit_m))
      continue;
    relabel[obj.label] = static_cast<int>(kept.size()) + 1;
    poses.push_back(m->poses[obj.label]);
    obj.label = relabel[obj.label];
    kept.push_back(obj);
  }
  m->objects = kept;
  m->poses = poses;
  ParallelRows(h, [&](int r) {
    for (int c = 0; c < w; ++c) {
      int& lab = m->labels.at<int>(r, c);
      if (lab < 0) continue;
      lab = relabel[lab];
      const float u = solved->u.at<float>(r, c), v = solved->v.at<float>(r, c),
                  d1 = solved->d1.at<float>(r, c);
      if (lab >= 0 && std::abs(u) <= w && std::abs(v) <= h && d1 > 0 && std::isfinite(d1)) continue;
      lab = -1;
      solved->u.at<float>(r, c) = init.u.at<float>(r, c);
      solved->v.at<float>(r, c) = init.v.at<float>(r, c);
      solved->d0.at<float>(r, c) = init.d0.at<float>(r, c);
      solved->d1.at<float>(r, c) = init.d1.at<float>(r, c);
    }
  });
}

namespace {

// Motion stereo from the initial flow: per pixel, the depth along the ray whose image under
// the camera motion is nearest (algebraically) to the flow's target, its disparity, the
// reprojection residual of that point (pixels: the flow's distance from the epipolar line)
// and the disparity's standard deviation for a flow error of flow_sigma_px (from the rate
// at which the target moves with the disparity). NaN where there is no solution in front
// of both cameras.
struct MotionStereo {
  cv::Mat disparity, residual_px, sigma;
};

MotionStereo TriangulateFromFlow(const SceneFlow& flow, const EgoMotion& ego,
                                 const calib::CameraIntrinsics& cam, double flow_sigma_px) {
  const int w = flow.width(), h = flow.height();
  const float nan = std::numeric_limits<float>::quiet_NaN();
  MotionStereo ms{cv::Mat(h, w, CV_32FC1, cv::Scalar(nan)),
                  cv::Mat(h, w, CV_32FC1, cv::Scalar(nan)),
                  cv::Mat(h, w, CV_32FC1, cv::Scalar(nan))};
  const Eigen::Matrix3d& R = ego.rotation;
  const Eigen::Vector3d& t = ego.translation;
  const double fb = cam.fx * cam.baseline;
  auto project = [&](const Eigen::Vector3d& a, double z, Eigen::Vector2d* q) {
    const Eigen::Vector3d p = z * (R * a) + t;
    if (!(p.z() > 1e-3)) return false;
    *q = cam.Project(p);
    return true;
  };
  ParallelRows(h, [&](int r) {
    for (int c = 0; c < w; ++c) {
      const double u = flow.u.at<float>(r, c), v = flow.v.at<float>(r, c);
      if (!std::isfinite(u) || !std::isfinite(v)) continue;
      const Eigen::Vector3d a((c - cam.cx) / cam.fx, (r - cam.cy) / cam.fy, 1.0);
      const Eigen::Vector3d b = R * a;
      const double mx = (c + u - cam.cx) / cam.fx, my = (r + v - cam.cy) / cam.fy;
      // z (mx b_z - b_x) = t_x - mx t_z, and the same in y: least squares in z.
      const double ax = mx * b.z() - b.x(), ay = my * b.z() - b.y();
      const double bx = t.x() - mx * t.z(), by = t.y() - my * t.z();
      const double den = ax * ax + ay * ay;
      if (!(den > 1e-12)) continue;
      const double z = (ax * bx + ay * by) / den;
      if (!(z > 0.5) || !(z < 1e4)) continue;
      Eigen::Vector2d q, q2;
      const double eps = 0.01;
      if (!project(a, z, &q) || !project(a, z / (1 + eps), &q2)) continue;
      const double d = fb / z;
      const double rate =
          (q2 - q).norm() / (eps * d);  // pixels of target motion per pixel of disparity
      ms.disparity.at<float>(r, c) = static_cast<float>(d);
      ms.residual_px.at<float>(r, c) = static_cast<float>(std::hypot(q.x() - c - u, q.y() - r - v));
      ms.sigma.at<float>(r, c) = static_cast<float>(flow_sigma_px / std::max(rate, 1e-6));
    }
  });
  return ms;
}

// The initial d0 fused with the motion stereo of the initial flow (inverse-variance weights;
// the initial d0 is as certain as its LiDAR confidence says) and, per pixel, the disagreement
// of the two in standard deviations (0 where motion stereo has no solution).
void FuseDisparity(const Level& L, const MotionStereo& ms, const cv::Mat& gate,
                   const RefinementOptions& o, cv::Mat* fused, cv::Mat* zscore) {
  *fused = L.init.d0.clone();
  *zscore = cv::Mat(L.h, L.w, CV_32FC1, cv::Scalar(0.0f));
  ParallelRows(L.h, [&](int r) {
    for (int c = 0; c < L.w; ++c) {
      const double dt = ms.disparity.at<float>(r, c), st = ms.sigma.at<float>(r, c);
      if (!std::isfinite(dt) || !std::isfinite(st) ||
          !(ms.residual_px.at<float>(r, c) < kMotionStereoMaxFlowError * o.static_flow_px) ||
          (!gate.empty() && !gate.at<uchar>(r, c)))
        continue;
      const double dl = L.init.d0.at<float>(r, c);
      const double conf =
          L.has_d0 ? std::clamp(static_cast<double>(L.d0conf.at<float>(r, c)), 0.0, 1.0) : 0.5;
      const double sl = std::min(0.5 / std::max(conf, 0.02), 0.5 * std::abs(dl) + 0.5);
      const double wl = 1 / (sl * sl), wt = 1 / (st * st);
      fused->at<float>(r, c) = static_cast<float>((wl * dl + wt * dt) / (wl + wt));
      zscore->at<float>(r, c) =
          static_cast<float>(std::abs(dt - dl) / std::sqrt(sl * sl + st * st));
    }
  });
}

// Log-odds that each pixel is static under the camera motion, before smoothing; -10 where the
// rigid flow (of the fused d0) does not exist (invalid d0, behind the camera at t+1).
cv::Mat StaticLogOdds(const Level& L, const SceneFlow& rigid, const MotionStereo& ms,
                      const cv::Mat& zscore, const RefinementOptions& o) {
  const int w = L.w, h = L.h;
  cv::Mat ru, rv;
  const cv::Mat bad = FiniteRigidFlow(rigid, &ru, &rv);
  const cv::Mat c_init = WindowMean(L.init_cost, 2);
  const cv::Mat c_rigid = WindowMean(PhotometricCostMap(L, ru, rv, o), 2);
  cv::Mat d1s, c1s;
  if (L.has_d1) SampleD1AtTargets(L, ru, rv, &d1s, &c1s);
  cv::Mat lo(h, w, CV_32FC1);
  ParallelRows(h, [&](int r) {
    for (int c = 0; c < w; ++c) {
      if (bad.at<uchar>(r, c)) {
        lo.at<float>(r, c) = -10.0f;
        continue;
      }
      double l = o.static_prior_logodds;
      // Flow: its distance from the epipolar line (motion stereo's residual), else from the
      // rigid flow; and the agreement of its depth with the LiDAR-based d0.
      double e = ms.residual_px.at<float>(r, c);
      if (!std::isfinite(e))
        e = std::hypot(L.init.u.at<float>(r, c) - ru.at<float>(r, c),
                       L.init.v.at<float>(r, c) - rv.at<float>(r, c));
      e /= o.static_flow_px;
      const double z = zscore.at<float>(r, c);
      double flow_ev =
          std::clamp(2.0 - 0.5 * e * e, -3.0, 2.0) + std::clamp(1.0 - 0.5 * z * z, -3.0, 1.0);
      const double tc = c + ru.at<float>(r, c), tr = r + rv.at<float>(r, c);
      const bool inside = tc >= 0 && tr >= 0 && tc <= w - 1 && tr <= h - 1;
      const double photo = inside ? std::clamp((c_init.at<float>(r, c) - c_rigid.at<float>(r, c)) /
                                                   o.static_photometric_scale,
                                               -3.0, 3.0)
                                  : 0.0;
      if (o.static_explained_scale > 0 && flow_ev < 0) {
        // The initial flow disagrees with the rigid flow. Where the rigid flow explains the
        // images better, the initial flow is the likelier to be wrong; where the rigid target
        // leaves the image, the initial flow cannot be checked: in both cases the
        // disagreement is weaker evidence of motion.
        flow_ev *= inside ? std::clamp(1.0 - photo / o.static_explained_scale, 0.0, 1.0) : 0.0;
      }
      l += flow_ev + photo;
      if (L.has_d1) {
        const double d1r = rigid.d1.at<float>(r, c);
        const double ed = std::abs(d1s.at<float>(r, c) - d1r) /
                          std::max(o.static_disparity_px, kRelativeDisparityTolerance * d1r);
        l += std::clamp(static_cast<double>(c1s.at<float>(r, c)), 0.0, 1.0) *
             std::clamp(1.5 - 0.5 * ed * ed, -3.0, 1.5);
      }
      lo.at<float>(r, c) = static_cast<float>(l);
    }
  });
  return lo;
}

// Connected components of `mask` (4-neighbours) that also split where d0 jumps by more than
// max(1 px, 10 % of d0): a moving car and the moving car behind it are different segments.
// Returns the component id per pixel (-1 outside the mask) and the number of components.
int DepthAwareComponents(const cv::Mat& mask, const cv::Mat& d0, cv::Mat* comp) {
  *comp = cv::Mat(mask.size(), CV_32SC1, cv::Scalar(-1));
  int n = 0;
  std::vector<cv::Point> stack;
  for (int r = 0; r < mask.rows; ++r)
    for (int c = 0; c < mask.cols; ++c) {
      if (!mask.at<uchar>(r, c) || comp->at<int>(r, c) >= 0) continue;
      comp->at<int>(r, c) = n;
      stack.assign(1, cv::Point(c, r));
      while (!stack.empty()) {
        const cv::Point p = stack.back();
        stack.pop_back();
        const float dp = d0.at<float>(p);
        const cv::Point nb[4] = {{p.x + 1, p.y}, {p.x - 1, p.y}, {p.x, p.y + 1}, {p.x, p.y - 1}};
        for (const cv::Point& q : nb) {
          if (q.x < 0 || q.y < 0 || q.x >= mask.cols || q.y >= mask.rows) continue;
          if (!mask.at<uchar>(q) || comp->at<int>(q) >= 0) continue;
          if (std::abs(d0.at<float>(q) - dp) > std::max(1.0f, 0.1f * dp)) continue;
          comp->at<int>(q) = n;
          stack.push_back(q);
        }
      }
      ++n;
    }
  return n;
}

// Median of the flow disagreement between `flow` and the rigid flow of `motion` over
// `pixels` (infinity when none is valid).
double MedianFlowDisagreement(const std::vector<cv::Point>& pixels, const SceneFlow& flow,
                              const EgoMotion& motion, const calib::CameraIntrinsics& cam) {
  std::vector<float> e;
  for (const cv::Point& p : pixels) {
    const float d = flow.d0.at<float>(p);
    if (!(d > 0)) continue;
    const Eigen::Vector3d q = motion.rotation * cam.BackProject(p.x, p.y, d) + motion.translation;
    if (!(q.z() > 1e-3)) continue;
    const Eigen::Vector2d t = cam.Project(q);
    e.push_back(static_cast<float>(
        std::hypot(t.x() - p.x - flow.u.at<float>(p), t.y() - p.y - flow.v.at<float>(p))));
  }
  if (e.empty()) return std::numeric_limits<double>::infinity();
  std::nth_element(e.begin(), e.begin() + e.size() / 2, e.end());
  return e[e.size() / 2];
}

// RefinementOptions::free_to_static: the free pixels (label < 0) that go to the static
// background: all of them, or with free_to_static_min_confidence those whose anchor
// confidence reaches it (near enough to a LiDAR point for the anchors to pin their d0), and
// with free_to_static_min_probability those not clearly moving.
cv::Mat FreeToStaticMask(const Level& L, const cv::Mat& labels, const cv::Mat& probability,
                         const RefinementOptions& o) {
  cv::Mat mask = labels < 0;
  if (o.free_to_static_min_confidence > 0 && L.has_d0)
    mask &= L.d0conf >= static_cast<float>(o.free_to_static_min_confidence);
  if (o.free_to_static_min_probability > 0)
    mask &= probability >= static_cast<float>(o.free_to_static_min_probability);
  return mask;
}

// The ground plane n . P + d = 0 (camera frame, metres, |n| = 1, n pointing up: n.y < 0) of
// the static LiDAR points below the camera: RANSAC on 3-point planes near horizontal, then a
// least-squares refit on the inliers (thresholds: kGround* in constants.h). nullopt with too
// few points or inliers.
std::optional<Eigen::Vector4d> GroundPlane(const SparseDepth& lidar0, const cv::Mat& labels,
                                           const calib::CameraIntrinsics& cam) {
  std::vector<Eigen::Vector3d> pts;
  for (const LidarPoint& p : lidar0.points) {
    const int c = static_cast<int>(std::lround(p.x)), r = static_cast<int>(std::lround(p.y));
    if (c < 0 || r < 0 || c >= labels.cols || r >= labels.rows || !(p.d > 0) ||
        !std::isfinite(p.d) || labels.at<int>(r, c) != 0)
      continue;
    const Eigen::Vector3d q = cam.BackProject(p.x, p.y, p.d);
    if (q.y() > kGroundMinDropM) pts.push_back(q);
  }
  if (pts.size() < kGroundMinPoints) return std::nullopt;
  std::mt19937 rng(7);
  std::uniform_int_distribution<size_t> pick(0, pts.size() - 1);
  Eigen::Vector4d best(0, -1, 0, 0);
  size_t best_n = 0;
  for (int it = 0; it < kGroundRansacIterations; ++it) {
    const Eigen::Vector3d a = pts[pick(rng)], b = pts[pick(rng)], c = pts[pick(rng)];
    Eigen::Vector3d n = (b - a).cross(c - a);
    if (!(n.norm() > 1e-9)) continue;
    n.normalize();
    if (n.y() > 0) n = -n;
    if (-n.y() < std::cos(kGroundMaxTiltDeg * M_PI / 180.0)) continue;
    const double d = -n.dot(a);
    size_t inliers = 0;
    for (const auto& q : pts) inliers += std::abs(n.dot(q) + d) < kGroundInlierM;
    if (inliers > best_n) best_n = inliers, best = Eigen::Vector4d(n.x(), n.y(), n.z(), d);
  }
  if (best_n < kGroundMinPoints) return std::nullopt;
  // Least squares on the inliers: the normal is the smallest principal direction.
  Eigen::Vector3d mean = Eigen::Vector3d::Zero();
  std::vector<Eigen::Vector3d> in;
  for (const auto& q : pts)
    if (std::abs(best.head<3>().dot(q) + best.w()) < kGroundInlierM) in.push_back(q), mean += q;
  mean /= static_cast<double>(in.size());
  Eigen::Matrix3d cov = Eigen::Matrix3d::Zero();
  for (const auto& q : in) cov += (q - mean) * (q - mean).transpose();
  Eigen::SelfAdjointEigenSolver<Eigen::Matrix3d> es(cov);
  Eigen::Vector3d n = es.eigenvectors().col(0);
  if (n.y() > 0) n = -n;
  return Eigen::Vector4d(n.x(), n.y(), n.z(), -n.dot(mean));
}

// RefinementOptions::ground_is_static_m: pixels of rigid objects and free pixels whose point
// (from the fused d0) lies within that height of the ground plane go static: the road does
// not move, whatever segment it leaked into.
void GroundToStatic(const Level& L, const SparseDepth& lidar0, const calib::CameraIntrinsics& cam,
                    const RefinementOptions& o, SceneModel* m) {
  if (!(o.ground_is_static_m > 0)) return;
  const auto plane = GroundPlane(lidar0, m->labels, cam);
  if (!plane) return;
  for (int r = 0; r < L.h; ++r)
    for (int c = 0; c < L.w; ++c) {
      int& lab = m->labels.at<int>(r, c);
      const float d = m->d0.at<float>(r, c);
      if (lab == 0 || !(d > 0) || !std::isfinite(d)) continue;
      const Eigen::Vector3d q = cam.BackProject(c, r, d);
      if (std::abs(plane->head<3>().dot(q) + plane->w()) < o.ground_is_static_m) lab = 0;
    }
}

// The static hypothesis of the initial d0: its rigid flow under the camera motion (invalid
// pixels 0, FiniteRigidFlow) and that flow's per-pixel photometric cost. Shared by the
// motion-stereo gate and the objects' photometric test.
struct StaticHypothesis {
  cv::Mat u, v, cost;
};

StaticHypothesis StaticHypothesisOfInitialD0(const Level& L, const EgoMotion& ego,
                                             const calib::CameraIntrinsics& cam,
                                             const RefinementOptions& o) {
  StaticHypothesis h;
  FiniteRigidFlow(RigidSceneFlow(L.init.d0, ego, cam), &h.u, &h.v);
  h.cost = PhotometricCostMap(L, h.u, h.v, o);
  return h;
}

// RefinementOptions::object_min_photometric_gain: an object stays only where its motion explains
// the images better than the camera motion does. Over its segment, the photometric cost of the
// rigid flow its motion induces (from the initial d0) must be below (1 - gain) times that of
// the camera motion's rigid flow; a segment the camera motion explains as well is static
// background whose initial flow was wrong. Surviving objects are renumbered 1..K.
void DropObjectsTheCameraMotionExplains(const Level& L, const StaticHypothesis& still,
                                        const calib::CameraIntrinsics& cam,
                                        const RefinementOptions& o, SceneModel* m) {
  if (!(o.object_min_photometric_gain >= 0) || m->objects.empty()) return;
  cv::Mat ou = still.u.clone(), ov = still.v.clone();
  std::vector<EgoMotion> motion(m->poses.size());
  for (size_t k = 0; k < m->poses.size(); ++k) motion[k] = MotionFromPose(m->poses[k]);
  ParallelRows(L.h, [&](int r) {
    for (int c = 0; c < L.w; ++c) {
      const int lab = m->labels.at<int>(r, c);
      const float d = L.init.d0.at<float>(r, c);
      if (lab < 1 || !(d > 0) || !std::isfinite(d)) continue;
      const Eigen::Vector3d q =
          motion[lab].rotation * cam.BackProject(c, r, d) + motion[lab].translation;
      if (!(q.z() > 1e-3)) continue;
      const Eigen::Vector2d t = cam.Project(q);
      ou.at<float>(r, c) = static_cast<float>(t.x() - c);
      ov.at<float>(r, c) = static_cast<float>(t.y() - r);
    }
  });
  const cv::Mat& ce = still.cost;
  const cv::Mat co = PhotometricCostMap(L, ou, ov, o);
  std::vector<double> se(m->poses.size(), 0.0), so(m->poses.size(), 0.0);
  for (int r = 0; r < L.h; ++r)
    for (int c = 0; c < L.w; ++c) {
      const int lab = m->labels.at<int>(r, c);
      if (lab < 1) continue;
      se[lab] += ce.at<float>(r, c);
      so[lab] += co.at<float>(r, c);
    }
  std::vector<int> relabel(m->poses.size(), 0);
  std::vector<ObjectMotion> kept;
  std::vector<Pose> poses{m->poses[0]};
  for (ObjectMotion obj : m->objects) {
    if (!(so[obj.label] < (1.0 - o.object_min_photometric_gain) * se[obj.label])) continue;
    relabel[obj.label] = static_cast<int>(kept.size()) + 1;
    poses.push_back(m->poses[obj.label]);
    obj.label = relabel[obj.label];
    kept.push_back(obj);
  }
  if (kept.size() == m->objects.size()) return;
  for (int r = 0; r < L.h; ++r)
    for (int c = 0; c < L.w; ++c) {
      int& lab = m->labels.at<int>(r, c);
      if (lab >= 1) lab = relabel[lab];
    }
  m->objects = kept;
  m->poses = poses;
}

}  // namespace

SceneModel BuildSceneModel(const Level& L, const cv::Mat& image0, const SparseDepth& lidar0,
                           const EgoMotion& ego, const calib::CameraIntrinsics& cam,
                           const RefinementOptions& o) {
  const int w = L.w, h = L.h;
  SceneModel m;
  m.poses.push_back(PoseFromMotion(ego));

  // Static probability: evidence log-odds, smoothed edge-aware along I0, through a logistic.
  const MotionStereo ms = TriangulateFromFlow(L.init, ego, cam, 0.5 * o.static_flow_px);
  cv::Mat zscore;
  std::optional<StaticHypothesis> still;  // computed once, when a test needs it
  if (o.motion_stereo_photometric_gate) still = StaticHypothesisOfInitialD0(L, ego, cam, o);
  cv::Mat gate;  // RefinementOptions::motion_stereo_photometric_gate
  if (o.motion_stereo_photometric_gate) {
    gate = WindowMean(L.init_cost, 2) < WindowMean(still->cost, 2);
    if (o.motion_stereo_gate_min_confidence > 0 && L.has_d0)
      gate |= L.d0conf < static_cast<float>(o.motion_stereo_gate_min_confidence);
    if (o.motion_stereo_gate_max_lidar_distance_px > 0)
      gate |= L.lidar_distance > static_cast<float>(o.motion_stereo_gate_max_lidar_distance_px);
  }
  FuseDisparity(L, ms, gate, o, &m.d0, &zscore);
  cv::Mat lo = StaticLogOdds(L, RigidSceneFlow(m.d0, ego, cam), ms, zscore, o);
  if (o.static_smoothing > 0) {
    cv::Mat s;
    cv::ximgproc::fastGlobalSmootherFilter(image0, lo, s, o.static_smoothing, kStaticSmootherSigma);
    lo = s;
  }
  m.probability.create(h, w, CV_32FC1);
  for (int r = 0; r < h; ++r)
    for (int c = 0; c < w; ++c)
      m.probability.at<float>(r, c) = 1.0f / (1.0f + std::exp(-lo.at<float>(r, c)));

  // Labels: static where P > 0.5; the moving rest, cleaned of specks, in depth-aware segments.
  cv::Mat moving = m.probability <= 0.5f;
  cv::morphologyEx(moving, moving, cv::MORPH_OPEN,
                   cv::getStructuringElement(cv::MORPH_RECT, cv::Size(3, 3)));
  m.labels = cv::Mat(h, w, CV_32SC1, cv::Scalar(-1));
  m.labels.setTo(0, m.probability > 0.5f);
  if (!o.rigid_objects) {
    GroundToStatic(L, lidar0, cam, o, &m);
    if (o.free_to_static) m.labels.setTo(0, FreeToStaticMask(L, m.labels, m.probability, o));
    return m;
  }
  cv::Mat comp;
  const int n = DepthAwareComponents(moving, L.init.d0, &comp);
  std::vector<std::vector<cv::Point>> pixels(n);
  for (int r = 0; r < h; ++r)
    for (int c = 0; c < w; ++c)
      if (comp.at<int>(r, c) >= 0) pixels[comp.at<int>(r, c)].emplace_back(c, r);
  // LiDAR points per component.
  std::vector<SparseDepth> points(n);
  for (const LidarPoint& p : lidar0.points) {
    const int c = static_cast<int>(std::lround(p.x)), r = static_cast<int>(std::lround(p.y));
    if (c < 0 || r < 0 || c >= w || r >= h || !(p.d > 0) || !std::isfinite(p.d)) continue;
    const int id = comp.at<int>(r, c);
    if (id >= 0) points[id].points.push_back(p);
  }
  EgoMotionOptions eo;
  eo.ransac_iterations = kObjectRansacIterations;
  eo.inlier_flow_px = o.object_inlier_px;
  for (int id = 0; id < n; ++id) {
    const std::vector<cv::Point>& px = pixels[id];
    if (static_cast<int>(px.size()) < o.object_min_pixels) continue;
    ObjectMotion obj;
    obj.pixels = static_cast<int>(px.size());
    SparseDepth corr = points[id];
    obj.from_lidar = static_cast<int>(corr.points.size()) >= o.object_min_lidar_points;
    if (!obj.from_lidar) {  // pixels of the segment with their initial d0, a sample of them
      corr.points.clear();
      const size_t step = std::max<size_t>(1, px.size() / kMaxObjectFitSamples);
      for (size_t k = 0; k < px.size(); k += step)
        corr.points.push_back(
            {static_cast<float>(px[k].x), static_cast<float>(px[k].y), L.init.d0.at<float>(px[k])});
    }
    obj.correspondences = static_cast<int>(corr.points.size());
    auto fit = EstimateEgoMotionFromSceneFlow(corr, L.init, cam, eo);
    if (!fit.ok() ||
        fit->inliers < std::max(6.0, o.object_min_inlier_fraction * obj.correspondences))
      continue;
    if (!(MedianFlowDisagreement(px, L.init, *fit, cam) < 2 * o.object_inlier_px)) continue;
    Eigen::Vector3d sum = Eigen::Vector3d::Zero();
    int cnt = 0;
    for (const cv::Point& p : px)
      if (L.init.d0.at<float>(p) > 0) {
        sum += cam.BackProject(p.x, p.y, L.init.d0.at<float>(p));
        ++cnt;
      }
    obj.centroid_m = cnt ? Eigen::Vector3d(sum / cnt) : Eigen::Vector3d::Zero();
    // Not faster than object_max_speed_m once the camera motion is removed; a segment that
    // moves with the camera (within object_static_speed_m) is static background after all.
    const double speed = OwnDisplacement(ego, *fit, obj.centroid_m).norm();
    if (!(speed <= o.object_max_speed_m)) continue;
    if (speed < o.object_static_speed_m) {
      for (const cv::Point& p : px) m.labels.at<int>(p) = 0;
      continue;
    }
    obj.motion = *fit;
    obj.label = static_cast<int>(m.objects.size()) + 1;
    for (const cv::Point& p : px) m.labels.at<int>(p) = obj.label;
    m.poses.push_back(PoseFromMotion(obj.motion));
    m.objects.push_back(obj);
  }
  if (o.object_min_photometric_gain >= 0 && !m.objects.empty()) {
    if (!still) still = StaticHypothesisOfInitialD0(L, ego, cam, o);
    DropObjectsTheCameraMotionExplains(L, *still, cam, o, &m);
  }
  GroundToStatic(L, lidar0, cam, o, &m);
  if (o.free_to_static) m.labels.setTo(0, FreeToStaticMask(L, m.labels, m.probability, o));
  return m;
}

}  // namespace dlf::refinement::internal
