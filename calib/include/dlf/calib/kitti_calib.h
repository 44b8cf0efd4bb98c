// KITTI calibration files.
//
// calib_cam_to_cam.txt (raw / scene-flow style): lines "KEY: v1 v2 ...", with P_rect_02 and
// P_rect_03 (3x4), R_rect_00 (3x3). calib_velo_to_cam.txt: "R: 9 values", "T: 3 values".
// Odometry / object style: "P2: 12 values", "P3: ...", "R0_rect: 9", "Tr_velo_to_cam: 12" (or "Tr:").
// Derived: fx, fy, cx, cy from P_rect_02; B = (P_rect_02(0,3) - P_rect_03(0,3)) / fx;
// camera_from_velodyne = [P2 translation correction] * R_rect_00 * [R|T].
#pragma once

#include <dlf/calib/camera.h>
#include <dlf/core/status.h>

#include <Eigen/Core>

#include <string>

namespace dlf::calib {

struct KittiCalibration {
  CameraIntrinsics camera;                 ///< of the left colour camera (image_2), rectified
  Eigen::Matrix4d rectified_from_velodyne = Eigen::Matrix4d::Identity();  ///< rectified cam-0 frame
  Eigen::Matrix4d camera_from_velodyne = Eigen::Matrix4d::Identity();     ///< image_2 camera frame
};

/// Parses calib_cam_to_cam + calib_velo_to_cam (scene-flow layout).
Result<KittiCalibration> ReadKittiCalibration(const std::string& cam_to_cam_path,
                                              const std::string& velo_to_cam_path);
/// Parses a single odometry/object-style file (P2, P3, R0_rect, Tr_velo_to_cam or Tr).
Result<KittiCalibration> ReadKittiCalibrationSingleFile(const std::string& path);

/// Writes both scene-flow-layout files atomically for a rectified rig whose camera 2 has
/// `camera` intrinsics, camera 3 is `camera.baseline` to its right, R_rect_00 = identity,
/// and velodyne -> camera-2 transform `camera_from_velodyne`.
Status WriteKittiCalibration(const std::string& cam_to_cam_path, const std::string& velo_to_cam_path,
                             const CameraIntrinsics& camera, const Eigen::Matrix4d& camera_from_velodyne);

}  // namespace dlf::calib
