// Pinhole camera of a rectified (virtual) stereo rig and disparity <-> depth.
//
// Frames: camera x right, y down, z forward, metres. Pixel (x, y) = column, row, integer
// values at pixel centres: x = fx * X / Z + cx, y = fy * Y / Z + cy.
// Disparity d (pixels) <-> depth Z (metres): Z = fx * B / d, with B the (virtual) baseline.
#pragma once

#include <Eigen/Core>

namespace dlf::calib {

struct CameraIntrinsics {
  double fx = 721.5377, fy = 721.5377;  ///< focal lengths in pixels (KITTI-like defaults)
  double cx = 609.5593, cy = 172.854;   ///< principal point in pixels
  double baseline = 0.5372;             ///< virtual stereo baseline B in metres (> 0)

  double DepthFromDisparity(double d) const { return fx * baseline / d; }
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
};

}  // namespace dlf::calib
