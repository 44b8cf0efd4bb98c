// Pictures of flow, disparity, errors and LiDAR points, and side-by-side panels.
//
// Every function returns a new CV_8UC3 image in R, G, B order (the project's image convention),
// of the size of its input; invalid (NaN) pixels are black unless stated otherwise. Only
// WritePanel touches files: it converts R, G, B to OpenCV's B, G, R before encoding.
#pragma once

#include <dlf/core/status.h>
#include <dlf/core/types.h>

#include <opencv2/core.hpp>

#include <string>
#include <vector>

namespace dlf {

/// The KITTI devkit's flow colour coding (io_flow.h, writeFalseColors): for a valid pixel
/// (u and v finite), hue = atan2(v, u) / (2 pi) wrapped into [0, 1), saturation =
/// clamp(8 * |flow| / max_flow, 0, 1), value 1, converted with the devkit's HSV formula (chroma
/// = saturation, no lightness offset: zero flow is black, |flow| >= max_flow / 8 is fully
/// saturated), then each channel = (uint8) trunc(255 * c). Hue 0 (flow to the right) is red,
/// flow down (+v) is yellow-green (hue 0.25).
/// max_flow (px): when <= 1, the devkit's rule is applied: max(largest valid |flow|, 1).
/// u, v: CV_32FC1 of one size.
cv::Mat FlowToColorKitti(const cv::Mat& u, const cv::Mat& v, float max_flow = -1.0f);

/// The Middlebury colour wheel (Baker et al.): 55 hues in six ramps (red-yellow 15,
/// yellow-green 6, green-cyan 4, cyan-blue 11, blue-magenta 13, magenta-red 6). The flow is
/// divided by max_flow; its angle atan2(-v, -u) / pi picks a position on the wheel (linear
/// interpolation between neighbouring hues); radius r <= 1 blends towards white
/// (1 - r * (1 - colour)), r > 1 darkens the colour by 0.75. Zero flow is white.
/// max_flow (px): when <= 0, the largest valid |flow| (1 if that is 0).
cv::Mat FlowToColorMiddlebury(const cv::Mat& u, const cv::Mat& v, float max_flow = -1.0f);

/// The KITTI devkit's disparity colour map (io_disp.h, writeFalseColors): 8 nodes
/// black, blue, red, magenta, green, cyan, yellow, white, with segment widths 114, 185, 114,
/// 174, 114, 185, 114 (of 1000) starting at each node; value = clamp(d / max_disp, 0, 1) is
/// linearly interpolated between neighbouring nodes in float (as the devkit) and truncated to
/// uint8. 0 and invalid pixels are black, d >= max_disp is white (blue 254 or 255: float rounding
/// of the last segment). max_disp (px): when <= 1, max(largest valid d, 1) (the devkit's rule).
/// disparity: CV_32FC1.
cv::Mat DisparityToColorKitti(const cv::Mat& disparity, float max_disp = -1.0f);

/// The colour of one normalised value t in [0, 1] of the map above (R, G, B).
cv::Vec3b KittiDisparityColor(float t);

/// The devkit's 10-bin log colour table (log_colormap.h) for a normalised error
/// n = min(err / 3, 20 * err / |gt|): bins [0, 1/16), [1/16, 1/8), ... [8, 16), [16, inf),
/// blue (good) to red (bad); n >= 1 means an outlier. NaN maps to the last bin.
cv::Vec3b KittiErrorColor(float normalized_error);

/// KITTI disparity error map (io_disp.h errorImage with log colours): for every pixel (x, y) with
/// 1 <= x < width-1, 1 <= y < height-1 where gt_occ is valid, the colour of
/// n = min(|d_est - d_gt| / 3, 20 |d_est - d_gt| / |d_gt|) fills its 3x3 neighbourhood
/// (raster order, later pixels overwrite); the colour is halved (truncated) where gt_noc is
/// invalid (occluded). Other pixels stay black. gt_noc may be empty (nothing is halved).
/// A NaN estimate gets the worst bin. All CV_32FC1 of one size.
cv::Mat DisparityErrorImage(const cv::Mat& estimate, const cv::Mat& gt_occ,
                            const cv::Mat& gt_noc = cv::Mat());

/// KITTI flow error map (io_flow.h errorImage with log colours): as DisparityErrorImage with
/// the end-point error and |gt flow|; a pixel is valid when both components are finite.
cv::Mat FlowErrorImage(const cv::Mat& u_est, const cv::Mat& v_est, const cv::Mat& u_occ,
                       const cv::Mat& v_occ, const cv::Mat& u_noc = cv::Mat(),
                       const cv::Mat& v_noc = cv::Mat());

/// KITTI scene-flow error map (evaluate_scene_flow.cpp): the largest of the three normalised
/// errors (d0, d1, flow) at pixels where the occ flow ground truth is valid; halved where the
/// noc flow ground truth is invalid. `gt_noc` may be empty (nothing is halved). Needs all four
/// planes of `estimate` and `gt_occ`.
cv::Mat SceneFlowErrorImage(const SceneFlow& estimate, const SceneFlow& gt_occ,
                            const SceneFlow& gt_noc = SceneFlow());

/// Draws LiDAR points over an image: each point at (round(x), round(y)) as a filled disc of
/// `radius` px, coloured with KittiDisparityColor(d / max_disparity). `image`: CV_8UC3 R, G, B
/// or CV_8UC1 grey (replicated); returns a new R, G, B image. max_disparity <= 0: the largest d
/// of the points. Points outside the image are skipped.
cv::Mat DrawLidarPoints(const cv::Mat& image, const SparseDepth& points,
                        float max_disparity = -1.0f, int radius = 1);

/// The key to FlowToColorKitti and DisparityToColorKitti for a panel, width x height (R, G,
/// B, dark grey background): on the left a disc whose pixel at offset (dx, dy) from its
/// centre has the colour of the flow (dx, dy) * (max_flow / 8) / radius, so its rim shows
/// |flow| = max_flow / 8, where the coding saturates, in every direction (flow to the right
/// red, down yellow-green), labelled with that magnitude; on the right a horizontal bar of
/// KittiDisparityColor from 0 to max_disparity px with ticks at 0, 1/2 and 1 labelled in px.
/// Both maxima must be > 0; width >= 2 * height, height >= 40 (else a black image).
cv::Mat PanelLegend(int width, int height, float max_flow, float max_disparity);

/// The key to KittiErrorColor (the error pictures), width x height (R, G, B, dark grey
/// background): its ten colours as boxes, left to right, each labelled with the lower bound of
/// its normalised error min(err / 3 px, err / (5 % of |gt|)); 1 is the KITTI outlier threshold,
/// so the blue boxes are inliers and the yellow to red ones outliers; from 600 px wide a caption
/// on the left says so. height >= 16 and width >= 200, else a black image of that size.
cv::Mat ErrorColourKey(int width, int height);

/// `picture` (CV_8UC3) with `key` (CV_8UC3, resized to the picture's width keeping its height)
/// below it: the standalone pictures carry their colour key.
cv::Mat WithKeyBelow(const cv::Mat& picture, const cv::Mat& key);

/// One tile of a panel.
struct PanelTile {
  std::string label;  ///< drawn in a band above the image (may be empty)
  cv::Mat image;      ///< CV_8UC3 R, G, B or CV_8UC1 grey; empty = black tile
};

struct PanelOptions {
  int columns = 2;          ///< tiles per row. Default 2. Must be >= 1.
  int tile_width = 0;       ///< px; 0 = width of the first non-empty tile. Must be >= 0.
  int tile_height = 0;      ///< px; 0 = keep each row's first tile's aspect. Must be >= 0.
  int label_height = 22;    ///< px of the label band above each tile. Default 22. Must be >= 0.
  int gap = 4;              ///< px between tiles. Default 4. Must be >= 0.
  double font_scale = 0.5;  ///< cv::putText scale (Hershey simplex). Default 0.5. Must be > 0.
  Status Validate() const;
};

/// A grid of labelled tiles (row-major), every tile resized to one size (tile_width x tile_height,
/// defaulting to the first non-empty tile's size), on a dark grey background; labels in white.
/// Errors: no tiles, all tiles empty, a tile that is not 8-bit with 1 or 3 channels, bad options.
Result<cv::Mat> MakePanel(const std::vector<PanelTile>& tiles, const PanelOptions& options = {});

/// Writes an R, G, B image (e.g. a panel) as PNG atomically: converts to B, G, R, then
/// WriteImageAtomically. Errors name the path.
Status WritePanel(const std::string& path, const cv::Mat& rgb);

}  // namespace dlf
