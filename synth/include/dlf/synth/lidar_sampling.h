// Simulated LiDAR: sparse samples of a dense disparity map, and a noise / outlier model.
//
// Input dense disparity: CV_32FC1, pixels (x = column, y = row), values in pixels; a pixel is
// valid when its value is finite and > 0 (NaN or 0 = invalid, e.g. a KITTI ground truth read
// with ReadKittiDisparity). Outputs are SparseDepth with one point per chosen pixel at the
// pixel centre (x = column, y = row as floats), d = the dense value, sorted row-major.
// Randomness: DeterministicRng (random.h) seeded with `seed`, so results are identical on every
// platform for the same input and seed.
#pragma once

#include <dlf/calib/camera.h>
#include <dlf/core/status.h>
#include <dlf/core/types.h>

#include <Eigen/Core>

#include <opencv2/core.hpp>

#include <cstddef>
#include <cstdint>

namespace dlf::synth {

/// Exactly min(n, number of valid pixels) distinct valid pixels, chosen uniformly at random
/// without replacement: a partial Fisher-Yates shuffle of the row-major list of valid pixels,
/// step i swapping element i with element i + UniformIndex(valid - i). X, Y, Z stay NaN.
/// Errors: empty input or not CV_32FC1.
Result<SparseDepth> SampleUniform(const cv::Mat& dense_disparity, size_t n, uint64_t seed);

/// The paper's dense_to_sparse: each valid pixel is kept independently with probability
/// p = n / (number of valid pixels) (all kept when p >= 1), so the count is Binomial(valid, p)
/// with mean n. Valid pixels are visited row-major; pixel k is kept when the k-th Uniform01()
/// draw is < p. X, Y, Z stay NaN. Errors: empty input or not CV_32FC1.
Result<SparseDepth> SampleBernoulli(const cv::Mat& dense_disparity, size_t n, uint64_t seed);

/// A rotating multi-beam LiDAR imitated on the dense disparity.
///
/// The sensor sits at `sensor_in_camera` with its axes parallel to the camera's. Each valid
/// pixel is back-projected to P (camera.BackProject) and seen from the sensor as Q = P - sensor,
/// with elevation atan2(-Qy, hypot(Qx, Qz)) (up positive) and azimuth atan2(Qx, Qz).
/// Beam i (0 .. rings-1) has elevation max - i (max - min) / (rings - 1) (evenly spaced; one
/// ring at max when rings == 1). A pixel is a candidate of its nearest beam when its elevation
/// is within `elevation_tolerance_px / fy` radians of it; per (beam, azimuth bin of width
/// azimuth_step_deg, bins centred on multiples of the step) the candidate nearest in angle is
/// returned, with X, Y, Z = P. Deterministic (no randomness).
struct ScanLineOptions {
  int rings = 64;                    ///< number of beams (>= 1); HDL-64E: 64
  double elevation_max_deg = 2.0;    ///< elevation of the top beam, degrees (up positive)
  double elevation_min_deg = -24.8;  ///< elevation of the bottom beam, degrees (< max)
  double azimuth_step_deg = 0.08;    ///< angle between firings, degrees (> 0); HDL-64E at 10 Hz
  /// Half thickness of a ring, in pixels of the camera's vertical angular resolution
  /// (1 px = 1 / fy radians). Default 0.5 (rings one pixel thick); > 0.
  double elevation_tolerance_px = 0.5;
  /// Sensor position in the camera frame, metres. Default KITTI-like: 8 cm above (y = -0.08)
  /// and 27 cm behind (z = -0.27) the left colour camera.
  Eigen::Vector3d sensor_in_camera = Eigen::Vector3d(0.0, -0.08, -0.27);

  Status Validate() const;
};

Result<SparseDepth> SampleScanLines(const cv::Mat& dense_disparity, const CameraIntrinsics& camera,
                                    const ScanLineOptions& options = {});

/// Measurement noise and outliers applied to a SparseDepth, in this order, per point:
///  1. range noise: the range r = |P| (P = X, Y, Z, or BackProject(x, y, d) when NaN) becomes
///     r + range_sigma_m * N(0, 1); P is scaled along its ray by r' / r and d = fx B / Z';
///  2. disparity noise: d becomes d + disparity_sigma_px * N(0, 1); P is rescaled to match;
///     a point whose new range or disparity is not > 0 is removed;
///  3. outliers: exactly round(outlier_fraction * remaining points) points, chosen uniformly
///     without replacement, get a disparity drawn uniformly from
///     [outlier_min_disparity, outlier_max_disparity) (P rescaled to match).
/// Pixel positions x, y never change. Normal deviates: DeterministicRng::Normal.
struct NoiseModel {
  double range_sigma_m = 0.0;          ///< Gaussian range noise, metres (>= 0); HDL-64E about 0.02
  double disparity_sigma_px = 0.0;     ///< Gaussian disparity noise, pixels (>= 0)
  double outlier_fraction = 0.0;       ///< fraction of points replaced by outliers, in [0, 1]
  double outlier_min_disparity = 1.0;  ///< outlier disparity range, pixels (0 < min < max)
  double outlier_max_disparity = 128.0;
  uint64_t seed = 0;  ///< seed of the DeterministicRng

  Status Validate() const;
};

/// Applies `noise` to `depth` in place (see NoiseModel). Errors: invalid model or intrinsics;
/// `depth` is left unchanged on error.
Status ApplyNoise(const NoiseModel& noise, const CameraIntrinsics& camera, SparseDepth* depth);

}  // namespace dlf::synth
