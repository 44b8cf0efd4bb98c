#include <dlf/refinement/ego_motion.h>

#include <ceres/autodiff_cost_function.h>
#include <ceres/loss_function.h>
#include <ceres/problem.h>
#include <ceres/rotation.h>
#include <ceres/solver.h>

#include <Eigen/Geometry>

#include <opencv2/calib3d.hpp>

#include <cmath>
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

}  // namespace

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
  for (int r = 0; r < d0.rows; ++r)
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
  return s;
}

}  // namespace dlf::refinement
