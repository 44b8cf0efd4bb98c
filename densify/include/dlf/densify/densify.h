// Edge-preserving densification of sparse LiDAR disparity, guided by the image of the same
// time step (ARCHITECTURE.md section 6).
//
// Input: an RGB image (CV_8UC3, R, G, B order, H x W) and sparse LiDAR of the same frame,
// either as a SparseDepth (points (x, y, d) in pixels, pixel-centre convention) or as a sparse
// raster (CV_32FC1 H x W disparity in pixels, 0 or NaN = no point).
// Output: a dense disparity map (CV_32FC1 H x W, pixels, finite everywhere) and a per-pixel
// confidence (CV_32FC1 H x W in [0, 1]; 1 at an input point, falling with the edge-aware
// geodesic distance to the nearest kept point), plus diagnostics.
//
// Points are rounded to the nearest pixel; points outside the image, with non-finite or
// non-positive disparity are dropped and counted. When several points fall on one pixel the
// closest (largest disparity) wins (z-buffer).
//
// "See-through" points: the LiDAR sits above and behind the camera, so it sees background
// surfaces that the camera cannot see behind a foreground object; projected into the image
// those background points lie inside the foreground region. DetectSeeThrough() flags a point
// when, in a window around it, clearly closer points lie in at least `min_quadrants` of the
// four quadrants (the point is surrounded by a closer surface). Flagged points are dropped
// (or down-weighted for the methods that take weights).
#pragma once

#include <dlf/core/status.h>
#include <dlf/core/types.h>

#include <opencv2/core.hpp>

#include <string>
#include <vector>

namespace dlf::densify {

/// The densification algorithm.
enum class DensifyMethod {
  /// Edge-aware geodesic interpolation with locally-weighted affine fits (EpicFlow manner),
  /// OpenCV ximgproc::EdgeAwareInterpolator fed with disparity as horizontal displacements.
  kEpic,
  /// Fast bilateral solver (ximgproc::fastBilateralSolverFilter) with per-point confidence,
  /// started from the kGeodesicNearest fill (see fbs_fill_confidence). Prints OpenCV's
  /// "#iterations" lines to stdout.
  kBilateralSolver,
  /// Normalised convolution with the domain-transform filter (ximgproc DTFilter, DTF_NC)
  /// applied to (disparity * weight) and weight; pixels with no support get the geodesic
  /// nearest value.
  kDomainTransformNc,
  /// Euclidean nearest-point fill followed by a joint bilateral filter guided by the image.
  kNearestJointBilateral,
  /// Value of the geodesically nearest point (edge-aware Voronoi fill); the cheapest method.
  kGeodesicNearest,
};

/// Parses "epic", "fbs", "dtnc", "nnjbf", "geonn" (case-sensitive).
Result<DensifyMethod> ParseDensifyMethod(const std::string& name);
/// The short name accepted by ParseDensifyMethod.
std::string DensifyMethodName(DensifyMethod method);

/// What to do with points flagged as seeing through foreground objects.
enum class SeeThroughAction { kDrop, kDownWeight };

struct SeeThroughOptions {
  /// Run the detector (default true).
  bool enabled = true;
  /// Half size of the square search window in pixels (default 6). Larger windows catch
  /// see-through points deeper inside an object but cost time (O(points * radius^2)).
  int radius = 6;
  /// A neighbour q counts as "closer" than p when d_q > d_p * (1 + relative_margin) +
  /// absolute_margin_px. Defaults 0.15 and 1.0 px.
  float relative_margin = 0.15f;
  float absolute_margin_px = 1.0f;
  /// Number of window quadrants (1..4) that must hold a closer point (default 3).
  int min_quadrants = 3;
  /// kDrop (default) removes flagged points; kDownWeight multiplies their weight by
  /// `down_weight` for kBilateralSolver and kDomainTransformNc (other methods drop them).
  SeeThroughAction action = SeeThroughAction::kDrop;
  /// Weight factor in (0, 1] for kDownWeight (default 0.05).
  float down_weight = 0.05f;

  Status Validate() const;
};

struct DensifyOptions {
  DensifyMethod method = DensifyMethod::kEpic;

  // --- kEpic (EdgeAwareInterpolator) ---
  /// Nearest points used per local affine fit (default 128; fewer = faster, noisier).
  /// OpenCV's interpolator takes fewer than 32767 matches: input with more than 30000 points
  /// (e.g. a dense LiDAR or a ground-truth map used as LiDAR) is thinned to 30000 by an even
  /// stride in image order before the fit (docs/defaults.md).
  int epic_k = 128;
  /// Weight fall-off of the local fit (default 0.05, OpenCV's default).
  float epic_sigma = 0.05f;
  /// Edge weight in the geodesic distance, 0..1000 (default 999, OpenCV's default).
  float epic_lambda = 999.0f;
  /// Fast-global-smoother post-processing (blurs depth edges). OpenCV's default is on; the
  /// default here is false (docs/defaults.md).
  bool epic_post_processing = false;
  float epic_fgs_lambda = 500.0f;  ///< FGS lambda when post-processing is on
  float epic_fgs_sigma = 1.5f;     ///< FGS sigma when post-processing is on

