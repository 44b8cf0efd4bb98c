// Simulated LiDAR of one synthetic frame: sparse points sampled from its dense disparity.
//
// A thin layer over synth/lidar_sampling.h (SampleUniform, SampleScanLines, ApplyNoise) that adds
// the 3D coordinates of every point and a point-count target for the scan pattern.
//
// Input: a dense CV_32FC1 disparity map (pixels; NaN, Inf or <= 0 = no surface) of one frame
// and that frame's intrinsics. Output: a SparseDepth on the same grid. Every point sits at a
// pixel centre (x = column, y = row), carries the disparity d (pixels) of its surface and the
// 3D point X, Y, Z (metres, that frame's camera: x right, y down, z forward) with
// d = fx * B / Z and (x, y) its projection. At most one point per pixel, sorted row-major.
//
// Patterns:
//  - kUniform: exactly num_points distinct pixels (fewer when fewer have a surface) drawn
//    uniformly (SampleUniform).
//  - kScanLines: a rotating multi-beam LiDAR at sensor_in_camera (default 8 cm above, 27 cm behind)
//    (SampleScanLines, HDL-64E-like beams). The azimuth step is chosen so that about
//    num_points land in the image: the pattern is sampled at 0.08 deg and, while that gives
//    more than 1.03 * num_points, again with the step scaled up by the ratio (at most 8 times).
//  - kRaycast (synth::GenerateFrame only; SimulateLidar returns an error): the same multi-beam
//    sensor, but each firing is a ray cast from the sensor's own position (sensor_in_camera)
//    through the scene, and its first hit within max_range_m is projected into the camera
//    (pixel = the rounded projection, d = fx * B / Z of the hit, X, Y, Z = the hit; nearest
//    hit per pixel kept). Because the sensor is not at the camera centre, hits next to the
//    edges of foreground objects can lie on surfaces the camera does not see at that pixel
//    ("see-through" points, as on a real scan projected into the image). Azimuth step
//    coarsened from 0.08 deg as for kScanLines until about num_points land in the image.
// Noise (ApplyNoise): Gaussian range noise of range_noise_sigma metres, then a fraction
// outlier_fraction of the points get a disparity uniform in
// [outlier_min_disparity, outlier_max_disparity).
// Determinism: uniform sampling without noise is bit-identical on every machine; the scan
// pattern (atan2) and the noise (Box-Muller: log, cos) are identical for the same C library.
#pragma once

#include <dlf/calib/camera.h>
#include <dlf/core/status.h>
#include <dlf/core/types.h>
#include <dlf/synth/lidar_sampling.h>

#include <Eigen/Core>
#include <opencv2/core.hpp>

#include <cstdint>
#include <string>

namespace dlf::synth {

struct LidarOptions {
  enum class Pattern { kUniform, kScanLines, kRaycast };
  Pattern pattern = Pattern::kUniform;  ///< default uniform sampling
  /// Number of points (uniform: exactly, when that many pixels have a surface; scan lines: an
  /// upper target). Range [100, 20000]. Default 5000.
  int num_points = 5000;
  int scan_lines = 64;  ///< beams of the scan pattern (>= 1). Default 64 (HDL-64E).
  double scan_elevation_min_deg = -24.8;  ///< lowest beam, degrees (up positive). Default HDL-64E.
  double scan_elevation_max_deg = 2.0;    ///< highest beam, degrees (> min).
  /// Sensor position in the camera frame (metres) for kScanLines and kRaycast. Default
  /// ScanLineOptions' (KITTI-like: 8 cm above, 27 cm behind the camera).
  Eigen::Vector3d sensor_in_camera = ScanLineOptions().sensor_in_camera;
  double max_range_m = 120.0;  ///< kRaycast: hits farther than this are lost (> 0). HDL-64E ~120 m.
  double range_noise_sigma = 0.0;  ///< metres, >= 0. Default 0 (exact depths).
  double outlier_fraction = 0.0;   ///< [0, 1]. Default 0.
  double outlier_min_disparity = 1.0, outlier_max_disparity = 128.0;  ///< pixels, 0 < min < max.

  Status Validate() const;
};

/// Parses "uniform", "scan" (also "scanlines") or "raycast"; the error names the value.
Result<LidarOptions::Pattern> ParseLidarPattern(const std::string& name);

/// Samples one frame's LiDAR. Errors: invalid options or intrinsics, disparity not CV_32FC1
/// or empty.
Result<SparseDepth> SimulateLidar(const cv::Mat& disparity, const calib::CameraIntrinsics& camera,
                                  const LidarOptions& options, uint64_t seed);

/// The noise and outliers of `options` applied to sampled points (the Noise paragraph above);
/// no-op when both are zero.
Status ApplyLidarNoise(const LidarOptions& options, const calib::CameraIntrinsics& camera,
                       uint64_t seed, SparseDepth* depth);

}  // namespace dlf::synth
