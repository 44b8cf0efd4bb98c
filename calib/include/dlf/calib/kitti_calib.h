// KITTI calibration files.
//
// calib_cam_to_cam.txt (raw / scene-flow style): lines "KEY: v1 v2 ...", with P_rect_02 and
// P_rect_03 (3x4, row-major), R_rect_00 (3x3, row-major), optional S_rect_02 (image size:
// width height, positive integers); other keys (calib_time, S_xx, K_xx, D_xx, ...) are ignored. calib_velo_to_cam.txt: "R: 9 values" (row-major), "T: 3 values"
// (metres), mapping velodyne points into the unrectified camera-0 frame.
// Odometry / object style (one file): "P2: 12 values", "P3: ...", optional "R0_rect: 9"
// (identity when absent, as in the odometry files), "Tr_velo_to_cam: 12" or "Tr: 12"
// (3x4 [R|T], row-major).
//
// Derived:
//  - fx, fy, cx, cy from the left 3x3 block K of P_rect_02;
//  - B = (P_rect_02(0,3) - P_rect_03(0,3)) / fx (KITTI: 0.5327 m);
//  - rectified_from_velodyne = R_rect_00 * [R|T] (rectified camera-0 frame);
//  - camera_from_velodyne = [I | t2] * rectified_from_velodyne with t2 = K^-1 * P_rect_02(:,3),
//    so that K * (camera_from_velodyne * p) equals P_rect_02 * R_rect_00 * [R|T] * p exactly
//    (for KITTI t2 is about (0.0598, -0.0004, 0.0027) m: image_2 is 6 cm left of camera 0).
//
// Errors (a Status whose message starts with the file path): missing/unreadable file, missing
// key, wrong number of values, a value that is not a finite number, a key given twice,
// a non-positive focal length or baseline, a rotation block that is not a rotation.
#pragma once

#include <dlf/calib/camera.h>
#include <dlf/core/status.h>

#include <Eigen/Core>

#include <string>

namespace dlf::calib {

struct KittiCalibration {
  CameraIntrinsics camera;  ///< of the left colour camera (image_2), rectified
  Eigen::Matrix4d rectified_from_velodyne = Eigen::Matrix4d::Identity();  ///< rectified cam-0 frame
  Eigen::Matrix4d camera_from_velodyne = Eigen::Matrix4d::Identity();     ///< image_2 camera frame
  /// The right colour camera (image_3): P_rect_03's intrinsics (the same baseline) and
  /// [I | K3^-1 P_rect_03(:,3)] * rectified_from_velodyne, derived as camera 2's.
  CameraIntrinsics camera3;
  Eigen::Matrix4d camera3_from_velodyne = Eigen::Matrix4d::Identity();
  /// The raw matrices as read (P_rect_02 / P2, P_rect_03 / P3, R_rect_00 / R0_rect).
  Eigen::Matrix<double, 3, 4> p_rect_02 = Eigen::Matrix<double, 3, 4>::Zero();
  Eigen::Matrix<double, 3, 4> p_rect_03 = Eigen::Matrix<double, 3, 4>::Zero();
  Eigen::Matrix3d r_rect_00 = Eigen::Matrix3d::Identity();
  /// Size of the rectified image_2 (S_rect_02: width height) when the file has it, else 0.
  int image_width = 0, image_height = 0;
};

/// Parses calib_cam_to_cam + calib_velo_to_cam (scene-flow layout).
Result<KittiCalibration> ReadKittiCalibration(const std::string& cam_to_cam_path,
                                              const std::string& velo_to_cam_path);
/// Parses a single odometry/object-style file (P2, P3, R0_rect, Tr_velo_to_cam or Tr).
Result<KittiCalibration> ReadKittiCalibrationSingleFile(const std::string& path);

/// Parses the camera of a KITTI 2012 stereo/flow calibration file (one line each "P0: 12
/// values" ... "P3: ..."): intrinsics from `left_key`'s 3x3 block, baseline B =
/// (P_left(0,3) - P_right(0,3)) / fx (KITTI 2012 grey pair P0, P1: about 0.537 m). Errors as
/// ReadKittiCalibrationSingleFile's (missing key, not a rectified projection, baseline <= 0).
Result<CameraIntrinsics> ReadKittiStereoCamera(const std::string& path,
                                               const std::string& left_key = "P0",
                                               const std::string& right_key = "P1");

/// Writes both scene-flow-layout files atomically for a rectified rig whose camera 2 has
/// `camera` intrinsics, camera 3 is `camera.baseline` to its right, R_rect_00 = identity,
/// and velodyne -> camera-2 transform `camera_from_velodyne` (rotation block must be a rotation).
/// The files carry every key of a real raw-KITTI file (calib_time, corner_dist, S/K/D/R/T/
/// S_rect/R_rect/P_rect for cameras 00..03; R, T, delta_f, delta_c), with cameras 00 = 02 and
/// 01 = 03. Numbers are printed with %.16e, so reading them back gives the same doubles
/// (baseline within 1e-15 relative, since it is recovered as (fx * B) / fx).
/// `width` x `height` is the image size written as S_xx and S_rect_xx (> 0).
Status WriteKittiCalibration(const std::string& cam_to_cam_path,
                             const std::string& velo_to_cam_path, const CameraIntrinsics& camera,
                             const Eigen::Matrix4d& camera_from_velodyne, int width, int height);

}  // namespace dlf::calib
