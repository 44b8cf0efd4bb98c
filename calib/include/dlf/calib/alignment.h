// Does a LiDAR scan line up with its image? A check of the LiDAR -> camera calibration, for
// warning users about a wrong rig (it does not calibrate).
//
// Idea (edge alignment): where the LiDAR's depth jumps (a point whose nearest neighbour in some
// direction is much farther: the near side of an occluding contour), the image has an edge, if
// the calibration is right. The check scores the image-edge strength at the depth-edge points'
// projections, then searches small rigid motions of the points about the camera (greedily,
// single-axis steps of rotation about x, y, z and translation along x, y) for one that scores
// better. A right calibration scores about as well as its best perturbation; a wrong one lets
// some perturbation score better than the search finds in noise. A ring scan's depth edges
// lie along its rings and tell horizontal errors; a second test scores its contours between
// rings (GapCheck) for vertical ones. One frame or several frames of a drive pooled. What it
// finds and misses on real frames: docs/robustness.md, "Calibration check"; the defaults'
// measurements: docs/defaults.md.
//
// Conventions (camera.h): camera frame x right, y down, z forward, metres; pixel (x, y) =
// (column, row), integer values at pixel centres.
#pragma once

#include <dlf/core/camera.h>
#include <dlf/core/status.h>
#include <dlf/core/types.h>

#include <Eigen/Core>
#include <opencv2/core.hpp>

#include <memory>
#include <string>
#include <vector>

namespace dlf::calib {

struct AlignmentOptions {
  /// A point is on a depth edge when its nearest neighbour in one of the four directions
  /// (left, right, up, down; the first of this many pixel steps that has a point, in a band of
  /// +-1 px across) is more than `depth_jump` times farther. Default 8 px; >= 1.
  int neighbour_radius_px = 8;
  /// Up and down, only this many steps (at most neighbour_radius_px), so that the depth edges
  /// of a ring scan are those along its rings, not jumps across the gap between two rings
  /// (why: docs/defaults.md, "Calibration check"). Default 2 px; >= 1.
  int vertical_radius_px = 2;
  /// Gap contours: a point with no point within vertical_radius_px above (below) whose next
  /// point above (below), within this many pixel steps, is more than depth_jump times
  /// farther. The contour lies between the two, so it is scored by the strongest horizontal
  /// image edge on the segment between their projections: a vertical misalignment larger
  /// than the gap between two rings moves it off that edge (why: docs/defaults.md,
  /// "Calibration check"). Only from a ring scan: more than half of the points have a
  /// neighbour left or right within vertical_radius_px and none above or below. Default 8 px;
  /// 0 or at most vertical_radius_px: none.
  int gap_radius_px = 8;
  /// Default 1.15; > 1.
  double depth_jump = 1.15;
  /// Sigma (pixels) of the Gaussian blur of the image's gradient planes, so that the score
  /// changes smoothly with a misalignment of a few pixels. Default 2; > 0.
  double edge_blur_sigma_px = 2.0;
  /// Perturbations tried, each with both signs about / along each axis. Rotations in degrees
  /// (about x, y, z), translations in metres (along x, y). Each non-empty, values > 0.
  std::vector<double> rotation_steps_deg = {0.25, 0.5, 1.0};
  std::vector<double> translation_steps_m = {0.03, 0.06, 0.12};
  /// Rounds of the greedy search: each round adds the best single-axis step to the
  /// perturbation found so far, while the score improves. Default 3; >= 1.
  int search_rounds = 3;
  /// Fewer depth-edge points than this (all frames together): the depth-edge test does not
  /// run (AlignmentCheck::edges_checked false); the same minimum for the gap contours'
  /// test (GapCheck::checked). Default 200; > 0.
  int min_edge_points = 200;
  /// A calibration looks wrong when the best perturbation scores at least
  /// max(warn_gain, 1 + noise_gain / sqrt(edge points)) times the given one: the search finds
  /// some gain in noise alone, more with fewer points. Defaults 1.03 and 2.5 (why:
  /// docs/defaults.md); warn_gain > 1, noise_gain >= 0.
  double warn_gain = 1.03;
  double noise_gain = 2.5;
  /// The same rule for the gap contours' own test (GapCheck), with its own constants (a
  /// contour is scored by the best edge on a segment, so its search finds more in noise).
  /// Defaults 1.15 and 4.0 (why: docs/defaults.md); gap_warn_gain > 1, gap_noise_gain >= 0.
  double gap_warn_gain = 1.15;
  double gap_noise_gain = 4.0;

