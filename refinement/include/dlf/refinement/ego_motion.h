// Robust rigid camera motion between t and t+1 from 3D point correspondences.
#pragma once

#include <dlf/calib/camera.h>
#include <dlf/core/status.h>
#include <dlf/core/types.h>

#include <Eigen/Core>
#include <Eigen/Geometry>

#include <vector>

namespace dlf::refinement {

struct EgoMotionOptions {
  double loss_scale_m = 0.1;        ///< Cauchy scale of the 3D alignment residual, metres
  double inlier_threshold_m = 0.3;  ///< a correspondence is an inlier below this 3D error, metres
  int max_iterations = 50;          ///< Ceres iterations
  double max_depth_m =
      60.0;  ///< EstimateEgoMotion: points farther than this are ignored (depth noise grows as Z^2)
  // --- EstimateEgoMotionFromSceneFlow (image space) ---
  int ransac_iterations = 2000;  ///< most RANSAC samples (fewer when the inlier ratio allows)
  double inlier_flow_px =
      1.5;  ///< inlier: |predicted - estimated t+1 position| below this (pixels)
  Status Validate() const;
};

/// camera_t1_from_camera_t: a point P in frame t's camera coordinates is at R * P + t at t+1
/// when it is static.
struct EgoMotion {
  Eigen::Matrix3d rotation = Eigen::Matrix3d::Identity();
  Eigen::Vector3d translation = Eigen::Vector3d::Zero();
  int inliers = 0;
  double inlier_rms_m = 0;
};

/// Fits the rigid motion that maps points_t[i] to points_t1[i] (both camera-frame metres)
/// with a Cauchy loss, started from a least-squares (Umeyama) fit, then refitted by least
/// squares on the inliers of the robust fit. Needs at least 3 pairs.
Result<EgoMotion> EstimateEgoMotion(const std::vector<Eigen::Vector3d>& points_t,
                                    const std::vector<Eigen::Vector3d>& points_t1,
                                    const EgoMotionOptions& options = {});

/// Correspondences from a scene-flow estimate at the frame-t LiDAR points: P_t from (x, y, d)
/// of the LiDAR point, P_t1 from (x + u, y + v, d1) of the estimate at that pixel.
void CorrespondencesFromSceneFlow(const SparseDepth& lidar0, const SceneFlow& estimate,
                                  const calib::CameraIntrinsics& camera,
                                  std::vector<Eigen::Vector3d>* points_t,
                                  std::vector<Eigen::Vector3d>* points_t1);

/// Robust camera motion from a scene-flow estimate as a perspective-n-point problem: the
/// frame-t LiDAR points (3D from their disparity, which is accurate) and their t+1 image
/// positions p + (u, v) from the estimate's flow (d1 is not used: it is the noisiest channel).
/// OpenCV's solvePnPRansac (AP3P minimal solver, reprojection threshold inlier_flow_px, at most
/// ransac_iterations samples, confidence 0.999, deterministic) then solvePnPRefineLM on the
/// inliers. EgoMotion::inliers counts the points within inlier_flow_px of the final motion.
/// Errors: fewer than 6 usable points, or no motion that 6 points agree with.
Result<EgoMotion> EstimateEgoMotionFromSceneFlow(const SparseDepth& lidar0,
                                                 const SceneFlow& estimate,
                                                 const calib::CameraIntrinsics& camera,
                                                 const EgoMotionOptions& options = {});

/// The scene flow a static world would have under `motion`, given d0 per pixel:
/// fills u, v, d1 (d0 copied). Pixels with d0 <= 0 or NaN, or behind the camera at t+1, are NaN.
SceneFlow RigidSceneFlow(const cv::Mat& d0, const EgoMotion& motion,
                         const calib::CameraIntrinsics& camera);

}  // namespace dlf::refinement
