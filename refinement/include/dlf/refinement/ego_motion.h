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

/// Direct image alignment of a camera motion (RefinePhotometricEgoMotion).
struct PhotometricEgoMotionOptions {
  int levels = 4;            ///< image pyramid levels (factor 2), solved coarse to fine
  int max_points = 1500;     ///< at most this many frame-t LiDAR points (an even subsample)
  int max_iterations = 10;   ///< Levenberg-Marquardt iterations per level
  double loss_scale = 0.05;  ///< Cauchy scale of a point's 3x3 patch residual norm (grey in [0, 1])
  /// Each start is also refined coarse to fine under this smaller Cauchy scale, and the
  /// refinements are compared under it (mean of log(1 + (e / s)^2) over the points' patch
  /// residuals e): under loss_scale, nearly quadratic at the residuals of a right motion, the
  /// points of a large moving object pull the motion towards theirs. 0 = off (compared by the
  /// mean residual capped at 2 inlier_grey). Default 0: 0.005 finds better motions on ring
  /// LiDAR but did not make the refined scene flow better (docs/defaults.md).
  double tight_loss_scale = 0;
  double inlier_grey = 0.05;  ///< a point agrees when its patch's mean |residual| is below this
  double max_depth_m = 80.0;  ///< farther points are not used (their LiDAR depth is too coarse)
  int threads = 1;            ///< Ceres threads
  Status Validate() const;
};

/// The result of RefinePhotometricEgoMotion. motion.inliers counts the used points that agree
/// (their full-resolution patch residual is below inlier_grey); motion.inlier_rms_m is 0.
struct PhotometricEgoMotion {
  EgoMotion motion;
  int start = -1;             ///< index of the start the motion was refined from
  int points = 0;             ///< LiDAR points used (inside the image, nearer than max_depth_m)
  double residual = 0;        ///< mean over the points that stay in the image of their patch's mean
                              ///< |residual| (capped at 2 inlier_grey), grey levels in [0, 1]
  double gain = 1, bias = 0;  ///< brightness change fitted with it: I1 = gain I0 + bias
};

/// Camera motion camera_t1_from_camera_t by direct image alignment: each frame-t LiDAR point
/// (3D from its disparity) carries its 3x3 patch of I0, taken as fronto-parallel at its
/// depth; the motion and a global brightness change (gain, bias) minimise the Cauchy-robust
/// grey differences to I1 at the patches' projected positions, coarse to fine over an image
/// pyramid (cv::buildPyramid; pixel centres map as (x + 0.5) s - 0.5), each level solved with
/// Ceres (bicubic interpolation of I1). Unlike EstimateEgoMotionFromSceneFlow it does not
/// trust any flow: a flow's motion is one of the `starts`, refined against the images. Every
/// start is refined twice, coarse to fine and at the finest level alone (once with levels =
/// 1), plus once coarse to fine under tight_loss_scale when that is set, and the refinement
/// whose final residual (over the points that stay inside the image for all of them; capped
/// mean, or the Cauchy cost under tight_loss_scale) is lowest is returned. Images: CV_8UC1 or
/// CV_8UC3 (any channel order), frame t and t+1, of the same size as the LiDAR grid. Errors: no
/// start, images of different sizes or types, fewer than 20 usable points, bad options.
Result<PhotometricEgoMotion> RefinePhotometricEgoMotion(
    const cv::Mat& image0, const cv::Mat& image1, const SparseDepth& lidar0,
    const calib::CameraIntrinsics& camera, const std::vector<EgoMotion>& starts,
    const PhotometricEgoMotionOptions& options = {});

/// The scene flow a static world would have under `motion`, given d0 per pixel:
/// fills u, v, d1 (d0 copied). Pixels with d0 <= 0 or NaN, or behind the camera at t+1, are NaN.
SceneFlow RigidSceneFlow(const cv::Mat& d0, const EgoMotion& motion,
                         const calib::CameraIntrinsics& camera);

}  // namespace dlf::refinement
