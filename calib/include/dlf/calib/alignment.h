// Does a LiDAR scan line up with its image? A one-frame check of the LiDAR -> camera
// calibration, for warning users about a wrong rig (it does not calibrate).
//
// Idea (edge alignment): where the LiDAR's depth jumps (a point with a much farther neighbour:
// the near side of an occluding contour), the image has an edge, if the calibration is right.
// The check scores the mean image-edge strength at the depth-edge points' projections, then
// searches small rigid motions of the points about the camera (greedily, single-axis steps of
// rotation about x, y, z and translation along x, y) for one that scores better. A right
// calibration scores about as well as its best perturbation; a wrong one lets some
// perturbation score clearly better. What it finds and misses on real frames:
// docs/robustness.md, "Calibration check"; the defaults' measurements: docs/defaults.md.
//
// Conventions (camera.h): camera frame x right, y down, z forward, metres; pixel (x, y) =
// (column, row), integer values at pixel centres.
#pragma once

#include <dlf/core/camera.h>
#include <dlf/core/status.h>
#include <dlf/core/types.h>

#include <Eigen/Core>
#include <opencv2/core.hpp>

#include <string>
#include <vector>

namespace dlf::calib {

struct AlignmentOptions {
  /// A point is on a depth edge when a point within this Chebyshev radius (pixels) is more
  /// than `depth_jump` times farther. Default 3 px; >= 1.
  int neighbour_radius_px = 3;
  /// Default 1.15; > 1.
  double depth_jump = 1.15;
  /// Sigma (pixels) of the Gaussian blur of the image's gradient magnitude, so that the score
  /// changes smoothly with a misalignment of a few pixels. Default 2; > 0.
  double edge_blur_sigma_px = 2.0;
  /// Perturbations tried, each with both signs about / along each axis. Rotations in degrees
  /// (about x, y, z), translations in metres (along x, y). Each non-empty, values > 0.
  std::vector<double> rotation_steps_deg = {0.25, 0.5, 1.0};
  std::vector<double> translation_steps_m = {0.03, 0.06, 0.12};
  /// Rounds of the greedy search: each round adds the best single-axis step to the
  /// perturbation found so far, while the score improves. Default 3; >= 1.
  int search_rounds = 3;
  /// Fewer depth-edge points than this: not checked (AlignmentCheck::checked false). > 0.
  int min_edge_points = 300;
  /// A calibration looks wrong when the best perturbation scores at least this many times
  /// the given one. Default 1.07; > 1.
  double warn_gain = 1.07;

  /// Error naming the first field out of range.
  Status Validate() const;
};

struct AlignmentCheck {
  /// False when the scan had fewer than min_edge_points depth-edge points (too sparse or
  /// too flat to judge); the other fields but edge_points are then left at their defaults.
  bool checked = false;
  int edge_points = 0;
  /// Mean edge strength (in [0, 1]) at the depth-edge points, given calibration.
  double score = 0;
  /// The score divided by the image's mean edge strength (> 1: the depth edges land on image
  /// edges more than random pixels do).
  double lift = 0;
  /// Best perturbed score / score (>= 1) and that perturbation, applied to the points in the
  /// camera frame as p' = R p + t: R as a rotation vector (axis times angle, degrees, camera
  /// axes), t in metres. Both zero when nothing scored better.
  double gain = 1;
  Eigen::Vector3d best_rotation_deg = Eigen::Vector3d::Zero();
  Eigen::Vector3d best_translation_m = Eigen::Vector3d::Zero();
  /// checked && gain >= warn_gain.
  bool looks_wrong = false;

  /// E.g. "rotating the scan by -0.50 degrees about the camera's y axis"; a composite motion
  /// names the rotation vector and the translation. Empty when nothing scored better.
  std::string BestPerturbationText() const;
};

/// Scores the alignment of `points` (their X, Y, Z in the camera frame; points without finite
/// X, Y, Z or with Z <= 0 are skipped) with `image` (CV_8UC1 grey, or CV_8UC3 in any channel
/// order: its mean over the channels is used). `camera` projects camera-frame points to the
/// image's pixels. Errors: an empty image or one of another type, invalid options.
Result<AlignmentCheck> CheckLidarAlignment(const cv::Mat& image, const CameraIntrinsics& camera,
                                           const std::vector<LidarPoint>& points,
                                           const AlignmentOptions& options = {});

}  // namespace dlf::calib
