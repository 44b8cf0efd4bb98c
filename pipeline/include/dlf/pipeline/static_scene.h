// Full scene-flow ground truth of a static scene from the ground truth of its first frame.
//
// Real data sets with disparity and flow at frame t but no disparity at t+1 (KITTI 2012's
// stereo/flow benchmark: static scenes, the camera moves) become scorable on all four KITTI
// 2015 channels (D1, D2, Fl, SF): in a static world every point moves with the camera, so its
// disparity at t+1 follows from its disparity at t and the camera motion, and the camera
// motion follows from the ground-truth flow of the points with a disparity.
//
//  1. The camera motion camera_t1_from_camera_t is fitted as a perspective-n-point problem:
//     every pixel with both a "noc" disparity and a "noc" flow is a 3D point at t
//     (CameraIntrinsics::BackProject of x, y, d0) seen at (x + u, y + v) at t+1
//     (refinement::EstimateEgoMotionFromSceneFlow: RANSAC, then Levenberg-Marquardt on the
//     inliers).
//  2. The rigid scene flow of every pixel with a disparity follows (refinement::RigidSceneFlow).
//  3. d1 = the rigid d1 where the pixel has a ground-truth flow and the rigid flow agrees with
//     it within `max_residual_px` (elsewhere NaN: the static model is not trusted where the
//     ground-truth flow contradicts it). u, v, d0 are the given ground truth, unchanged.
//  4. The disparity of frame t+1 on its own pixel grid (what a LiDAR at t+1 would see): each
//     pixel of the "occ" disparity with an accepted d1 is moved to round(x + u, y + v) (its
//     ground-truth flow) with value d1; where several land on one pixel the nearest (largest
//     disparity) wins.
//
// Pixel conventions: integer coordinates at pixel centres (core/types.h). Disparity and flow in
// pixels, CV_32FC1, NaN = invalid. Depth in metres, camera frame x right, y down, z forward.
#pragma once

#include <dlf/core/camera.h>
#include <dlf/core/dataset.h>
#include <dlf/core/kitti_png.h>
#include <dlf/core/status.h>
#include <dlf/refinement/ego_motion.h>

#include <opencv2/core.hpp>

namespace dlf::pipeline {

struct StaticSceneOptions {
  /// RANSAC inlier threshold of the motion fit: |projected - ground-truth t+1 position|,
  /// pixels (> 0). Default 1.0 (KITTI's flow ground truth is accurate to well below 1 px).
  double fit_inlier_px = 1.0;
  /// d1 is kept only where |rigid flow - ground-truth flow| is at most this, pixels (> 0).
  /// Default 3.0, the KITTI outlier threshold.
  double max_residual_px = 3.0;
  int ransac_iterations = 2000;  ///< most RANSAC samples of the fit (> 0)

  Status Validate() const;
};

/// Ground-truth planes of frame t in the KITTI 2015 "occ" and "noc" semantics.
struct FrameGroundTruth {
  cv::Mat disparity;  ///< d0, CV_32FC1, NaN = invalid
  FlowField flow;     ///< u, v, CV_32FC1, NaN = invalid; same size as disparity
};

struct StaticScene {
  refinement::EgoMotion motion;  ///< camera_t1_from_camera_t of the fit
  GroundTruth gt;                ///< occ and noc scene flow on frame t's grid; obj_map all 0
  cv::Mat disparity1;  ///< CV_32FC1, frame t+1's disparity on its own grid (step 4), NaN = none
  int fit_points = 0;  ///< correspondences the fit saw (pixels with noc disparity and flow)
  /// |rigid flow - ground-truth flow| over the pixels with an occ disparity and flow, pixels.
  double residual_median_px = 0, residual_p90_px = 0, residual_rms_px = 0;
  double rejected_share = 0;  ///< share of those pixels above max_residual_px (d1 left NaN)
  int d1_occ_pixels = 0, d1_noc_pixels = 0;  ///< pixels with a d1 in each semantic
};

/// Completes the ground truth of a static scene (steps 1-4 above). `occ` and `noc` must have
/// planes of one size; noc's valid pixels are expected to be a subset of occ's.
/// Errors: invalid options or camera, empty or mismatched planes, fewer than 6 pixels with a
/// noc disparity and flow, or a motion fit that fails.
Result<StaticScene> CompleteStaticScene(const FrameGroundTruth& occ, const FrameGroundTruth& noc,
                                        const CameraIntrinsics& camera,
                                        const StaticSceneOptions& options = {});

}  // namespace dlf::pipeline
