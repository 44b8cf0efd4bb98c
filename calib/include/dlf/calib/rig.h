// A rig file: the calibration of your own camera + LiDAR rig, as JSON.
//
//   {
//     "camera": {
//       "width": 1242, "height": 375,           image size in pixels (integers > 0)
//       "fx": 721.5377, "fy": 721.5377,         focal lengths, pixels (> 0)
//       "cx": 609.5593, "cy": 172.854,          principal point, pixels (column, row of the
//                                               optical axis; integer values at pixel centres)
//       "distortion": [k1, k2, p1, p2, k3]      optional: OpenCV's radial-tangential model,
//     },                                        4, 5 or 8 coefficients; absent or all 0 = none
//     "camera_from_lidar": [[r00, r01, r02, tx],   4x4 (last row 0 0 0 1) or 3x4 rows: maps a
//                           [r10, r11, r12, ty],   point in the LiDAR frame (metres) into the
//                           [r20, r21, r22, tz]],  camera frame (x right, y down, z forward)
//     "baseline_m": 0.5327                       optional: the virtual stereo baseline B, m
//   }
//
// The virtual baseline. The network estimates disparity d = fx * B / Z, not depth; a
// monocular rig has no real baseline, so B is a convention that converts depth to
// disparity. Choose B so that fx * B matches what the network was trained for: KITTI's
// 721.5377 px * 0.5327 m = 384.4 px m (models/MODEL_CARD.md). When "baseline_m" is absent it
// is set to that: B = 384.4 / fx. A different B scales every disparity the network sees.
//
// Errors name the file and the field ("rig.json: camera.fx: expected a number, got a
// string"): unreadable file, invalid JSON, a missing required field, a non-numeric or
// non-finite value, sizes or focal lengths <= 0, a distortion list of another length, a
// camera_from_lidar that is not 3x4 or 4x4 or whose rotation is not a rotation (R^T R = I
// within 1e-4, det R = +1 within 1e-4), unknown top-level keys (a misspelt key would silently be
// ignored).
#pragma once

#include <dlf/calib/camera.h>
#include <dlf/calib/kitti_calib.h>
#include <dlf/core/status.h>

#include <Eigen/Core>

#include <string>
#include <vector>

namespace dlf::calib {

/// fx * B of KITTI's rectified colour camera (px m): the default model's training geometry.
inline constexpr double kKittiFocalBaseline = 721.5377 * 0.5327;

/// A pinhole camera (no distortion, any image size) and the LiDAR's pose in it: what the
/// projection of scans and the mapping API need (pipeline::RigCalibration is this type).
struct CameraLidarRig {
  CameraIntrinsics camera;  ///< fx, fy, cx, cy (pixels) and the virtual baseline (m)
  Eigen::Matrix4d camera_from_lidar = Eigen::Matrix4d::Identity();  ///< LiDAR -> camera, metres

  /// Errors (naming the field): invalid intrinsics, a non-finite transform, a last row other
  /// than 0 0 0 1, a 3x3 block that is not a rotation (R^T R = I and det R = +1 within 1e-4).
  Status Validate() const;
};

/// A rig file's contents: the pinhole rig, the image size it is for and the lens distortion.
struct Rig : CameraLidarRig {
  int width = 0, height = 0;  ///< image size the calibration is for, pixels
  /// OpenCV distortion coefficients (k1, k2, p1, p2[, k3[, k4, k5, k6]]); empty = none.
  std::vector<double> distortion;

  /// True when some distortion coefficient is non-zero.
  bool HasDistortion() const;
  /// The same checks as the reader, on the values (messages name the field).
  Status Validate() const;
};

/// Reads and validates a rig file (see above).
Result<Rig> ReadRigFile(const std::string& path);

/// Writes `rig` atomically as a rig file that ReadRigFile reads back to the same values
/// (numbers printed with 17 significant digits). Errors: an invalid rig, I/O failure.
Status WriteRigFile(const std::string& path, const Rig& rig);

/// The rig of one rectified colour camera of a KITTI calibration, for a rig file:
///  - camera 2 (left, image_2): P_rect_02's intrinsics and camera_from_velodyne, exactly
///    KittiCalibration's (K * (camera_from_lidar * p) = P_rect_02 * R_rect_00 * [R|T] * p);
///  - camera 3 (right, image_3): KittiCalibration's camera3 and camera3_from_velodyne (the
///    same identity for P_rect_03).
/// The virtual baseline is the 02-03 baseline (KITTI: 0.532 m, fx * B = 384 px m as the
/// default model was trained for). No distortion (the rectified images have none). `width` x
/// `height` is the image size; 0 takes S_rect_02 (an error when the file has none).
/// Errors: another camera, no image size.
Result<Rig> RigFromKitti(const KittiCalibration& kitti, int camera = 2, int width = 0,
                         int height = 0);

}  // namespace dlf::calib
