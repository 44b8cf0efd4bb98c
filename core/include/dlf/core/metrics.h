// Scene-flow evaluation with the KITTI 2015 definitions (ARCHITECTURE.md section 8).
//
// Metrics (all on frame t's pixel grid, the KITTI convention; NaN = invalid in memory):
//   D1  disparity d0 at t          error |d0_est - d0_gt|            (px)
//   D2  disparity d1 at t+1        error |d1_est - d1_gt|            (px; the devkit compares the
//                                  estimated d1 with disp_occ_1 / disp_noc_1, both on frame t's
//                                  grid)
//   Fl  optical flow               error ||(u, v)_est - (u, v)_gt||  (end-point error, px)
//   SF  scene flow                 outlier in D1 or D2 or Fl, over pixels where the d0, d1 AND
//                                  flow ground truths are all valid; its EPE is the 4D norm
//                                  sqrt(du^2 + dv^2 + dd0^2 + dd1^2) ("SF-EPE").
// Outlier (KITTI): error > 3 px AND error / |ground truth| > 5 % (|gt| is the disparity, or the
// length of the ground-truth flow vector). Outlier percentages are 100 * outliers / pixels with
// the counts SUMMED OVER FRAMES before dividing (not a mean of per-frame percentages).
// Regions: bg (obj_map == 0), fg (obj_map > 0), all. Without an object map only "all" is counted.
// Ground-truth sets: "occ" (disp_occ_*, flow_occ: all pixels) and "noc" (non-occluded only).
// Density: 100 * (GT-valid pixels where the ORIGINAL, not interpolated, estimate is valid) /
// (GT-valid pixels). For SF the devkit takes the validity of the d0 estimate for this count;
// so do we.
//
// Sparse evaluation at LiDAR points: the same errors sampled at the pixels of a point list,
// plus 3D metrics: SF-EPE-3D (mean norm of the 3D motion error, metres) and SF-3D (outlier:
// error > 0.3 m AND > 10 % of the ground-truth 3D motion length).
#pragma once

#include <dlf/core/camera.h>
#include <dlf/core/dataset.h>
#include <dlf/core/status.h>
#include <dlf/core/types.h>

#include <opencv2/core.hpp>

#include <array>
#include <cstdint>
#include <optional>
#include <string>
#include <vector>

namespace dlf {

// ---------------------------------------------------------------------------------------------
// Outlier rule

/// An error is an outlier when it exceeds BOTH thresholds:
///   error > abs_threshold  AND  error / gt_magnitude > rel_threshold,
/// evaluated in double precision (the relative test as a division, as in the devkit).
/// An error exactly at a threshold is NOT an outlier (3.0 px; 5.0 px at a GT of 100 px).
/// gt_magnitude 0 with error > abs_threshold is an outlier. A NaN error (no estimate) is an
/// outlier.
struct OutlierRule {
  double abs_threshold =
      3.0;  ///< absolute threshold, px (KITTI) or m (3D). Default 3. Must be >= 0.
  double rel_threshold =
      0.05;  ///< relative threshold, fraction of |gt|. Default 0.05. Must be >= 0.

  bool IsOutlier(double error, double gt_magnitude) const;
  /// Fails when a threshold is negative or not finite.
  Status Validate() const;
};

/// KITTI 2015 pixel rule: > 3 px and > 5 %.
inline constexpr OutlierRule kKittiOutlierRule{3.0, 0.05};
/// 3D scene-flow rule: > 0.3 m and > 10 % of the ground-truth motion length.
inline constexpr OutlierRule kSceneFlow3dOutlierRule{0.3, 0.10};
/// Depth range of the 3D outputs and metrics (m): KITTI's evaluation range. Points farther
/// away carry disparities below ~1 px at KITTI's focal length and baseline, where a 1/256 px
/// quantisation step is metres of depth.
inline constexpr double kDefaultMaxDepthM = 80.0;

// ---------------------------------------------------------------------------------------------
// The devkit's background interpolation

/// KITTI devkit background interpolation of a disparity map (io_disp.h, interpolateBackground).
/// Input and output CV_32FC1 in px; a pixel is invalid when it is NaN, +-Inf or negative.
/// 1. Row pass, every row on its own: each run of invalid pixels with a valid pixel on both sides
///    is filled with the SMALLER of those two disparities (the farther, "background" surface);
///    invalid pixels left of the row's first valid pixel take that pixel's value, invalid pixels
///    right of the row's last valid pixel take that pixel's value. A row with no valid pixel is
///    left alone, so after this pass each row is entirely valid or entirely invalid.
/// 2. Column pass: in every column, pixels above the first valid pixel take its value and pixels
///    below the last valid pixel take its value (this fills empty rows at the top and bottom).
/// Empty rows BETWEEN valid rows stay invalid (NaN), as in the devkit; an all-invalid map stays
/// all NaN. Valid input pixels are never changed; invalid input pixels come out either filled or
/// NaN.
cv::Mat InterpolateDisparityBackground(const cv::Mat& disparity);

/// KITTI devkit background interpolation of a flow field (io_flow.h, interpolateBackground): the
/// same passes as InterpolateDisparityBackground, where a pixel is valid when u and v are both
/// finite, and a run between two valid pixels takes the componentwise minimum:
/// u = min(u_left, u_right), v = min(v_left, v_right). u, v: CV_32FC1 of one size, px.
void InterpolateFlowBackground(const cv::Mat& u, const cv::Mat& v, cv::Mat* u_out, cv::Mat* v_out);

/// Applies the two functions above to a SceneFlow: (u, v) together, d0 and d1 separately.
/// Empty planes stay empty.
SceneFlow InterpolateBackground(const SceneFlow& estimate);

// ---------------------------------------------------------------------------------------------
// Per-frame counts (the accumulators)

enum class Metric : int { kD1 = 0, kD2 = 1, kFl = 2, kSF = 3 };
enum class Region : int { kBackground = 0, kForeground = 1, kAll = 2 };
inline constexpr int kNumMetrics = 4;
inline constexpr int kNumRegions = 3;
/// "D1", "D2", "Fl", "SF".
const char* MetricName(Metric m);
/// "bg", "fg", "all".
const char* RegionName(Region r);

/// Counts of one metric in one region (one frame, or summed over frames).
struct ErrorCounts {
  int64_t outliers = 0;      ///< outliers among `pixels`
  int64_t pixels = 0;        ///< pixels with valid ground truth (every one is scored)
  int64_t outliers_est = 0;  ///< outliers among `pixels_est`
  int64_t pixels_est = 0;    ///< subset of `pixels` where the original estimate is valid
  double epe_sum = 0;        ///< sum of errors (px, or m for 3D) over `epe_pixels`
  int64_t epe_pixels = 0;    ///< subset of `pixels` whose scored estimate is finite

