#include <dlf/densify/optical_flow.h>

#include <opencv2/imgproc.hpp>
#include <opencv2/optflow.hpp>
#include <opencv2/video.hpp>

#include <chrono>
#include <cmath>
#include <vector>

namespace dlf::densify {

Result<FlowMethod> ParseFlowMethod(const std::string& name) {
  if (name == "dis_fast") return FlowMethod::kDisFast;
  if (name == "dis_medium") return FlowMethod::kDisMedium;
  if (name == "deepflow") return FlowMethod::kDeepFlow;
  if (name == "rlof") return FlowMethod::kRlofEpic;
  if (name == "farneback") return FlowMethod::kFarneback;
  if (name == "pcaflow") return FlowMethod::kPcaFlow;
  return Status::Error("unknown optical-flow method '" + name +
                       "' (expected dis_fast, dis_medium, deepflow, rlof, farneback or pcaflow)");
}

std::string FlowMethodName(FlowMethod method) {
  switch (method) {
    case FlowMethod::kDisFast:
      return "dis_fast";
    case FlowMethod::kDisMedium:
      return "dis_medium";
    case FlowMethod::kDeepFlow:
      return "deepflow";
    case FlowMethod::kRlofEpic:
      return "rlof";
    case FlowMethod::kFarneback:
      return "farneback";
    case FlowMethod::kPcaFlow:
      return "pcaflow";
  }
  return "?";
}

Status FlowOptions::Validate() const {
  auto bad = [](const std::string& what) { return Status::Error("flow options: " + what); };
  if (dis_refinement_iterations < -1) return bad("dis_refinement_iterations must be >= -1");
  if (rlof_grid_step < 1) return bad("rlof_grid_step must be >= 1");
  if (!(rlof_forward_backward_threshold >= 0) || !std::isfinite(rlof_forward_backward_threshold))
    return bad("rlof_forward_backward_threshold must be finite and >= 0");
  if (rlof_max_level < 0 || rlof_max_level > 10) return bad("rlof_max_level must be in [0, 10]");
  if (rlof_epic_k < 1) return bad("rlof_epic_k must be >= 1");
  if (!(rlof_epic_sigma > 0)) return bad("rlof_epic_sigma must be > 0");
  if (!(rlof_epic_lambda >= 0)) return bad("rlof_epic_lambda must be >= 0");
  return Status::Ok();
}

Result<FlowResult> ComputeOpticalFlow(const cv::Mat& rgb0, const cv::Mat& rgb1,
                                      const FlowOptions& options) {
  DLF_RETURN_IF_ERROR(options.Validate());
  if (rgb0.empty() || rgb1.empty()) return Status::Error("optical flow: an input image is empty");
  if (rgb0.type() != CV_8UC3 || rgb1.type() != CV_8UC3)
    return Status::Error("optical flow: both images must be CV_8UC3 (8-bit RGB)");
  if (rgb0.size() != rgb1.size())
    return Status::Error("optical flow: the images differ in size: " + std::to_string(rgb0.cols) +
                         "x" + std::to_string(rgb0.rows) + " vs " + std::to_string(rgb1.cols) +
                         "x" + std::to_string(rgb1.rows));
  const auto t0 = std::chrono::steady_clock::now();
  cv::Mat grey0, grey1;
  cv::cvtColor(rgb0, grey0, cv::COLOR_RGB2GRAY);
  cv::cvtColor(rgb1, grey1, cv::COLOR_RGB2GRAY);
  cv::Mat flow;
  switch (options.method) {
    case FlowMethod::kDisFast:
    case FlowMethod::kDisMedium: {
      auto dis = cv::DISOpticalFlow::create(options.method == FlowMethod::kDisFast
                                                ? cv::DISOpticalFlow::PRESET_FAST
                                                : cv::DISOpticalFlow::PRESET_MEDIUM);
      if (options.dis_refinement_iterations >= 0)
        dis->setVariationalRefinementIterations(options.dis_refinement_iterations);
      dis->calc(grey0, grey1, flow);
      break;
    }
    case FlowMethod::kDeepFlow: {
      auto df = cv::optflow::createOptFlow_DeepFlow();
      df->calc(grey0, grey1, flow);
      break;
    }
    case FlowMethod::kRlofEpic: {
      cv::Mat bgr0, bgr1;
      cv::cvtColor(rgb0, bgr0, cv::COLOR_RGB2BGR);
      cv::cvtColor(rgb1, bgr1, cv::COLOR_RGB2BGR);
      auto param = cv::optflow::RLOFOpticalFlowParameter::create();
      param->setMaxLevel(options.rlof_max_level);
      cv::optflow::calcOpticalFlowDenseRLOF(
          bgr0, bgr1, flow, param, options.rlof_forward_backward_threshold,
          cv::Size(options.rlof_grid_step, options.rlof_grid_step),
          cv::optflow::InterpolationType::INTERP_EPIC, options.rlof_epic_k, options.rlof_epic_sigma,
          options.rlof_epic_lambda, 15, 100, options.rlof_post_processing);
      break;
    }
    case FlowMethod::kFarneback:
      cv::calcOpticalFlowFarneback(grey0, grey1, flow, 0.5, 5, 21, 5, 7, 1.5, 0);
      break;
    case FlowMethod::kPcaFlow: {
      auto pca = cv::optflow::createOptFlow_PCAFlow();
      pca->calc(grey0, grey1, flow);
      break;
    }
  }
  FlowResult res;
  std::vector<cv::Mat> ch;
  cv::split(flow, ch);
  res.u = ch[0];
  res.v = ch[1];
  for (cv::Mat* m : {&res.u, &res.v}) cv::patchNaNs(*m, 0.0);
  res.time_ms =
      std::chrono::duration<double, std::milli>(std::chrono::steady_clock::now() - t0).count();
  return res;
}

}  // namespace dlf::densify