  // --- kBilateralSolver ---
  double fbs_sigma_spatial = 8.0;  ///< pixels (default 8)
  double fbs_sigma_luma = 8.0;     ///< grey levels 0..255 (default 8)
  double fbs_sigma_chroma = 8.0;   ///< chroma levels (default 8)
  /// Smoothness weight of OpenCV's solver, relative to the confidences (default 0.1; the
  /// paper's 128 is on another scale: with it the solver smears the disparity across edges,
  /// docs/defaults.md).
  double fbs_lambda = 0.1;
  int fbs_iterations = 25;          ///< PCG iterations (default 25)
  /// The solver starts from the geodesic-nearest fill, trusted with this factor times the
  /// geodesic confidence off the points (points: 1, or the see-through down-weight), because
  /// on the bare sparse target it does not converge in its iteration budget. In [0, 1],
  /// default 0.05 (docs/defaults.md).
  float fbs_fill_confidence = 0.05f;

  // --- kDomainTransformNc ---
  double dt_sigma_spatial = 40.0;  ///< pixels (default 40)
  double dt_sigma_color = 20.0;    ///< grey levels 0..255 (default 20)
  int dt_iterations = 3;           ///< filter passes (default 3)

  // --- kNearestJointBilateral ---
  int jbf_diameter = 9;           ///< filter window in pixels (odd, default 9)
  double jbf_sigma_color = 12.0;  ///< grey levels (default 12)
  double jbf_sigma_space = 4.0;   ///< pixels (default 4)

  // --- geodesic distance (confidence, kGeodesicNearest, hole filling) ---
  /// Cost of one pixel step = step length * (1 + geodesic_edge_weight * |grad I| / 255),
  /// with |grad I| the Sobel magnitude of the grey image (default 20).
  float geodesic_edge_weight = 20.0f;
  /// confidence = exp(-geodesic distance / confidence_scale) (default 8, in step-cost units;
  /// for a flat image that is pixels).
  float confidence_scale = 8.0f;

  SeeThroughOptions see_through;

  Status Validate() const;
};

struct DensifyDiagnostics {
  int input_points = 0;       ///< points given
  int rejected_invalid = 0;   ///< non-finite or <= 0 disparity
  int rejected_outside = 0;   ///< outside the image
  int merged_duplicates = 0;  ///< dropped by the per-pixel z-buffer
  int see_through = 0;        ///< flagged by the see-through detector
  int used_points = 0;        ///< points that drove the interpolation
  /// Non-empty when a documented fallback was taken (e.g. "epic: 2 points < 3, used geonn").
  std::string fallback;
  double time_ms = 0;  ///< wall time of Densify()
};

struct DensifyResult {
  cv::Mat disparity;   ///< CV_32FC1 H x W, pixels, finite
  cv::Mat confidence;  ///< CV_32FC1 H x W, [0, 1]
  /// CV_8UC1 H x W: 255 at the pixel of a point flagged as see-through, else 0.
  cv::Mat see_through_mask;
  DensifyDiagnostics diagnostics;
};

/// Densifies `sparse` on `rgb`. Errors: empty or non-CV_8UC3 image; SparseDepth size not the
/// image size; no valid point inside the image (after dropping invalid ones); invalid options.
/// Fallback (documented in diagnostics.fallback): with fewer than 3 usable points kEpic,
/// kBilateralSolver and kDomainTransformNc use kGeodesicNearest (a single point gives a
/// constant map).
Result<DensifyResult> Densify(const cv::Mat& rgb, const SparseDepth& sparse,
                              const DensifyOptions& options = {});
/// As above with a sparse raster (CV_32FC1, image size, 0 or NaN = no point).
Result<DensifyResult> Densify(const cv::Mat& rgb, const cv::Mat& sparse_raster,
                              const DensifyOptions& options = {});

/// Euclidean nearest-point fill of a sparse raster (CV_32FC1; points = finite values > 0):
/// every pixel takes the value of its nearest point (cv::distanceTransform, 5x5 mask).
/// Without any point the result is all zeros. Errors: empty or not CV_32FC1.
Result<cv::Mat> NearestFill(const cv::Mat& sparse_raster);

/// Flags see-through points; returns one flag per element of `points` (pixel coordinates
/// are rounded; all points are assumed to lie in a width x height image).
std::vector<bool> DetectSeeThrough(const std::vector<LidarPoint>& points, int width, int height,
                                   const SeeThroughOptions& options);

/// Edge-aware geodesic distance from the seed pixels (seeds: CV_8UC1 mask, non-zero = seed)
/// on `rgb` (CV_8UC3), with step costs as in DensifyOptions::geodesic_edge_weight.
/// Returns CV_32FC1 distances; `nearest` (optional) receives CV_32SC1 linear index
/// (row * W + col) of the geodesically nearest seed. Raster-scan approximation (forward and
/// backward 8-neighbour passes, repeated `passes` times).
cv::Mat GeodesicDistance(const cv::Mat& rgb, const cv::Mat& seeds, float edge_weight,
                         cv::Mat* nearest = nullptr, int passes = 2);

/// A smooth multiplicative correction that brings a dense disparity estimate to the LiDAR (an
/// estimate whose error is a smooth bias, e.g. a network's d0 that is a few percent too far):
/// at each point with a valid estimate the log of D_i / disparity(p_i) (ratio clamped to
/// [1/4, 4]) is spread by normalised Gaussian convolution with `sigma_px` (0 = automatic:
/// a third of the mean point spacing sqrt(W H / N), at least 2 px); where the Gaussian weight of
/// the points is below 1e-3 of one point's peak, the median log-ratio is used. Returns
/// CV_32FC1 factors (multiply the disparity by them); all 1 with fewer than 3 usable points.
/// `disparity`: CV_32FC1, NaN or <= 0 = invalid. Errors: empty or not CV_32FC1, sigma_px < 0.
Result<cv::Mat> LidarScaleCorrection(const cv::Mat& disparity, const SparseDepth& lidar,
                                     double sigma_px = 0);

}  // namespace dlf::densify
