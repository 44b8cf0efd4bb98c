// A hand-made frame pair with known scene flow for the pipeline tests: a smooth random texture
// translated by (kShift, 0) px, a fronto-parallel surface at disparity kD0 at t and kD1 at t+1,
// and LiDAR points sampled on it.
#pragma once

#include <dlf/calib/camera.h>
#include <dlf/core/types.h>
#include <dlf/pipeline/pipeline.h>

#include <opencv2/imgproc.hpp>

#include <random>

namespace dlf::pipeline::testing {

constexpr float kShift = 3.0f;  // u (px); v = 0
constexpr float kD0 = 20.0f, kD1 = 21.0f;

inline calib::CameraIntrinsics SmallCamera(int w, int h) {
  calib::CameraIntrinsics c;
  c.fx = c.fy = 200.0;
  c.cx = w / 2.0;
  c.cy = h / 2.0;
  c.baseline = 0.5;
  return c;
}

inline FrameInput MakeScene(int h, int w, int points, unsigned seed = 3) {
  cv::RNG rng(seed);
  cv::Mat big(h, w + 16, CV_8UC3);
  rng.fill(big, cv::RNG::UNIFORM, 0, 255);
  cv::GaussianBlur(big, big, cv::Size(5, 5), 1.2);
  FrameInput in;
  const int s = static_cast<int>(kShift);
  in.image0 = big(cv::Rect(8, 0, w, h)).clone();
  in.image1 = big(cv::Rect(8 - s, 0, w, h)).clone();  // I1(x + s) = I0(x)
  in.camera = SmallCamera(w, h);
  std::mt19937 g(seed);
  std::uniform_int_distribution<int> ux(0, w - 1), uy(0, h - 1);
  for (SparseDepth* l : {&in.lidar0, &in.lidar1}) {
    l->width = w;
    l->height = h;
    cv::Mat taken(h, w, CV_8UC1, cv::Scalar(0));
    while (static_cast<int>(l->points.size()) < points) {
      const int x = ux(g), y = uy(g);
      if (taken.at<uchar>(y, x)) continue;
      taken.at<uchar>(y, x) = 1;
      l->points.push_back({float(x), float(y), l == &in.lidar0 ? kD0 : kD1});
    }
  }
  return in;
}

inline SceneFlow TruthOf(int h, int w) {
  SceneFlow t = SceneFlow::Create(h, w, 0.0f);
  t.u.setTo(kShift);
  t.d0.setTo(kD0);
  t.d1.setTo(kD1);
  return t;
}

// A FrameResult with two made-up estimates: "conventional" = the truth, "network" = the truth
// with d0 + 10 px in the left half of the image.
inline FrameResult MakeResult(const FrameInput& in) {
  const int h = in.image0.rows, w = in.image0.cols;
  FrameResult r;
  MethodEstimate a;
  a.method = Method::kConventional;
  a.flow = testing::TruthOf(h, w);
  a.seconds = 0.5;
  a.motion = *calib::SceneFlowTo3D(a.flow, in.camera);
  MethodEstimate b = a;
  b.method = Method::kNetwork;
  b.flow = a.flow.Clone();
  b.flow.d0(cv::Rect(0, 0, w / 2, h)) += 10.0f;
  b.seconds = 0.25;
  r.estimates = {a, b};
  r.stage_seconds = {{"conventional", 0.5}, {"network", 0.25}, {"total", 0.8}};
  return r;
}

inline GroundTruth TruthGt(int h, int w) {
  GroundTruth gt;
  gt.occ = testing::TruthOf(h, w);
  return gt;
}

}  // namespace dlf::pipeline::testing
