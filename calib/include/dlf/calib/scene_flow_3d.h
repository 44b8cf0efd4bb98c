// Scene flow (u, v, d0, d1 on frame t's grid) <-> 3D points and their motion.
//
// For pixel (x, y) of frame t (integer coordinates = pixel centres, camera.h):
//   P0 = BackProject(x,     y,     d0)   the point seen at (x, y) at time t,
//   P1 = BackProject(x + u, y + v, d1)   the same point at time t+1,
//   motion M = P1 - P0,
// all in the camera frame (x right, y down, z forward, metres). The camera is assumed static
// between t and t+1 (both points are expressed in the same camera frame).
// The inverse takes P0 (which must lie on the ray of its pixel, as any point seen at that
// pixel does) and M, and gives u = Project(P1).x - x, v = Project(P1).y - y,
// d0 = fx B / Z0, d1 = fx B / Z1 with P1 = P0 + M.
#pragma once

#include <dlf/calib/camera.h>
#include <dlf/core/status.h>
#include <dlf/core/types.h>

#include <Eigen/Core>

#include <opencv2/core.hpp>

namespace dlf::calib {

/// Per-pixel 3D scene flow. Each plane is CV_32FC3 (X, Y, Z in metres), height x width of the
/// scene flow; NaN in all three channels where unknown.
struct SceneFlow3D {
  cv::Mat points_t;   ///< P0: valid where d0 is finite and > 0
  cv::Mat points_t1;  ///< P1: valid where u, v are finite and d1 is finite and > 0
  cv::Mat motion;     ///< P1 - P0: valid where both are
};

/// One pixel: back-projects (x, y, d0) and (x + u, y + v, d1). Requires d0, d1 > 0.
inline void BackProjectSceneFlow(const CameraIntrinsics& camera, double x, double y, double u,
                                 double v, double d0, double d1, Eigen::Vector3d* p0,
                                 Eigen::Vector3d* p1) {
  *p0 = camera.BackProject(x, y, d0);
  *p1 = camera.BackProject(x + u, y + v, d1);
}

/// One pixel, the inverse: (u, v, d0, d1) of pixel (x, y) from P0 and motion. Requires
/// Z0 > 0 and Z0 + Mz > 0.
inline Eigen::Vector4d SceneFlowFromMotion(const CameraIntrinsics& camera, double x, double y,
                                           const Eigen::Vector3d& p0,
                                           const Eigen::Vector3d& motion) {
  const Eigen::Vector3d p1 = p0 + motion;
  const Eigen::Vector2d q1 = camera.Project(p1);
  return {q1.x() - x, q1.y() - y, camera.DisparityFromDepth(p0.z()),
          camera.DisparityFromDepth(p1.z())};
}

/// Converts a whole scene flow. Errors: empty flow, planes not CV_32FC1 or of different sizes,
/// invalid intrinsics.
Result<SceneFlow3D> SceneFlowTo3D(const SceneFlow& flow, const CameraIntrinsics& camera);

/// The inverse: points_t and motion (CV_32FC3, same size) -> SceneFlow. A pixel gets u, v, d0,
/// d1 where P0 and M are finite, Z0 > 0 and Z0 + Mz > 0; d0 alone where only P0 is valid; NaN
/// elsewhere. Errors: empty input, wrong types, different sizes, invalid intrinsics.
Result<SceneFlow> SceneFlowFrom3D(const cv::Mat& points_t, const cv::Mat& motion,
                                  const CameraIntrinsics& camera);

}  // namespace dlf::calib
