// The refinement's fixed thresholds, each named once (the tunable ones are RefinementOptions).
#pragma once

namespace dlf::refinement::internal {

/// A densification confidence (DensifyResult::confidence) at or below this adds no anchor
/// and no static evidence: the pixel is too far from any LiDAR point to say anything.
inline constexpr float kMinAnchorConfidence = 0.01f;
/// Below this anchor confidence RefinementOptions::anchor_d0_tolerance_px does not bind (its
/// tolerance, tolerance / confidence, would be over 20 times the tolerance).
inline constexpr float kMinClampConfidence = 0.05f;
/// Fewest RANSAC inliers of an ego-motion fit that the refinement uses.
inline constexpr int kMinEgoMotionInliers = 10;
/// Relative disparity tolerance where one disparity is compared with another (5 % of it,
/// KITTI's relative outlier threshold), beside an absolute one in pixels.
inline constexpr double kRelativeDisparityTolerance = 0.05;
/// RANSAC iterations of an object's rigid-motion fit.
inline constexpr int kObjectRansacIterations = 500;
/// At most about this many pixels of a segment without LiDAR points feed its motion fit.
inline constexpr int kMaxObjectFitSamples = 400;
/// Spatial sigma (pixels) of the fast global smoother of the static log-odds.
inline constexpr double kStaticSmootherSigma = 8.0;
/// The ground plane of RefinementOptions::ground_is_static_m: fitted to the static LiDAR
/// points more than kGroundMinDropM below the camera, by kGroundRansacIterations RANSAC draws of
/// planes within kGroundMaxTiltDeg of horizontal, kGroundInlierM inliers; none with fewer than
/// kGroundMinPoints points or inliers.
inline constexpr double kGroundMinDropM = 0.5;
inline constexpr int kGroundRansacIterations = 500;
inline constexpr double kGroundMaxTiltDeg = 30.0;
inline constexpr double kGroundInlierM = 0.05;
inline constexpr size_t kGroundMinPoints = 50;
/// Motion stereo uses a pixel's flow only within this many static_flow_px of the epipolar line.
inline constexpr double kMotionStereoMaxFlowError = 3.0;

}  // namespace dlf::refinement::internal
