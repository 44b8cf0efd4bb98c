#include <dlf/densify/mono_lidar_flow.h>

#include <opencv2/imgproc.hpp>

#include <chrono>
#include <cmath>

namespace dlf::densify {
namespace {

using Clock = std::chrono::steady_clock;
double MsSince(Clock::time_point t0) {
  return std::chrono::duration<double, std::milli>(Clock::now() - t0).count();
}

Status CheckImages(const cv::Mat& rgb0, const cv::Mat& rgb1) {
  if (rgb0.empty() || rgb1.empty()) return Status::Error("MonoLiDAR-Flow: an input image is empty");
  if (rgb0.type() != CV_8UC3 || rgb1.type() != CV_8UC3)
    return Status::Error("MonoLiDAR-Flow: both images must be CV_8UC3 (8-bit RGB)");
  if (rgb0.size() != rgb1.size())
    return Status::Error("MonoLiDAR-Flow: the images differ in size: I0 is " +
                         std::to_string(rgb0.cols) + "x" + std::to_string(rgb0.rows) + ", I1 is " +
                         std::to_string(rgb1.cols) + "x" + std::to_string(rgb1.rows));
  return Status::Ok();
}

// Bilinear sample of `m` at (x, y); caller guarantees 0 <= x <= W-1, 0 <= y <= H-1.
float Bilinear(const cv::Mat& m, float x, float y) {
  const int x0 = std::min(int(x), m.cols - 1), y0 = std::min(int(y), m.rows - 1);
  const int x1 = std::min(x0 + 1, m.cols - 1), y1 = std::min(y0 + 1, m.rows - 1);
  const float ax = x - x0, ay = y - y0;
  const float top = (1 - ax) * m.at<float>(y0, x0) + ax * m.at<float>(y0, x1);
  const float bot = (1 - ax) * m.at<float>(y1, x0) + ax * m.at<float>(y1, x1);
  return (1 - ay) * top + ay * bot;
}

}  // namespace

Status MonoLidarFlowOptions::Validate() const {
  DLF_RETURN_IF_ERROR(densify.Validate().WithContext("MonoLiDAR-Flow options"));
  DLF_RETURN_IF_ERROR(flow.Validate().WithContext("MonoLiDAR-Flow options"));
  if (!(depth_order_margin >= 0) || !std::isfinite(depth_order_margin))
    return Status::Error("MonoLiDAR-Flow options: depth_order_margin must be finite and >= 0");
  if (!(forward_backward_threshold_px > 0) || !std::isfinite(forward_backward_threshold_px))
    return Status::Error(
        "MonoLiDAR-Flow options: forward_backward_threshold_px must be finite and > 0");
  return Status::Ok();
}

Result<MonoLidarFlowResult> EstimateMonoLidarFlow(const cv::Mat& rgb0, const cv::Mat& rgb1,
                                                  const SparseDepth& lidar0,
                                                  const SparseDepth& lidar1,
                                                  const MonoLidarFlowOptions& options) {
  const auto t_start = Clock::now();
  DLF_RETURN_IF_ERROR(options.Validate());
  DLF_RETURN_IF_ERROR(CheckImages(rgb0, rgb1));
  MonoLidarFlowResult res;

  auto t0 = Clock::now();
  auto dense0 = Densify(rgb0, lidar0, options.densify);
  if (!dense0.ok()) return dense0.status().WithContext("D0");
  res.timing.densify0_ms = MsSince(t0);
  t0 = Clock::now();
  auto dense1 = Densify(rgb1, lidar1, options.densify);
  if (!dense1.ok()) return dense1.status().WithContext("D1");
  res.timing.densify1_ms = MsSince(t0);

  t0 = Clock::now();
  DLF_ASSIGN_OR_RETURN(auto fw, ComputeOpticalFlow(rgb0, rgb1, options.flow));
  Result<FlowResult> bw = Status::Error("not computed");
  if (options.occlusion == OcclusionCheck::kForwardBackward) {
    bw = ComputeOpticalFlow(rgb1, rgb0, options.flow);
    if (!bw.ok()) return bw.status();
  }
  res.timing.flow_ms = MsSince(t0);

  t0 = Clock::now();
  const int h = rgb0.rows, w = rgb0.cols;
  const cv::Mat& u = fw.u;
  const cv::Mat& v = fw.v;
  const cv::Mat& d0 = dense0->disparity;
  const cv::Mat& d1_dense = dense1->disparity;
  res.d1_status = cv::Mat(h, w, CV_8UC1, cv::Scalar(kD1Sampled));
  res.confidence1 = cv::Mat(h, w, CV_32FC1, cv::Scalar(0));
  cv::Mat d1(h, w, CV_32FC1, cv::Scalar(0));

  // z-buffer of forward-warped d0 (kDepthOrder).
  cv::Mat zbuf;
  if (options.occlusion == OcclusionCheck::kDepthOrder) {
    zbuf = cv::Mat(h, w, CV_32FC1, cv::Scalar(0));
    for (int r = 0; r < h; ++r)
      for (int c = 0; c < w; ++c) {
        const long tx = std::lround(c + u.at<float>(r, c)), ty = std::lround(r + v.at<float>(r, c));
        if (tx < 0 || tx >= w || ty < 0 || ty >= h) continue;
        float& z = zbuf.at<float>(int(ty), int(tx));
        z = std::max(z, d0.at<float>(r, c));
      }
  }
  for (int r = 0; r < h; ++r)
    for (int c = 0; c < w; ++c) {
      const float x = c + u.at<float>(r, c), y = r + v.at<float>(r, c);
      if (!(x >= 0 && x <= w - 1 && y >= 0 && y <= h - 1)) {
        res.d1_status.at<uchar>(r, c) = kD1OutsideImage;
        continue;
      }
      bool occluded = false;
      if (options.occlusion == OcclusionCheck::kDepthOrder) {
        const float z = zbuf.at<float>(int(std::lround(y)), int(std::lround(x)));
        occluded = z > d0.at<float>(r, c) * (1.0f + options.depth_order_margin);
      } else if (options.occlusion == OcclusionCheck::kForwardBackward) {
        const float bu = Bilinear(bw->u, x, y), bv = Bilinear(bw->v, x, y);
        occluded = std::hypot(u.at<float>(r, c) + bu, v.at<float>(r, c) + bv) >
                   options.forward_backward_threshold_px;
      }
      if (occluded) {
        res.d1_status.at<uchar>(r, c) = kD1Occluded;
        continue;
      }
      d1.at<float>(r, c) = Bilinear(d1_dense, x, y);
      res.confidence1.at<float>(r, c) = Bilinear(dense1->confidence, x, y);
    }

  // Fill: propagate the disparity change of the geodesically nearest sampled pixel.
  cv::Mat seeds = (res.d1_status == kD1Sampled);
  if (cv::countNonZero(seeds) == 0) {
    // Nothing could be sampled (e.g. all flow leaves the image): assume no disparity change.
    d0.copyTo(d1);
  } else if (cv::countNonZero(seeds) < h * w) {
    cv::Mat nearest;
    GeodesicDistance(rgb0, seeds, options.densify.geodesic_edge_weight, &nearest);
    for (int r = 0; r < h; ++r)
      for (int c = 0; c < w; ++c) {
        if (res.d1_status.at<uchar>(r, c) == kD1Sampled) continue;
        const int n = nearest.at<int>(r, c);
        const int nr = n / w, nc = n % w;
        d1.at<float>(r, c) = d0.at<float>(r, c) + (d1.at<float>(nr, nc) - d0.at<float>(nr, nc));
      }
  }
  res.timing.compose_ms = MsSince(t0);

  res.scene_flow.u = u;
  res.scene_flow.v = v;
  res.scene_flow.d0 = d0;
  res.scene_flow.d1 = d1;
  res.confidence0 = dense0->confidence;
  res.densify0 = dense0->diagnostics;
  res.densify1 = dense1->diagnostics;
  res.timing.total_ms = MsSince(t_start);
  return res;
}

Result<MonoLidarFlowResult> EstimateMonoLidarFlow(const cv::Mat& rgb0, const cv::Mat& rgb1,
                                                  const cv::Mat& lidar0_raster,
                                                  const cv::Mat& lidar1_raster,
                                                  const MonoLidarFlowOptions& options) {
  DLF_RETURN_IF_ERROR(CheckImages(rgb0, rgb1));
  for (const auto& [name, m] :
       {std::pair<const char*, const cv::Mat*>{"D0", &lidar0_raster}, {"D1", &lidar1_raster}}) {
    if (m->type() != CV_32FC1)
      return Status::Error(std::string(name) + ": the sparse LiDAR raster must be CV_32FC1");
    if (m->size() != rgb0.size())
      return Status::Error(std::string(name) + ": the sparse LiDAR raster is " +
                           std::to_string(m->cols) + "x" + std::to_string(m->rows) +
                           " but the images are " + std::to_string(rgb0.cols) + "x" +
                           std::to_string(rgb0.rows));
  }
  return EstimateMonoLidarFlow(rgb0, rgb1, SparseDepth::FromRaster(lidar0_raster),
                               SparseDepth::FromRaster(lidar1_raster), options);
}

}  // namespace dlf::densify
