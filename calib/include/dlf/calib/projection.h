// Projection of LiDAR points into a camera image -> sparse disparity (dlf::SparseDepth).
//
// Conventions (see camera.h): camera frame x right, y down, z forward, metres; pixel (x, y) =
// (column, row) with integer values at pixel centres. A projected point belongs to pixel
// (round(x), round(y)) (std::lround, the rounding SparseDepth::ToRaster uses); the point is
// kept when that pixel lies inside the image, i.e. 0 <= round(x) < width, 0 <= round(y) < height.
//
// Output points (LidarPoint):
//  - x, y: the sub-pixel projected coordinates (default), or the pixel centre round(x), round(y)
//    when ProjectionOptions::snap_to_pixel_centres is set;
//  - d = fx * B / Z (pixels);
//  - X, Y, Z: the 3D point in the camera frame (metres).
// Z-buffer: when several points fall into one pixel, the one with the smallest Z is kept.
// Points are returned sorted by pixel (row-major), so the output is deterministic.
#pragma once

#include <dlf/calib/camera.h>
#include <dlf/calib/kitti_calib.h>
#include <dlf/core/status.h>
#include <dlf/core/types.h>
#include <dlf/core/velodyne.h>

#include <Eigen/Core>

#include <cstddef>
#include <limits>
#include <vector>

namespace dlf::calib {

struct ProjectionOptions {
  /// Points with camera depth Z <= min_depth (metres) are dropped ("behind the camera").
  /// Default 0.1 m; must be finite and > 0.
  double min_depth = 0.1;
  /// Points with Z > max_depth (metres) are dropped. Default +infinity (no limit); > min_depth.
  double max_depth = std::numeric_limits<double>::infinity();
  /// When true, x and y of each output point are the pixel centre (integers) instead of the
  /// sub-pixel projection. Default false.
  bool snap_to_pixel_centres = false;

  Status Validate() const;
};

/// What happened to the input points (counts add up to `input`).
struct ProjectionSummary {
  size_t input = 0;       ///< points given
  size_t non_finite = 0;  ///< dropped: NaN / Inf coordinates
  size_t behind = 0;      ///< dropped: Z <= min_depth
  size_t too_far = 0;     ///< dropped: Z > max_depth
  size_t outside = 0;     ///< dropped: projection outside the image
  size_t occluded = 0;    ///< dropped by the z-buffer (a nearer point hit the same pixel)
  size_t kept = 0;        ///< in the output
};

/// Projects points given in the camera frame (metres). Errors: invalid options or intrinsics,
/// width or height <= 0.
Result<SparseDepth> ProjectCameraPoints(const std::vector<Eigen::Vector3d>& points_in_camera,
                                        const CameraIntrinsics& camera, int width, int height,
                                        const ProjectionOptions& options = {},
                                        ProjectionSummary* summary = nullptr);

/// Projects a velodyne scan (points in the LiDAR frame) with an explicit transform
/// camera_from_velodyne (4x4, to the frame of the camera described by `camera`).
Result<SparseDepth> ProjectScan(const std::vector<VelodynePoint>& scan,
                                const CameraIntrinsics& camera,
                                const Eigen::Matrix4d& camera_from_velodyne, int width, int height,
                                const ProjectionOptions& options = {},
                                ProjectionSummary* summary = nullptr);

/// Projects a velodyne scan into image_2 of a KITTI calibration (calib.camera,
/// calib.camera_from_velodyne).
Result<SparseDepth> ProjectScan(const std::vector<VelodynePoint>& scan,
                                const KittiCalibration& calib, int width, int height,
                                const ProjectionOptions& options = {},
                                ProjectionSummary* summary = nullptr);

/// Fills X, Y, Z of every point from its (x, y, d) by back-projection (camera.BackProject).
/// Points with d <= 0 or non-finite get NaN.
void FillCameraPoints(const CameraIntrinsics& camera, SparseDepth* depth);

}  // namespace dlf::calib
