#include <dlf/refinement/ego_motion.h>

#include "level.h"

#include <ceres/autodiff_cost_function.h>
#include <ceres/cubic_interpolation.h>
#include <ceres/loss_function.h>
#include <ceres/problem.h>
#include <ceres/rotation.h>
#include <ceres/solver.h>

#include <Eigen/Geometry>

#include <opencv2/calib3d.hpp>
#include <opencv2/imgproc.hpp>

#include <algorithm>
#include <array>
#include <cmath>
#include <limits>
#include <memory>
#include <string>

namespace dlf::refinement {
namespace {

struct AlignmentResidual {
  AlignmentResidual(const Eigen::Vector3d& a, const Eigen::Vector3d& b) : a_(a), b_(b) {}
  template <typename T>
  bool operator()(const T* angle_axis, const T* t, T* r) const {
    const T p[3] = {T(a_.x()), T(a_.y()), T(a_.z())};
    T q[3];
    ceres::AngleAxisRotatePoint(angle_axis, p, q);
    for (int k = 0; k < 3; ++k) r[k] = q[k] + t[k] - T(b_[k]);
    return true;
  }
  Eigen::Vector3d a_, b_;
};

// --- RefinePhotometricEgoMotion --------------------------------------------------------------

// One pyramid level: grey images in [0, 1] as doubles (row-major), their interpolators and
// the level's camera.
struct PhotoLevel {
  int w = 0, h = 0;
  double sx = 1, sy = 1;  // level pixels per full-resolution pixel
  double fx = 0, fy = 0, cx = 0, cy = 0;
  std::vector<double> g0, g1;
  std::unique_ptr<ceres::Grid2D<double, 1>> grid0, grid1;
  std::unique_ptr<ceres::BiCubicInterpolator<ceres::Grid2D<double, 1>>> i0, i1;
};

constexpr int kPatch = 9;  // 3x3 patch, offsets -1, 0, 1 in level pixels

// A point's 3x3 patch: the 3D point of each patch pixel at the centre's depth (level camera
// frame t), and I0 there.
struct PhotoPatch {
  std::array<double, 3 * kPatch> p;
  std::array<double, kPatch> i0;
};

PhotoPatch MakePatch(const PhotoLevel& L, double x, double y, double z) {
  PhotoPatch q;
  const double xl = (x + 0.5) * L.sx - 0.5, yl = (y + 0.5) * L.sy - 0.5;
  for (int k = 0; k < kPatch; ++k) {
    const double xs = xl + (k % 3 - 1), ys = yl + (k / 3 - 1);
    q.p[3 * k] = (xs - L.cx) / L.fx * z;
    q.p[3 * k + 1] = (ys - L.cy) / L.fy * z;
    q.p[3 * k + 2] = z;
    L.i0->Evaluate(ys, xs, &q.i0[k]);
  }
  return q;
}

// Residuals I1(pi(R p_k + t)) - (gain I0_k + bias) of one patch; pose = angle-axis, translation;
// photo = gain, bias.
struct PatchResidual {
  PatchResidual(const PhotoLevel* L, const PhotoPatch* q) : L_(L), q_(q) {}
  template <typename T>
  bool operator()(const T* pose, const T* photo, T* r) const {
    for (int k = 0; k < kPatch; ++k) {
      const T p[3] = {T(q_->p[3 * k]), T(q_->p[3 * k + 1]), T(q_->p[3 * k + 2])};
      T a[3];
      ceres::AngleAxisRotatePoint(pose, p, a);
      const T z = a[2] + pose[5];
      if (!(z > T(1e-3))) {
        r[k] = T(0);
        continue;
      }
      const T col = T(L_->fx) * (a[0] + pose[3]) / z + T(L_->cx);
      const T row = T(L_->fy) * (a[1] + pose[4]) / z + T(L_->cy);
      T v;
      L_->i1->Evaluate(row, col, &v);
      r[k] = v - (photo[0] * T(q_->i0[k]) + photo[1]);
    }
    return true;
  }
  const PhotoLevel* L_;
  const PhotoPatch* q_;
};

// Whether a patch's centre lands at least `margin` level pixels inside the image under `pose`.
bool PatchInside(const PhotoLevel& L, const PhotoPatch& q, const double* pose, double margin) {
  const double* c = &q.p[3 * 4];
  double a[3];
  ceres::AngleAxisRotatePoint(pose, c, a);
  const double z = a[2] + pose[5];
  if (!(z > 0.1)) return false;
  const double col = L.fx * (a[0] + pose[3]) / z + L.cx, row = L.fy * (a[1] + pose[4]) / z + L.cy;
  return col >= margin && row >= margin && col <= L.w - 1 - margin && row <= L.h - 1 - margin;
}

cv::Mat GreyUnit(const cv::Mat& im) {
  cv::Mat g;
  if (im.channels() == 3)
    cv::cvtColor(im, g, cv::COLOR_RGB2GRAY);
  else
    g = im;
  cv::Mat f;
  g.convertTo(f, CV_64FC1, 1.0 / 255.0);
  return f;
}

void FillLevel(const cv::Mat& g0, const cv::Mat& g1, const calib::CameraIntrinsics& cam, int W,
               int H, PhotoLevel* L) {
  L->w = g0.cols;
  L->h = g0.rows;
  L->sx = static_cast<double>(L->w) / W;
  L->sy = static_cast<double>(L->h) / H;
  L->fx = cam.fx * L->sx;
  L->fy = cam.fy * L->sy;
  L->cx = (cam.cx + 0.5) * L->sx - 0.5;
  L->cy = (cam.cy + 0.5) * L->sy - 0.5;
  L->g0.assign(g0.begin<double>(), g0.end<double>());
  L->g1.assign(g1.begin<double>(), g1.end<double>());
  L->grid0 = std::make_unique<ceres::Grid2D<double, 1>>(L->g0.data(), 0, L->h, 0, L->w);
  L->grid1 = std::make_unique<ceres::Grid2D<double, 1>>(L->g1.data(), 0, L->h, 0, L->w);
  L->i0 = std::make_unique<ceres::BiCubicInterpolator<ceres::Grid2D<double, 1>>>(*L->grid0);
  L->i1 = std::make_unique<ceres::BiCubicInterpolator<ceres::Grid2D<double, 1>>>(*L->grid1);
}

// Per point, its patch's mean |residual| at level L under pose and (gain, bias), or NaN where
// the patch centre leaves the image.
std::vector<double> PatchResiduals(const PhotoLevel& L, const std::vector<PhotoPatch>& patches,
                                   const double* pose, const double* photo) {
  std::vector<double> e(patches.size(), std::numeric_limits<double>::quiet_NaN());
  PatchResidual f(&L, nullptr);
  double r[kPatch];
  for (size_t i = 0; i < patches.size(); ++i) {
    if (!PatchInside(L, patches[i], pose, 1.0)) continue;
    f.q_ = &patches[i];
    f(pose, photo, r);
    double s = 0;
    for (double v : r) s += std::abs(v);
    e[i] = s / kPatch;
  }
  return e;
}

}  // namespace

Status PhotometricEgoMotionOptions::Validate() const {
  auto bad = [](const std::string& what) {
    return Status::Error("PhotometricEgoMotionOptions." + what);
  };
  if (levels < 1 || levels > 8)
    return bad("levels must be in [1, 8], got " + std::to_string(levels));
  if (max_points < 20) return bad("max_points must be >= 20, got " + std::to_string(max_points));
  if (max_iterations < 1)
    return bad("max_iterations must be >= 1, got " + std::to_string(max_iterations));
  if (!(loss_scale > 0)) return bad("loss_scale must be > 0, got " + std::to_string(loss_scale));
  if (!(inlier_grey > 0)) return bad("inlier_grey must be > 0, got " + std::to_string(inlier_grey));
  if (!(tight_loss_scale >= 0) || !std::isfinite(tight_loss_scale))
    return bad("tight_loss_scale must be >= 0 (0 = off), got " + std::to_string(tight_loss_scale));
  if (!(max_depth_m > 0)) return bad("max_depth_m must be > 0, got " + std::to_string(max_depth_m));
  if (threads < 1) return bad("threads must be >= 1, got " + std::to_string(threads));
  return Status::Ok();
}

Result<PhotometricEgoMotion> RefinePhotometricEgoMotion(const cv::Mat& image0,
                                                        const cv::Mat& image1,
                                                        const SparseDepth& lidar0,
                                                        const calib::CameraIntrinsics& cam,
                                                        const std::vector<EgoMotion>& starts,
                                                        const PhotometricEgoMotionOptions& o) {
  DLF_RETURN_IF_ERROR(o.Validate());
  DLF_RETURN_IF_ERROR(cam.Validate());
  const std::string fn = "RefinePhotometricEgoMotion: ";
  if (starts.empty()) return Status::Error(fn + "no start motion");
  if (image0.empty() || image0.size() != image1.size() || image0.type() != image1.type() ||
      (image0.type() != CV_8UC1 && image0.type() != CV_8UC3))
    return Status::Error(fn + "needs two CV_8UC1 or CV_8UC3 images of one size and type");
  const int W = image0.cols, H = image0.rows;
  // Usable points, evenly subsampled.
  std::vector<LidarPoint> pts;
  for (const LidarPoint& p : lidar0.points)
    if (p.x >= 1 && p.y >= 1 && p.x <= W - 2 && p.y <= H - 2 && p.d > 0 && std::isfinite(p.d) &&
        cam.DepthFromDisparity(p.d) < o.max_depth_m)
      pts.push_back(p);
  if (pts.size() < 20)
    return Status::Error(fn + "needs at least 20 LiDAR points inside the image, got " +
                         std::to_string(pts.size()));
  if (static_cast<int>(pts.size()) > o.max_points) {
    std::vector<LidarPoint> sub;
    const double step = static_cast<double>(pts.size()) / o.max_points;
    for (int k = 0; k < o.max_points; ++k) sub.push_back(pts[static_cast<size_t>(k * step)]);
    pts.swap(sub);
  }
  // Pyramid, finest first.
  std::vector<cv::Mat> p0, p1;
  cv::buildPyramid(GreyUnit(image0), p0, o.levels - 1);
  cv::buildPyramid(GreyUnit(image1), p1, o.levels - 1);
  std::vector<PhotoLevel> lv(o.levels);
  for (int l = 0; l < o.levels; ++l) FillLevel(p0[l], p1[l], cam, W, H, &lv[l]);

  // Each start is refined coarse to fine and at the finest level alone. The coarse levels
  // widen the basin, but where a large moving surface or blur dominates them their minimum
  // moves, and the finest level's few iterations do not bring a right start back
  // (docs/defaults.md, "Photometric ego-motion: the finest level alone as well"). With
  // tight_loss_scale, once more coarse to fine under that scale.
  struct Candidate {
    std::array<double, 6> pose;
    std::array<double, 2> photo{1.0, 0.0};
    int start = 0;
    int coarsest = 0;  // the coarsest level solved
    double loss = 0;
  };
  std::vector<Candidate> cand;
  for (size_t s = 0; s < starts.size(); ++s) {
    Candidate c;
    c.start = static_cast<int>(s);
    ceres::RotationMatrixToAngleAxis(starts[s].rotation.data(), c.pose.data());
    for (int k = 0; k < 3; ++k) c.pose[3 + k] = starts[s].translation(k);
    c.coarsest = o.levels - 1;
    c.loss = o.loss_scale;
    cand.push_back(c);
    if (o.levels > 1) {
      c.coarsest = 0;
      cand.push_back(c);
    }
    if (o.tight_loss_scale > 0) {
      c.loss = o.tight_loss_scale;
      c.coarsest = o.levels - 1;
      cand.push_back(c);
    }
  }
  ceres::Solver::Options so;
  so.max_num_iterations = o.max_iterations;
  so.linear_solver_type = ceres::DENSE_NORMAL_CHOLESKY;
  so.logging_type = ceres::SILENT;
  so.num_threads = o.threads;
  // Every point's patch at every level, made once for all candidates (the patch does not
  // depend on the pose; only which patches stay inside does).
  std::vector<std::vector<PhotoPatch>> level_patches(o.levels);
  for (int l = 0; l < o.levels; ++l) {
    level_patches[l].reserve(pts.size());
    for (const LidarPoint& p : pts)
      level_patches[l].push_back(MakePatch(lv[l], p.x, p.y, cam.DepthFromDisparity(p.d)));
  }
  for (Candidate& c : cand) {
    for (int l = c.coarsest; l >= 0; --l) {
      const PhotoLevel& L = lv[l];
      std::vector<const PhotoPatch*> patches;
      patches.reserve(pts.size());
      for (const PhotoPatch& q : level_patches[l])
        if (PatchInside(L, q, c.pose.data(), 2.0)) patches.push_back(&q);
      if (patches.size() < 20) break;  // the start sends the points out of the image
      ceres::CauchyLoss loss(c.loss);
      ceres::Problem::Options popts;
      popts.loss_function_ownership = ceres::DO_NOT_TAKE_OWNERSHIP;
      ceres::Problem problem(popts);
      for (const PhotoPatch* q : patches)
        problem.AddResidualBlock(
            new ceres::AutoDiffCostFunction<PatchResidual, kPatch, 6, 2>(new PatchResidual(&L, q)),
            &loss, c.pose.data(), c.photo.data());
      ceres::Solver::Summary sum;
      ceres::Solve(so, &problem, &sum);
    }
  }
  // Choose on the full-resolution residuals of the points that stay inside for every start.
  const std::vector<PhotoPatch>& full = level_patches[0];
  std::vector<std::vector<double>> res;
  for (const Candidate& c : cand)
    res.push_back(PatchResiduals(lv[0], full, c.pose.data(), c.photo.data()));
  const double cap = 2 * o.inlier_grey;
  int best = -1;
  double best_mean = std::numeric_limits<double>::infinity();
  for (size_t s = 0; s < cand.size(); ++s) {
    double sum = 0;
    int n = 0;
    for (size_t i = 0; i < full.size(); ++i) {
      bool all = true;
      for (const auto& r : res) all = all && std::isfinite(r[i]);
      if (!all) continue;
      if (o.tight_loss_scale > 0) {
        const double q = res[s][i] / o.tight_loss_scale;
        sum += std::log1p(q * q);
      } else {
        sum += std::min(res[s][i], cap);
      }
      ++n;
    }
    const double mean = n ? sum / n : std::numeric_limits<double>::infinity();
    if (mean < best_mean) best_mean = mean, best = static_cast<int>(s);
  }
  if (best < 0) return Status::Error(fn + "every start sends the LiDAR points out of the image");
  PhotometricEgoMotion out;
  out.start = cand[best].start;
  out.points = static_cast<int>(full.size());
  out.gain = cand[best].photo[0];
  out.bias = cand[best].photo[1];
  ceres::AngleAxisToRotationMatrix(cand[best].pose.data(), out.motion.rotation.data());
  out.motion.translation =
      Eigen::Vector3d(cand[best].pose[3], cand[best].pose[4], cand[best].pose[5]);
  double sum = 0;
  int n = 0;
  for (double e : res[best]) {
    if (!std::isfinite(e)) continue;
    sum += std::min(e, cap);
    ++n;
    out.motion.inliers += e < o.inlier_grey;
  }
  out.residual = n ? sum / n : 0.0;
  return out;
}

Status EgoMotionOptions::Validate() const {
  if (!(loss_scale_m > 0))
    return Status::Error("EgoMotionOptions.loss_scale_m must be > 0, got " +
                         std::to_string(loss_scale_m));
  if (!(inlier_threshold_m > 0))
    return Status::Error("EgoMotionOptions.inlier_threshold_m must be > 0, got " +
                         std::to_string(inlier_threshold_m));
  if (max_iterations < 1)
    return Status::Error("EgoMotionOptions.max_iterations must be >= 1, got " +
                         std::to_string(max_iterations));
  if (!(max_depth_m > 0))
    return Status::Error("EgoMotionOptions.max_depth_m must be > 0, got " +
                         std::to_string(max_depth_m));
  if (ransac_iterations < 1)
    return Status::Error("EgoMotionOptions.ransac_iterations must be >= 1, got " +
                         std::to_string(ransac_iterations));
  if (!(inlier_flow_px > 0))
    return Status::Error("EgoMotionOptions.inlier_flow_px must be > 0, got " +
                         std::to_string(inlier_flow_px));

  return Status::Ok();
}

Result<EgoMotion> EstimateEgoMotion(const std::vector<Eigen::Vector3d>& points_t,
                                    const std::vector<Eigen::Vector3d>& points_t1,
                                    const EgoMotionOptions& options) {
  DLF_RETURN_IF_ERROR(options.Validate());
  if (points_t.size() != points_t1.size())
    return Status::Error("EstimateEgoMotion: " + std::to_string(points_t.size()) +
                         " points at t but " + std::to_string(points_t1.size()) + " at t+1");
  std::vector<int> use;
  for (size_t i = 0; i < points_t.size(); ++i) {
    const auto& a = points_t[i];
    const auto& b = points_t1[i];
    if (a.allFinite() && b.allFinite() && a.z() > 0 && b.z() > 0 && a.z() < options.max_depth_m &&
        b.z() < options.max_depth_m)
      use.push_back(static_cast<int>(i));
  }
  if (use.size() < 3)
    return Status::Error("EstimateEgoMotion: need at least 3 valid correspondences, got " +
                         std::to_string(use.size()));

  // Least-squares start (Umeyama, no scale).
  Eigen::Matrix3Xd A(3, use.size()), B(3, use.size());
  for (size_t k = 0; k < use.size(); ++k) {
    A.col(k) = points_t[use[k]];
    B.col(k) = points_t1[use[k]];
  }
  const Eigen::Matrix4d T0 = Eigen::umeyama(A, B, false);
  Eigen::Matrix3d R0 = T0.topLeftCorner<3, 3>();
  double aa[3], t[3] = {T0(0, 3), T0(1, 3), T0(2, 3)};
  ceres::RotationMatrixToAngleAxis(R0.data(), aa);  // Eigen is column-major

  // The Cauchy loss lives on the stack: the problem must not delete it.
  ceres::CauchyLoss loss(options.loss_scale_m);
  ceres::Problem::Options popts;
  popts.loss_function_ownership = ceres::DO_NOT_TAKE_OWNERSHIP;
  ceres::Problem rp(popts);
  for (size_t k = 0; k < use.size(); ++k) {
    auto* cost = new ceres::AutoDiffCostFunction<AlignmentResidual, 3, 3, 3>(
        new AlignmentResidual(A.col(k), B.col(k)));
    rp.AddResidualBlock(cost, &loss, aa, t);
  }
  ceres::Solver::Options so;
  so.max_num_iterations = options.max_iterations;
  so.linear_solver_type = ceres::DENSE_QR;
  so.logging_type = ceres::SILENT;
  ceres::Solver::Summary summary;
  ceres::Solve(so, &rp, &summary);

  EgoMotion m;
  ceres::AngleAxisToRotationMatrix(aa, m.rotation.data());
  m.translation = Eigen::Vector3d(t[0], t[1], t[2]);
  // The Cauchy loss still pulls a little towards the outliers: refit by least squares on the
  // inliers of the robust solution (when there are enough of them).
  std::vector<int> in;
  for (size_t k = 0; k < use.size(); ++k)
    if ((m.rotation * A.col(k) + m.translation - B.col(k)).norm() < options.inlier_threshold_m)
      in.push_back(static_cast<int>(k));
  if (in.size() >= 3) {
    Eigen::Matrix3Xd Ai(3, in.size()), Bi(3, in.size());
    for (size_t k = 0; k < in.size(); ++k) {
      Ai.col(k) = A.col(in[k]);
      Bi.col(k) = B.col(in[k]);
    }
    const Eigen::Matrix4d T1 = Eigen::umeyama(Ai, Bi, false);
    m.rotation = T1.topLeftCorner<3, 3>();
    m.translation = T1.topRightCorner<3, 1>();
  }
  double ss = 0;
  for (size_t k = 0; k < use.size(); ++k) {
    const double e = (m.rotation * A.col(k) + m.translation - B.col(k)).norm();
    if (e < options.inlier_threshold_m) {
      ++m.inliers;
      ss += e * e;
    }
  }
  m.inlier_rms_m = m.inliers ? std::sqrt(ss / m.inliers) : 0.0;
  return m;
}
Result<EgoMotion> EstimateEgoMotionFromSceneFlow(const SparseDepth& lidar0, const SceneFlow& est,
                                                 const calib::CameraIntrinsics& cam,
                                                 const EgoMotionOptions& o) {
  DLF_RETURN_IF_ERROR(o.Validate());
  DLF_RETURN_IF_ERROR(cam.Validate());
  // 3D points of frame t from the LiDAR disparity; their images at t+1 from the flow.
  std::vector<cv::Point3d> object;
  std::vector<cv::Point2d> image;
  for (const auto& pt : lidar0.points) {
    const int c = static_cast<int>(std::lround(pt.x)), r = static_cast<int>(std::lround(pt.y));
    if (r < 0 || c < 0 || r >= est.height() || c >= est.width() || !(pt.d > 0) ||
        !std::isfinite(pt.d))
      continue;
    const float u = est.u.at<float>(r, c), v = est.v.at<float>(r, c);
    if (!std::isfinite(u) || !std::isfinite(v)) continue;
    // No depth limit here: far points have accurate reprojections (their LiDAR disparity is
    // exact, their flow small) and pin the rotation down.
    const Eigen::Vector3d a = cam.BackProject(pt.x, pt.y, pt.d);
    object.emplace_back(a.x(), a.y(), a.z());
    image.emplace_back(pt.x + u, pt.y + v);
  }
  if (object.size() < 6)
    return Status::Error(
        "EstimateEgoMotionFromSceneFlow: need at least 6 usable LiDAR points, got " +
        std::to_string(object.size()));
  const cv::Matx33d K(cam.fx, 0, cam.cx, 0, cam.fy, cam.cy, 0, 0, 1);
  cv::Mat rvec, tvec;
  std::vector<int> inliers;
  const bool ok =
      cv::solvePnPRansac(object, image, K, cv::noArray(), rvec, tvec, false, o.ransac_iterations,
                         static_cast<float>(o.inlier_flow_px), 0.999, inliers, cv::SOLVEPNP_AP3P);
  if (!ok || inliers.size() < 6)
    return Status::Error(
        "EstimateEgoMotionFromSceneFlow: no rigid motion agrees with 6 or more points (" +
        std::to_string(inliers.size()) + " inliers)");
  // Least-squares polish (Levenberg-Marquardt on the reprojection error) over the inliers.
  std::vector<cv::Point3d> oi;
  std::vector<cv::Point2d> ii;
  for (int k : inliers) {
    oi.push_back(object[k]);
    ii.push_back(image[k]);
  }
  cv::solvePnPRefineLM(oi, ii, K, cv::noArray(), rvec, tvec);
  cv::Matx33d R;
  cv::Rodrigues(rvec, R);
  EgoMotion m;
  for (int i = 0; i < 3; ++i) {
    for (int j = 0; j < 3; ++j) m.rotation(i, j) = R(i, j);
    m.translation(i) = tvec.at<double>(i);
  }
  // Inliers of the polished motion, and their 3D rms against the flow's t+1 rays at the
  // predicted depth (the reprojection error in metres).
  double ss = 0;
  for (size_t k = 0; k < object.size(); ++k) {
    const Eigen::Vector3d q =
        m.rotation * Eigen::Vector3d(object[k].x, object[k].y, object[k].z) + m.translation;
    if (!(q.z() > 1e-6)) continue;
    const Eigen::Vector2d p = cam.Project(q);
    const double e = std::hypot(p.x() - image[k].x, p.y() - image[k].y);
    if (e < o.inlier_flow_px) {
      ++m.inliers;
      ss += (e * q.z() / cam.fx) * (e * q.z() / cam.fx);
    }
  }
  m.inlier_rms_m = m.inliers ? std::sqrt(ss / m.inliers) : 0.0;
  return m;
}

void CorrespondencesFromSceneFlow(const SparseDepth& lidar0, const SceneFlow& est,
                                  const calib::CameraIntrinsics& cam,
                                  std::vector<Eigen::Vector3d>* pt,
                                  std::vector<Eigen::Vector3d>* pt1) {
  pt->clear();
  pt1->clear();
  for (const auto& p : lidar0.points) {
    const int c = static_cast<int>(std::lround(p.x)), r = static_cast<int>(std::lround(p.y));
    if (r < 0 || c < 0 || r >= est.height() || c >= est.width() || !(p.d > 0)) continue;
    const float u = est.u.at<float>(r, c), v = est.v.at<float>(r, c), d1 = est.d1.at<float>(r, c);
    if (!std::isfinite(u) || !std::isfinite(v) || !(d1 > 0)) continue;
    pt->push_back(cam.BackProject(p.x, p.y, p.d));
    pt1->push_back(cam.BackProject(p.x + u, p.y + v, d1));
  }
}

SceneFlow RigidSceneFlow(const cv::Mat& d0, const EgoMotion& m,
                         const calib::CameraIntrinsics& cam) {
  SceneFlow s = SceneFlow::Create(d0.rows, d0.cols);
  internal::ParallelRows(d0.rows, [&](int r) {
    for (int c = 0; c < d0.cols; ++c) {
      const float d = d0.at<float>(r, c);
      if (!(d > 0) || !std::isfinite(d)) continue;
      const Eigen::Vector3d P1 = m.rotation * cam.BackProject(c, r, d) + m.translation;
      if (!(P1.z() > 1e-6)) continue;
      const Eigen::Vector2d q = cam.Project(P1);
      s.u.at<float>(r, c) = static_cast<float>(q.x() - c);
      s.v.at<float>(r, c) = static_cast<float>(q.y() - r);
      s.d0.at<float>(r, c) = d;
      s.d1.at<float>(r, c) = static_cast<float>(cam.DisparityFromDepth(P1.z()));
    }
  });
  return s;
}

}  // namespace dlf::refinement
