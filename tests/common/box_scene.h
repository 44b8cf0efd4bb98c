// A scene for calibration checks: a textureless wall at 20 m with three brighter boxes at 6-9 m
// in front of it (placed differently for each `variant`), seen by a 640x320 camera with
// fx = fy = 500 px, and scanned with one point per pixel of every second row.
#pragma once

#include <Eigen/Core>
#include <opencv2/core.hpp>
#include <opencv2/imgproc.hpp>

#include <vector>

namespace dlf::testing {

struct BoxScene {
  static constexpr int kWidth = 640, kHeight = 320;
  static constexpr double kF = 500, kCx = 319.5, kCy = 159.5;
  cv::Mat image;                        ///< CV_8UC3, grey values in all three channels
  std::vector<Eigen::Vector3d> points;  ///< camera frame (x right, y down, z forward), metres
};

inline BoxScene MakeBoxScene(int variant = 0) {
  BoxScene s;
  const int w = BoxScene::kWidth, h = BoxScene::kHeight;
  s.image = cv::Mat(h, w, CV_8UC3, cv::Scalar::all(60));
  cv::Mat depth(h, w, CV_64F, cv::Scalar(20.0));
  for (int i = 0; i < 3; ++i) {
    const cv::Rect box(60 + 190 * i + 20 * variant, 40 + 30 * ((i + variant) % 3), 100,
                       120 + 10 * i);
    s.image(box).setTo(cv::Scalar::all(150 + 30 * i));
    depth(box).setTo(6.0 + 1.5 * i);
  }
  cv::GaussianBlur(s.image, s.image, cv::Size(), 0.8);
  for (int r = 0; r < h; r += 2)
    for (int c = 0; c < w; ++c) {
      const double z = depth.at<double>(r, c);
      s.points.emplace_back((c - BoxScene::kCx) * z / BoxScene::kF,
                            (r - BoxScene::kCy) * z / BoxScene::kF, z);
    }
  return s;
}

}  // namespace dlf::testing
