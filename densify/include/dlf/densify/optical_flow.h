// Classical dense optical flow for the conventional baseline (MonoLiDAR-Flow), wrapping
// OpenCV's video and optflow modules behind one call.
//
// Input: two RGB images (CV_8UC3, R, G, B order) of one size H x W, frame t and t+1.
// Output: flow t -> t+1 in pixels, u (+x right) and v (+y down), CV_32FC1 H x W each, finite
// everywhere (every method here is dense).
#pragma once

#include <dlf/core/status.h>

#include <opencv2/core.hpp>

#include <string>

namespace dlf::densify {

enum class FlowMethod {
  kDisFast,    ///< DIS optical flow, preset FAST (cv::DISOpticalFlow)
  kDisMedium,  ///< DIS optical flow, preset MEDIUM
  kDeepFlow,   ///< DeepFlow (cv::optflow::createOptFlow_DeepFlow), grey images
  kRlofEpic,  ///< dense RLOF on a grid + EPIC interpolation (cv::optflow::calcOpticalFlowDenseRLOF)
  kFarneback,  ///< Farneback polynomial expansion (cv::calcOpticalFlowFarneback)
  kPcaFlow,    ///< PCA-Flow (cv::optflow::createOptFlow_PCAFlow)
};

/// Parses "dis_fast", "dis_medium", "deepflow", "rlof", "farneback", "pcaflow".
Result<FlowMethod> ParseFlowMethod(const std::string& name);
/// The short name accepted by ParseFlowMethod.
std::string FlowMethodName(FlowMethod method);

struct FlowOptions {
  /// The optical-flow method. Default kDisMedium (docs/defaults.md, densify/README.md).
  FlowMethod method = FlowMethod::kDisMedium;

  // --- kDisFast / kDisMedium ---
  /// Variational refinement iterations after DIS (-1 = the preset's own value).
  int dis_refinement_iterations = -1;

  // --- kRlofEpic ---
  /// Grid step in pixels between the sparse RLOF tracks that EPIC interpolates (default 6).
  int rlof_grid_step = 6;
  /// Forward-backward threshold in pixels to drop bad tracks (default 1; 0 = off).
  float rlof_forward_backward_threshold = 1.0f;
  /// Pyramid levels of RLOF (default 5; KITTI motions reach ~200 px).
  int rlof_max_level = 5;
  /// EPIC parameters of the interpolation (OpenCV defaults: K 128, sigma 0.05, lambda 100).
  int rlof_epic_k = 128;
  float rlof_epic_sigma = 0.05f;
  float rlof_epic_lambda = 100.0f;
  /// Fast-global-smoother post-processing of the interpolated flow (default true).
  bool rlof_post_processing = true;

  Status Validate() const;
};

struct FlowResult {
  cv::Mat u, v;        ///< CV_32FC1 H x W, pixels
  double time_ms = 0;  ///< wall time of the flow computation
};

/// Computes dense optical flow I0 -> I1. Errors: empty images, not CV_8UC3, different sizes,
/// invalid options.
Result<FlowResult> ComputeOpticalFlow(const cv::Mat& rgb0, const cv::Mat& rgb1,
                                      const FlowOptions& options = {});

}  // namespace dlf::densify
