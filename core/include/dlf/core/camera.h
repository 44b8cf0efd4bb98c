// Pinhole camera of a rectified (virtual) stereo rig and disparity <-> depth: the one camera
// type of every module (calib/camera.h names it dlf::calib::CameraIntrinsics too).
//
// Frames: camera x right, y down, z forward, metres. Pixel (x, y) = column, row, integer
// values at pixel centres: x = fx * X / Z + cx, y = fy * Y / Z + cy.
// Disparity d (pixels) <-> depth Z (metres): Z = fx * B / d, with B the (virtual) baseline.
// For a monocular rig B is a convention shared by every module (KITTI: the stereo baseline
// between image_2 and image_3, 0.5327 m); the network and the ground truth use the same B.
#pragma once

#include <dlf/core/status.h>

#include <Eigen/Core>

#include <cmath>
#include <string>

namespace dlf {

struct CameraIntrinsics {
  double fx = 721.5377, fy = 721.5377;  ///< focal lengths in pixels (KITTI-like defaults)
  double cx = 609.5593, cy = 172.854;   ///< principal point in pixels
  double baseline = 0.5327;             ///< virtual stereo baseline B in metres (> 0)

  /// Depth Z (metres) of disparity d (pixels, > 0).
  double DepthFromDisparity(double d) const { return fx * baseline / d; }
  /// Disparity d (pixels) of depth z (metres, > 0). The relation is its own inverse.
  double DisparityFromDepth(double z) const { return fx * baseline / z; }

  /// Back-projects pixel (x, y) with disparity d (> 0) to a camera-frame point.
  Eigen::Vector3d BackProject(double x, double y, double d) const {
    const double z = DepthFromDisparity(d);
    return {(x - cx) * z / fx, (y - cy) * z / fy, z};
  }
  /// Projects a camera-frame point (Z > 0) to pixel coordinates.
  Eigen::Vector2d Project(const Eigen::Vector3d& p) const {
    return {fx * p.x() / p.z() + cx, fy * p.y() / p.z() + cy};
  }

  /// The 3x3 camera matrix K = [fx 0 cx; 0 fy cy; 0 0 1].
  Eigen::Matrix3d K() const {
    Eigen::Matrix3d k;
    k << fx, 0, cx, 0, fy, cy, 0, 0, 1;
    return k;
  }

  /// Ok when fx, fy, baseline are finite and > 0 and cx, cy are finite.
  Status Validate() const {
    auto pos = [](double v) { return std::isfinite(v) && v > 0; };
    if (!pos(fx) || !pos(fy))
      return Status::Error("camera intrinsics: focal lengths must be finite and > 0 (fx = " +
                           std::to_string(fx) + ", fy = " + std::to_string(fy) + ")");
    if (!std::isfinite(cx) || !std::isfinite(cy))
      return Status::Error("camera intrinsics: principal point must be finite");
    if (!pos(baseline))
      return Status::Error("camera intrinsics: baseline must be finite and > 0 (got " +
                           std::to_string(baseline) + ")");
    return Status::Ok();
  }
};

}  // namespace dlf