  /// Error naming the first field out of range.
  Status Validate() const;
};

/// The check's second test, of the gap contours of a ring scan (AlignmentOptions::
/// gap_radius_px), with its own search over the motions a vertical misalignment makes
/// (rotations about x and z, moves along y) and its own threshold (gap_warn_gain,
/// gap_noise_gain): it sees vertical misalignments that the depth-edge points along the rings
/// do not. Fields as AlignmentCheck's of the same name.
struct GapCheck {
  /// False when there were fewer than min_edge_points gap contours (always for a scan that is
  /// not a ring scan); the fields but contours are then left at their defaults.
  bool checked = false;
  int contours = 0;
  double gain = 1;
  Eigen::Vector3d best_rotation_deg = Eigen::Vector3d::Zero();
  Eigen::Vector3d best_translation_m = Eigen::Vector3d::Zero();
  double warn_threshold = 0;
  bool looks_wrong = false;
};

struct AlignmentCheck {
  /// True when either test ran (edges_checked or gaps.checked); false when the scan (all
  /// frames' scans, pooled) had too few depth-edge points and gap contours to judge.
  bool checked = false;
  /// The depth-edge test ran: at least min_edge_points depth-edge points. The fields from
  /// score to warn_threshold are its results, left at their defaults when it did not run.
  bool edges_checked = false;
  int edge_points = 0;
  /// Frames that had depth-edge points or gap contours (1 or 0 for a one-frame check).
  int frames = 0;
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
  /// The gain that counts as wrong for this many edge points (AlignmentOptions::warn_gain).
  double warn_threshold = 0;
  /// Either test says wrong: edges_checked && gain >= warn_threshold, or gaps.looks_wrong.
  bool looks_wrong = false;
  /// The gap-contour test.
  GapCheck gaps;
  /// The gap test decided: it warned and the depth-edge test did not, or both did and its
  /// gain is the larger multiple of its threshold.
  bool GapsDecide() const;

  /// The better-scoring perturbation of the test that decides (GapsDecide), e.g. "rotating the
  /// scan by -0.50 degrees about the camera's y axis"; a composite motion names the rotation
  /// vector and the translation. Empty when nothing scored better.
  std::string BestPerturbationText() const;
};

/// Frames of one calibration collected one at a time for a pooled check (what a mapping
/// pipeline has: one frame per call). Keeps each frame's depth-edge points, gap contours and
/// its image's three gradient planes (3 floats per pixel), not the scan. Copies share
/// the frames added before the copy.
class AlignmentPool {
 public:
  explicit AlignmentPool(const AlignmentOptions& options = {});
  ~AlignmentPool();
  AlignmentPool(const AlignmentPool&);
  AlignmentPool& operator=(const AlignmentPool&);

  /// Adds one frame (as the one-frame CheckLidarAlignment's arguments). Errors: as that
  /// check's (the image, the camera, invalid options); nothing is added then.
  Status Add(const cv::Mat& image, const CameraIntrinsics& camera,
             const std::vector<LidarPoint>& points);
  /// Adds the frames of `other` (shared, not copied), as they were prepared with its options.
  void Merge(const AlignmentPool& other);
  /// Frames added (with or without depth-edge points).
  int frames() const { return static_cast<int>(frames_.size()); }
  /// The check of every frame added so far, pooled. Errors: invalid options.
  Result<AlignmentCheck> Check() const;

 private:
  struct Frame;
  AlignmentOptions options_;
  std::vector<std::shared_ptr<const Frame>> frames_;
};

/// One frame of a pooled check: as the arguments of the one-frame CheckLidarAlignment.
struct AlignmentFrame {
  cv::Mat image;
  CameraIntrinsics camera;
  std::vector<LidarPoint> points;
};

/// Scores the alignment of `points` (their X, Y, Z in the camera frame; points without finite
/// X, Y, Z or with Z <= 0 are skipped) with `image` (CV_8UC1 grey, or CV_8UC3 in any channel
/// order: its mean over the channels is used). `camera` projects camera-frame points to the
/// image's pixels. Errors: an empty image or one of another type, invalid options.
Result<AlignmentCheck> CheckLidarAlignment(const cv::Mat& image, const CameraIntrinsics& camera,
                                           const std::vector<LidarPoint>& points,
                                           const AlignmentOptions& options = {});

/// The same check pooled over frames that share one calibration (a drive): the depth-edge
/// points of every frame are scored together on their own frame's image, and one perturbation
/// is searched for all. Many frames tell smaller errors than one (docs/robustness.md). Errors:
/// as the one-frame check, naming the frame's index.
Result<AlignmentCheck> CheckLidarAlignment(const std::vector<AlignmentFrame>& frames,
                                           const AlignmentOptions& options = {});

}  // namespace dlf::calib