  ErrorCounts& operator+=(const ErrorCounts& o);
  /// 100 * outliers / pixels; NaN when pixels == 0.
  double OutlierPercent() const;
  /// 100 * outliers_est / pixels_est; NaN when pixels_est == 0.
  double OutlierPercentEst() const;
  /// 100 * pixels_est / pixels; NaN when pixels == 0.
  double DensityPercent() const;
  /// epe_sum / epe_pixels; NaN when epe_pixels == 0.
  double Epe() const;
};

/// One metric over the three regions.
struct MetricCounts {
  bool evaluated = false;              ///< estimate and ground truth were both present
  int64_t frames = 0;                  ///< frames that contributed
  int64_t frames_with_object_map = 0;  ///< of those, frames with an object map (bg/fg counted)
  std::array<ErrorCounts, kNumRegions> region{};

  const ErrorCounts& operator[](Region r) const { return region[static_cast<int>(r)]; }
  ErrorCounts& operator[](Region r) { return region[static_cast<int>(r)]; }
  /// bg / fg are meaningful only when every contributing frame had an object map.
  bool has_regions() const { return evaluated && frames > 0 && frames_with_object_map == frames; }
  MetricCounts& operator+=(const MetricCounts& o);
};

/// All four metrics of one frame against one ground-truth set (or summed over frames).
struct FrameCounts {
  std::array<MetricCounts, kNumMetrics> metric{};

  const MetricCounts& operator[](Metric m) const { return metric[static_cast<int>(m)]; }
  MetricCounts& operator[](Metric m) { return metric[static_cast<int>(m)]; }
  FrameCounts& operator+=(const FrameCounts& o);
};

/// Scores one frame against one ground-truth set.
///  - `original`: the estimate as produced (decides pixels_est / density);
///  - `scored`: the values compared with the ground truth (= original, or
///  InterpolateBackground(original));
///    it must have the same planes (empty or not) as `original`;
///  - `gt`: ground truth, NaN = invalid; a plane may be empty (file absent);
///  - `obj_map`: CV_8UC1, 0 = background, or empty.
/// A metric is evaluated when its estimate planes and ground-truth planes are non-empty:
/// D1 needs d0, D2 needs d1, Fl needs u and v, SF needs all four. A scored estimate that is NaN
/// (or a negative disparity) at a GT-valid pixel counts as an outlier and is left out of the EPE.
/// Errors (nothing is counted): a plane that is not CV_32FC1, planes or obj_map of different sizes
/// (the message names the plane and both sizes), `original`/`scored` with different planes.
Result<FrameCounts> CountFrameErrors(const SceneFlow& original, const SceneFlow& scored,
                                     const SceneFlow& gt, const cv::Mat& obj_map,
                                     const OutlierRule& rule = kKittiOutlierRule);

// ---------------------------------------------------------------------------------------------
// Dense evaluation over frames

struct EvaluationOptions {
  /// Fill invalid estimate pixels with the devkit's background interpolation before scoring
  /// (KITTI-style evaluation). Default true. When false, a missing (NaN) estimate is an outlier.
  /// Pixels the interpolation cannot fill (empty interior rows, an empty map) count as outliers;
  /// the devkit instead compares its internal placeholders (-1 px, zero flow) there.
  bool interpolate_background = true;
  /// Outlier thresholds. Default: KITTI (3 px, 5 %).
  OutlierRule rule = kKittiOutlierRule;
  /// Depth range of the 3D metrics (m), see CountSparseErrors. Default 80. Must be > 0.
  double max_depth_m = kDefaultMaxDepthM;
  Status Validate() const;
};

/// Counts of one frame.
struct FrameEvaluation {
  std::string id;                  ///< frame id, e.g. "000046"
  FrameCounts occ;                 ///< against GroundTruth::occ
  std::optional<FrameCounts> noc;  ///< against GroundTruth::noc, when present
};

/// Sums of a whole evaluation plus the per-frame counts.
struct EvaluationReport {
  bool interpolate_background = true;
  std::vector<FrameEvaluation> frames;
  FrameCounts occ;                 ///< summed over frames
  std::optional<FrameCounts> noc;  ///< summed; present only when every frame had noc ground truth
};

/// Accumulates frames: per-frame counts are kept and summed.
class SceneFlowEvaluator {
 public:
  explicit SceneFlowEvaluator(EvaluationOptions options = {});
  const EvaluationOptions& options() const { return options_; }

