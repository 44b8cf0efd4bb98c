// The conventional scene-flow baseline "MonoLiDAR-Flow": the LiDAR-Flow pipeline with the
// stereo part removed (ARCHITECTURE.md section 6).
//
//   (u, v) = classical optical flow I0 -> I1               (optical_flow.h)
//   d0     = densified D0 on I0                             (densify.h)
//   d1(p)  = densified D1 on I1, sampled bilinearly at p + (u, v)
// Samples that fall outside the image, or whose pixel is occluded at t+1, are marked in
// `d1_status` and filled: d1 = d0 + (d1 - d0) of the geodesically nearest (on I0) validly
// sampled pixel, i.e. the local disparity change is propagated, not the disparity.
//
// Output is the same dlf::SceneFlow as the network's (frame t's grid, pixels, CV_32FC1), with
// every value finite.
#pragma once

#include <dlf/core/status.h>
#include <dlf/core/types.h>
#include <dlf/densify/densify.h>
#include <dlf/densify/optical_flow.h>

#include <opencv2/core.hpp>

namespace dlf::densify {

/// How pixels whose d1 sample is unreliable because they are hidden at t+1 are found.
enum class OcclusionCheck {
  kNone,  ///< only samples outside the image are marked
  /// z-buffer of the forward-warped d0: p is occluded when a pixel with a clearly larger d0
  /// (closer) lands on the same target pixel. Costs one pass; no second flow.
  kDepthOrder,
  /// forward-backward flow consistency |f(p) + b(p + f(p))| > threshold; computes the
  /// backward flow, doubling the flow time.
  kForwardBackward,
};

struct MonoLidarFlowOptions {
  DensifyOptions densify;  ///< used for D0 on I0 and D1 on I1
  FlowOptions flow;
  /// Default kDepthOrder (cheap; README compares the three).
  OcclusionCheck occlusion = OcclusionCheck::kDepthOrder;
  /// kDepthOrder: p is hidden when the z-buffer disparity at its target exceeds
  /// d0(p) * (1 + depth_order_margin) (default 0.1).
  float depth_order_margin = 0.1f;
  /// kForwardBackward: threshold in pixels (default 2).
  float forward_backward_threshold_px = 2.0f;

  Status Validate() const;
};

struct MonoLidarFlowTiming {
  double densify0_ms = 0, densify1_ms = 0;  ///< Densify() of D0 and of D1
  double flow_ms = 0;                       ///< forward (and backward when used) flow
  double compose_ms = 0;                    ///< sampling, occlusion check, filling
  double total_ms = 0;                      ///< wall time of the whole call
};

/// Status per pixel of the d1 sample (CV_8UC1 values).
enum D1Status : uint8_t { kD1Sampled = 0, kD1OutsideImage = 1, kD1Occluded = 2 };

struct MonoLidarFlowResult {
  SceneFlow scene_flow;  ///< u, v, d0, d1 on frame t's grid, all finite
  cv::Mat d1_status;     ///< CV_8UC1 H x W, values of D1Status (non-zero = filled)
  cv::Mat confidence0;   ///< CV_32FC1 [0, 1]: confidence of d0 (densify confidence on I0)
  cv::Mat confidence1;  ///< CV_32FC1 [0, 1]: densify confidence of D1 at p + (u, v); 0 where filled
  DensifyDiagnostics densify0, densify1;
  MonoLidarFlowTiming timing;
};

/// Runs the baseline. `rgb0`, `rgb1`: CV_8UC3 RGB of one size; `lidar0` in frame t's image,
/// `lidar1` in frame t+1's image (sizes must match the images).
/// Errors: image problems (empty, type, different sizes), LiDAR errors of Densify() (no
/// points, all outside; prefixed "D0" / "D1"), invalid options.
Result<MonoLidarFlowResult> EstimateMonoLidarFlow(const cv::Mat& rgb0, const cv::Mat& rgb1,
                                                  const SparseDepth& lidar0,
                                                  const SparseDepth& lidar1,
                                                  const MonoLidarFlowOptions& options = {});

/// As above with sparse rasters (CV_32FC1, 0 or NaN = no point).
Result<MonoLidarFlowResult> EstimateMonoLidarFlow(const cv::Mat& rgb0, const cv::Mat& rgb1,
                                                  const cv::Mat& lidar0_raster,
                                                  const cv::Mat& lidar1_raster,
                                                  const MonoLidarFlowOptions& options = {});

}  // namespace dlf::densify
