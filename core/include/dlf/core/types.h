// Shared data types of DeepLiDARFlow-native (ARCHITECTURE.md section 4).
//
// Pixel conventions: x is the column (0 at the left edge of the first pixel's centre),
// y the row, both in pixels; integer coordinates are pixel centres.
#pragma once

#include <opencv2/core.hpp>

#include <cmath>
#include <cstdint>
#include <limits>
#include <vector>

namespace dlf {

/// Quiet NaN used for "invalid" in float planes.
inline constexpr float kInvalid = std::numeric_limits<float>::quiet_NaN();

/// Dense scene flow on frame t's pixel grid (the KITTI 2015 convention).
/// Each plane is CV_32FC1 of size height x width; NaN marks an invalid / unknown value.
///  - u, v: optical flow t -> t+1 in pixels (+x right, +y down);
///  - d0:   disparity at t in pixels;
///  - d1:   disparity at t+1 of the same scene point, on frame t's grid, in pixels.
struct SceneFlow {
  cv::Mat u, v, d0, d1;

  /// Allocates all four planes, filled with `fill` (NaN by default).
  static SceneFlow Create(int height, int width, float fill = kInvalid) {
    SceneFlow s;
    s.u = cv::Mat(height, width, CV_32FC1, cv::Scalar(fill));
    s.v = s.u.clone();
    s.d0 = s.u.clone();
    s.d1 = s.u.clone();
    return s;
  }
  int width() const { return u.cols; }
  int height() const { return u.rows; }
  bool empty() const { return u.empty(); }
  SceneFlow Clone() const { return SceneFlow{u.clone(), v.clone(), d0.clone(), d1.clone()}; }
};

/// One LiDAR return projected into an image: pixel (x, y) (sub-pixel, pixel-centre
/// convention), disparity d in pixels, and the 3D point in the camera frame in metres
/// (x right, y down, z forward). `p_cam` may be NaN when only (x, y, d) is known.
struct LidarPoint {
  float x = 0, y = 0, d = 0;
  float X = kInvalid, Y = kInvalid, Z = kInvalid;
};

/// Sparse LiDAR of one frame, projected into that frame's own image.
struct SparseDepth {
  int width = 0, height = 0;       ///< size of the image it belongs to
  std::vector<LidarPoint> points;  ///< at most one point per pixel after z-buffering

  /// Rasterises to a CV_32FC1 map of disparities (0 = no point) at round(x), round(y).
  cv::Mat ToRaster() const {
    cv::Mat m(height, width, CV_32FC1, cv::Scalar(0.0f));
    for (const auto& p : points) {
      const int c = static_cast<int>(std::lround(p.x)), r = static_cast<int>(std::lround(p.y));
      if (r >= 0 && r < height && c >= 0 && c < width) m.at<float>(r, c) = p.d;
    }
    return m;
  }
  /// Builds from a sparse raster (0 or NaN = no point); X, Y, Z stay NaN.
  static SparseDepth FromRaster(const cv::Mat& raster) {
    SparseDepth s;
    s.width = raster.cols;
    s.height = raster.rows;
    for (int r = 0; r < raster.rows; ++r)
      for (int c = 0; c < raster.cols; ++c) {
        const float d = raster.at<float>(r, c);
        if (d > 0 && d == d) s.points.push_back({float(c), float(r), d});
      }
    return s;
  }
};

/// An RGB image: CV_8UC3 in R, G, B order (converted from OpenCV's BGR at file boundaries).
using RgbImage = cv::Mat;

}  // namespace dlf