  /// Scores `estimate` (planes may be empty = not estimated) against `gt` (occ, and noc when
  /// present, with gt.obj_map). Interpolates the estimate first when the option is on.
  /// On error (see CountFrameErrors; messages are prefixed with "frame <id>") nothing is added.
  Status AddFrame(const std::string& id, const SceneFlow& estimate, const GroundTruth& gt);

  int num_frames() const { return static_cast<int>(frames_.size()); }
  EvaluationReport Report() const;

 private:
  EvaluationOptions options_;
  std::vector<FrameEvaluation> frames_;
};

// ---------------------------------------------------------------------------------------------
// Sparse evaluation at LiDAR points

/// Counts at LiDAR points (one frame, or summed). Indexed by Metric for D1, D2, Fl, SF (pixel
/// rule, EPE in px; SF's EPE is the 4D norm) plus the 3D scene-flow metric.
struct SparseCounts {
  int64_t points = 0;          ///< points given
  int64_t points_outside = 0;  ///< of those, outside the image (skipped)
  std::array<ErrorCounts, kNumMetrics> metric{};
  ErrorCounts sf3d;  ///< SF-3D outliers (> 0.3 m and > 10 %) and SF-EPE-3D (m)

  const ErrorCounts& operator[](Metric m) const { return metric[static_cast<int>(m)]; }
  SparseCounts& operator+=(const SparseCounts& o);
};

/// Scores `scored` (the estimate, possibly interpolated) at each point's pixel
/// (round(x), round(y)); `original` decides the *_est counts as in CountFrameErrors. Every point
/// counts (two points on one pixel count twice). Per metric the pixel is used when its ground
/// truth is valid (SF and SF-3D: d0, d1, u, v all valid; SF-3D also needs GT d0, d1 > 0).
/// 3D: P0 = BackProject(c, r, d0), P1 = BackProject(c + u, r + v, d1) at the integer pixel
/// (c, r), for estimate and ground truth; motion = P1 - P0; error = ||motion_est - motion_gt|| (m).
/// An estimate with NaN values or a disparity <= 0 there is an SF-3D outlier, left out of the EPE.
/// Depth range: a point whose ground-truth depth at t or t+1 exceeds max_depth_m is left out of
/// SF-3D; an estimate deeper than max_depth_m at t or t+1 counts like an invalid one.
/// All four planes of estimate and ground truth must be present. Errors as in CountFrameErrors,
/// plus a points image size (SparseDepth::width/height) that differs from the planes.
Result<SparseCounts> CountSparseErrors(const SceneFlow& original, const SceneFlow& scored,
                                       const SceneFlow& gt, const SparseDepth& points,
                                       const CameraIntrinsics& camera,
                                       const OutlierRule& rule = kKittiOutlierRule,
                                       const OutlierRule& rule_3d = kSceneFlow3dOutlierRule,
                                       double max_depth_m = kDefaultMaxDepthM);

// ---------------------------------------------------------------------------------------------
// Agreement of an estimate with its own LiDAR input (no ground truth needed)

/// How many of the LiDAR points an estimated disparity map disagrees with.
struct LidarAgreement {
  int64_t points = 0;       ///< points inside the image with a finite disparity > 0
  int64_t disagreeing = 0;  ///< of those, where the estimate is an outlier against the point
  /// 100 * disagreeing / points; NaN without points.
  double Percent() const;
};

/// Scores `disparity` (CV_32FC1, pixels, NaN = no estimate) at each point's pixel (round(x),
/// round(y)) against the point's own disparity: an outlier by `rule` (KITTI: > 3 px and > 5 %
/// of the point's disparity), or a NaN estimate, disagrees. Points outside the image or without
/// a finite disparity > 0 are not counted. Tells whether an estimate honours the LiDAR it was
/// given: the points are its input, not ground truth, so their own noise counts too.
/// Errors: a disparity that is not CV_32FC1 or whose size is not the points' image size.
Result<LidarAgreement> CountLidarAgreement(const cv::Mat& disparity, const SparseDepth& points,
                                           const OutlierRule& rule = kKittiOutlierRule);

}  // namespace dlf
