// Internal: one level of the refinement's image pyramid and the image operations on it
// (resizing, gradients, occlusion weights, the per-pixel photometric cost of a flow).
#pragma once

#include <dlf/core/types.h>
#include <dlf/refinement/refinement.h>

#include <opencv2/core/utility.hpp>
#include <opencv2/imgproc.hpp>

#include <vector>

namespace dlf::refinement::internal {

// Runs f(r) for every row r in [0, h), the rows spread over OpenCV's worker threads. Only for
// per-pixel loops whose rows are independent (row r writes only row r of its outputs), so that
// the result does not depend on how the rows are split.
template <class F>
void ParallelRows(int h, const F& f) {
  cv::parallel_for_(cv::Range(0, h), [&](const cv::Range& rows) {
    for (int r = rows.start; r < rows.end; ++r) f(r);
  });
}

// Data of one pyramid level.
struct Level {
  int w = 0, h = 0;
  double sx = 1, sy = 1;  // level pixels per full-resolution pixel
  cv::Mat rgb0;           // CV_32FC3 in [0, 1], for edge weights
  cv::Mat grey0, grey1, gx0, gy0, gx1, gy1;
  SceneFlow init;           // full-detail initial estimate at this level (no NaN)
  cv::Mat prior_conf;       // CV_32FC1 in [0, 1]
  cv::Mat d1dense, d1conf;  // NaN-free (nearest-filled); conf 0 where there was none
  bool has_d1 = false;
  cv::Mat d0dense, d0conf;  // NaN allowed in d0dense where d0conf is 0
  bool has_d0 = false;
  std::vector<LidarPoint> lidar0;  // at level coordinates
  cv::Mat init_cost;               // PhotometricCostMap of init's flow; full-resolution level only
  cv::Mat lidar_distance;  // LidarDistanceMap of the frame-t LiDAR; full-resolution level only
};

/// Grey image in [0, 1] (CV_32FC1) of an R, G, B CV_8UC3 image.
cv::Mat ToGrey01(const cv::Mat& rgb);
/// `m` resized to w x h (a copy when the size already matches).
cv::Mat ResizeTo(const cv::Mat& m, int w, int h, int interp = cv::INTER_AREA);
/// Scene flow resized to w x h, u and disparities scaled by the width ratio, v by the height ratio.
SceneFlow ResizeFlow(const SceneFlow& s, int w, int h, int interp);
/// Central-difference gradients (half the Sobel 1-3 kernel), replicated borders.
void Gradients(const cv::Mat& g, cv::Mat* gx, cv::Mat* gy);
/// Per-pixel photometric weight in {0, 1} from the unknowns x = (u, v, d0, d1) per pixel
/// (row-major): 0 when the target leaves the image or another pixel with a d1 larger by more
/// than `margin` (nearer at t+1) lands on the same target pixel.
cv::Mat OcclusionWeights(const std::vector<double>& x, int w, int h, double margin);
/// CV_8UC1 mask, 255 where the CV_32FC1 `m` is NaN or infinite. (cv::compare does not flag
/// NaN: `m != m` is all zero.)
cv::Mat NonFiniteMask(const cv::Mat& m);

// Distance in pixels (CV_32FC1, w x h) from each pixel to the nearest point of `lidar` (d > 0,
// rounded to its pixel); about max(w, h) everywhere when there is none.
cv::Mat LidarDistanceMap(const SparseDepth& lidar, int w, int h);
/// The (2r+1)^2 box mean of `m` (replicated borders) in a new matrix; r = 0 gives a copy.
cv::Mat WindowMean(const cv::Mat& m, int radius);
/// u, v of a rigid-flow candidate with its invalid pixels (NaN in u, v or d1) set to 0, and the
/// mask (255) of those pixels.
cv::Mat FiniteRigidFlow(const SceneFlow& rigid, cv::Mat* u, cv::Mat* v);
/// The level's densified t+1 LiDAR and its confidence sampled (bilinear) at the targets of the
/// flow (u, v); the confidence is 0 outside the image. Needs L.has_d1.
void SampleD1AtTargets(const Level& L, const cv::Mat& u, const cv::Mat& v, cv::Mat* d1,
                       cv::Mat* conf);
/// Sampling maps of the flow's targets, (c + u, r + v), for cv::remap.
void TargetMaps(const cv::Mat& u, const cv::Mat& v, cv::Mat* mx, cv::Mat* my);
/// Per-pixel photometric cost (CV_32FC1) of the flow (u, v) on level L: the energy's robust
/// brightness and gradient-constancy terms without Jacobians. Targets outside I1 cost as much
/// as three residuals at the loss scale.
cv::Mat PhotometricCostMap(const Level& L, const cv::Mat& u, const cv::Mat& v,
                           const RefinementOptions& o);

}  // namespace dlf::refinement::internal
