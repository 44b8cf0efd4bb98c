#include <dlf/densify/densify.h>

#include <dlf/core/nearest_fill.h>

#include <opencv2/imgproc.hpp>
#include <opencv2/ximgproc.hpp>

#include <algorithm>
#include <array>
#include <chrono>
#include <cmath>
#include <limits>

namespace dlf::densify {
namespace {

using Clock = std::chrono::steady_clock;

double MsSince(Clock::time_point t0) {
  return std::chrono::duration<double, std::milli>(Clock::now() - t0).count();
}

// A point rounded to its pixel, with the weight the interpolation gives it.
struct PixelPoint {
  int x, y;
  float d;
  float weight;
};

Status CheckImage(const cv::Mat& rgb) {
  if (rgb.empty()) return Status::Error("densify: the guide image is empty");
  if (rgb.type() != CV_8UC3)
    return Status::Error("densify: the guide image must be CV_8UC3 (8-bit RGB), got type " +
                         std::to_string(rgb.type()));
  return Status::Ok();
}

// Per-pixel step cost 1 + w * |grad I| / 255 (Sobel magnitude of the grey image, scaled to
// a grey-level difference per pixel).
cv::Mat StepCost(const cv::Mat& rgb, float edge_weight) {
  cv::Mat grey, gx, gy, mag;
  cv::cvtColor(rgb, grey, cv::COLOR_RGB2GRAY);
  cv::Sobel(grey, gx, CV_32F, 1, 0, 3, 0.25);
  cv::Sobel(grey, gy, CV_32F, 0, 1, 3, 0.25);
  cv::magnitude(gx, gy, mag);
  cv::Mat cost;
  mag.convertTo(cost, CV_32F, edge_weight / 255.0, 1.0);
  return cost;
}

// Fills every pixel with the value of the Euclidean nearest point.
// (Without any point: all zeros.)
cv::Mat EuclideanNearestFill(const std::vector<PixelPoint>& pts, int h, int w) {
  cv::Mat seed(h, w, CV_8UC1, cv::Scalar(0));
  cv::Mat value(h, w, CV_32FC1, cv::Scalar(0));
  for (const auto& p : pts) {
    seed.at<uchar>(p.y, p.x) = 1;
    value.at<float>(p.y, p.x) = p.d;
  }
  FillFromNearestKept(seed, &value);
  return value;
}

cv::Mat ToBgr(const cv::Mat& rgb) {
  cv::Mat bgr;
  cv::cvtColor(rgb, bgr, cv::COLOR_RGB2BGR);
  return bgr;
}

// OpenCV's EdgeAwareInterpolator stores match indices as short and refuses (throws) 32767 or
// more matches. Denser input is thinned to kEpicMaxMatches points by an even stride over the
// row-major point list (every k-th point in image order), which keeps the density uniform.
constexpr size_t kEpicMaxMatches = 30000;

std::vector<PixelPoint> ThinForEpic(const std::vector<PixelPoint>& pts) {
  if (pts.size() <= kEpicMaxMatches) return pts;
  std::vector<PixelPoint> sorted = pts;
  std::sort(sorted.begin(), sorted.end(), [](const PixelPoint& a, const PixelPoint& b) {
    return a.y != b.y ? a.y < b.y : a.x < b.x;
  });
  std::vector<PixelPoint> out;
  out.reserve(kEpicMaxMatches);
  for (size_t i = 0; i < kEpicMaxMatches; ++i)
    out.push_back(sorted[i * sorted.size() / kEpicMaxMatches]);
  return out;
}

cv::Mat DensifyEpic(const cv::Mat& rgb, const std::vector<PixelPoint>& all_pts,
                    const DensifyOptions& o) {
  const std::vector<PixelPoint> pts = ThinForEpic(all_pts);
  // The interpolator returns an all-zero field when any match target lies outside the image,
  // so the disparity is encoded as the horizontal displacement scale * d with the largest
  // scale <= 1 that keeps every target inside (x + scale * d < W); the affine fits commute
  // with this linear encoding, and the result is divided by the scale.
  const int w = rgb.cols;
  double scale = 1.0;
  for (const auto& p : pts) scale = std::min(scale, 0.98 * (w - 0.5 - p.x) / p.d);
  std::vector<cv::Point2f> from, to;
  from.reserve(pts.size());
  to.reserve(pts.size());
  for (const auto& p : pts) {
    from.emplace_back(float(p.x), float(p.y));
    to.emplace_back(float(p.x + scale * p.d), float(p.y));
  }
  auto epic = cv::ximgproc::createEdgeAwareInterpolator();
  epic->setK(std::min<int>(o.epic_k, static_cast<int>(pts.size())));
  epic->setSigma(o.epic_sigma);
  epic->setLambda(o.epic_lambda);
  epic->setUsePostProcessing(o.epic_post_processing);
  epic->setFGSLambda(o.epic_fgs_lambda);
  epic->setFGSSigma(o.epic_fgs_sigma);
  const cv::Mat bgr = ToBgr(rgb);
  cv::Mat dense;
  epic->interpolate(bgr, from, bgr, to, dense);
  std::vector<cv::Mat> ch;
  cv::split(dense, ch);
  return ch[0] * (1.0 / scale);
}

// The solver on a sparse target converges slowly (values decay towards 0 far from the
// points within the iteration budget), so it starts from the geodesic fill: that fill is the
// target everywhere, with confidence `fbs_fill_confidence` * geodesic confidence off the points.
cv::Mat DensifyBilateralSolver(const cv::Mat& rgb, const std::vector<PixelPoint>& pts,
                               const DensifyOptions& o, const cv::Mat& geodesic_fill,
                               const cv::Mat& geodesic_confidence) {
  cv::Mat src = geodesic_fill.clone();
  cv::Mat conf = geodesic_confidence * o.fbs_fill_confidence;
  for (const auto& p : pts) {
    src.at<float>(p.y, p.x) = p.d;
    conf.at<float>(p.y, p.x) = p.weight;
  }
  cv::Mat out;
  cv::ximgproc::fastBilateralSolverFilter(ToBgr(rgb), src, conf, out, o.fbs_sigma_spatial,
                                          o.fbs_sigma_luma, o.fbs_sigma_chroma, o.fbs_lambda,
                                          o.fbs_iterations);
  return out;
}

cv::Mat DensifyDomainTransformNc(const cv::Mat& rgb, const std::vector<PixelPoint>& pts,
                                 const DensifyOptions& o, const cv::Mat& geodesic_fill) {
  cv::Mat num(rgb.size(), CV_32FC1, cv::Scalar(0)), den(rgb.size(), CV_32FC1, cv::Scalar(0));
  for (const auto& p : pts) {
    num.at<float>(p.y, p.x) = p.d * p.weight;
    den.at<float>(p.y, p.x) = p.weight;
  }
  auto dt = cv::ximgproc::createDTFilter(ToBgr(rgb), o.dt_sigma_spatial, o.dt_sigma_color,
                                         cv::ximgproc::DTF_NC, o.dt_iterations);
  cv::Mat fnum, fden;
  dt->filter(num, fnum);
  dt->filter(den, fden);
  cv::Mat out(rgb.size(), CV_32FC1);
  for (int r = 0; r < out.rows; ++r)
    for (int c = 0; c < out.cols; ++c) {
      const float dd = fden.at<float>(r, c);
      out.at<float>(r, c) = dd > 1e-6f ? fnum.at<float>(r, c) / dd : geodesic_fill.at<float>(r, c);
    }
  return out;
}

cv::Mat DensifyNearestJbf(const cv::Mat& rgb, const std::vector<PixelPoint>& pts,
                          const DensifyOptions& o) {
  cv::Mat filled = EuclideanNearestFill(pts, rgb.rows, rgb.cols);
  cv::Mat guide;
  cv::cvtColor(rgb, guide, cv::COLOR_RGB2GRAY);
  guide.convertTo(guide, CV_32F);
  cv::Mat out;
  cv::ximgproc::jointBilateralFilter(guide, filled, out, o.jbf_diameter, o.jbf_sigma_color,
                                     o.jbf_sigma_space);
  return out;
}

// Rounds the points to pixels with a z-buffer (the nearest, largest disparity wins per pixel),
// counting the rejected ones in `diag`. Errors: no usable point.
Result<std::vector<LidarPoint>> RoundToPixels(const std::vector<LidarPoint>& points, int w, int h,
                                              DensifyDiagnostics* diag) {
  cv::Mat index(h, w, CV_32SC1, cv::Scalar(-1));
  std::vector<LidarPoint> kept;
  kept.reserve(points.size());
  for (const auto& p : points) {
    if (!std::isfinite(p.d) || p.d <= 0 || !std::isfinite(p.x) || !std::isfinite(p.y)) {
      ++diag->rejected_invalid;
      continue;
    }
    const long c = std::lround(p.x), r = std::lround(p.y);
    if (c < 0 || c >= w || r < 0 || r >= h) {
      ++diag->rejected_outside;
      continue;
    }
    int& slot = index.at<int>(int(r), int(c));
    if (slot >= 0) {
      ++diag->merged_duplicates;
      if (kept[slot].d < p.d) kept[slot].d = p.d;
      continue;
    }
    slot = static_cast<int>(kept.size());
    LidarPoint q = p;
    q.x = float(c);
    q.y = float(r);
    kept.push_back(q);
  }
  if (kept.empty())
    return Status::Error("densify: no usable LiDAR point: " + std::to_string(diag->input_points) +
                         " given, " + std::to_string(diag->rejected_outside) + " outside the " +
                         std::to_string(w) + "x" + std::to_string(h) + " image, " +
                         std::to_string(diag->rejected_invalid) +
                         " with non-finite or non-positive disparity");
  return kept;
}

// The points the densifier uses: see-through points (options.see_through) dropped or, for the
// weighted methods with kDownWeight, down-weighted; marked in res->see_through_mask.
std::vector<PixelPoint> UsablePoints(const std::vector<LidarPoint>& kept, int w, int h,
                                     const DensifyOptions& options, DensifyResult* res) {
  auto& diag = res->diagnostics;
  std::vector<bool> flags(kept.size(), false);
  if (options.see_through.enabled) flags = DetectSeeThrough(kept, w, h, options.see_through);
  res->see_through_mask = cv::Mat(h, w, CV_8UC1, cv::Scalar(0));
  const bool weighted = options.method == DensifyMethod::kBilateralSolver ||
                        options.method == DensifyMethod::kDomainTransformNc;
  const bool down_weight = options.see_through.action == SeeThroughAction::kDownWeight && weighted;
  std::vector<PixelPoint> used;
  used.reserve(kept.size());
  for (size_t i = 0; i < kept.size(); ++i) {
    const int x = int(kept[i].x), y = int(kept[i].y);
    if (flags[i]) {
      ++diag.see_through;
      res->see_through_mask.at<uchar>(y, x) = 255;
      if (!down_weight) continue;
    }
    used.push_back({x, y, kept[i].d, flags[i] ? options.see_through.down_weight : 1.0f});
  }
  if (used.empty()) {
    // Every point was flagged (only possible with odd options): keep them all rather than fail.
    for (size_t i = 0; i < kept.size(); ++i)
      used.push_back({int(kept[i].x), int(kept[i].y), kept[i].d, 1.0f});
    diag.fallback = "every point was flagged as see-through; used them all";
  }
  diag.used_points = static_cast<int>(used.size());
  return used;
}

// Geodesic distance to the nearest seed (the fully weighted points) and the nearest seed's
// disparity everywhere (kGeodesicNearest, hole filling); the confidence exp(-distance / scale)
// goes to `confidence`.
cv::Mat GeodesicFill(const cv::Mat& rgb, const std::vector<PixelPoint>& used,
                     const DensifyOptions& options, cv::Mat* confidence) {
  const int h = rgb.rows, w = rgb.cols;
  cv::Mat seeds(h, w, CV_8UC1, cv::Scalar(0));
  for (const auto& p : used)
    if (p.weight >= 1.0f || used.size() == 1) seeds.at<uchar>(p.y, p.x) = 255;
  if (cv::countNonZero(seeds) == 0)
    for (const auto& p : used) seeds.at<uchar>(p.y, p.x) = 255;
  cv::Mat nearest;
  const cv::Mat geo = GeodesicDistance(rgb, seeds, options.geodesic_edge_weight, &nearest);
  cv::Mat seed_value(h, w, CV_32FC1, cv::Scalar(0));
  for (const auto& p : used) seed_value.at<float>(p.y, p.x) = p.d;
  cv::Mat geo_fill(h, w, CV_32FC1);
  for (int r = 0; r < h; ++r)
    for (int c = 0; c < w; ++c) {
      const int n = nearest.at<int>(r, c);
      geo_fill.at<float>(r, c) = seed_value.at<float>(n / w, n % w);
    }
  *confidence = cv::Mat(h, w, CV_32FC1);
  const float inv_scale = 1.0f / options.confidence_scale;
  for (int r = 0; r < h; ++r)
    for (int c = 0; c < w; ++c)
      confidence->at<float>(r, c) = std::exp(-geo.at<float>(r, c) * inv_scale);
  return geo_fill;
}

Result<DensifyResult> DensifyPoints(const cv::Mat& rgb, const std::vector<LidarPoint>& points,
                                    const DensifyOptions& options) {
  const auto t0 = Clock::now();
  DLF_RETURN_IF_ERROR(options.Validate());
  DLF_RETURN_IF_ERROR(CheckImage(rgb));
  const int h = rgb.rows, w = rgb.cols;
  DensifyResult res;
  auto& diag = res.diagnostics;
  diag.input_points = static_cast<int>(points.size());
  if (points.empty()) return Status::Error("densify: no LiDAR points given");
  DLF_ASSIGN_OR_RETURN(const std::vector<LidarPoint> kept, RoundToPixels(points, w, h, &diag));
  const std::vector<PixelPoint> used = UsablePoints(kept, w, h, options, &res);
  const cv::Mat geo_fill = GeodesicFill(rgb, used, options, &res.confidence);

  DensifyMethod method = options.method;
  if (used.size() < 3 && method != DensifyMethod::kNearestJointBilateral &&
      method != DensifyMethod::kGeodesicNearest) {
    diag.fallback = DensifyMethodName(method) + ": " + std::to_string(used.size()) +
                    " usable point(s) < 3, used geonn";
    method = DensifyMethod::kGeodesicNearest;
  }
  switch (method) {
    case DensifyMethod::kEpic:
      res.disparity = DensifyEpic(rgb, used, options);
      break;
    case DensifyMethod::kBilateralSolver:
      res.disparity = DensifyBilateralSolver(rgb, used, options, geo_fill, res.confidence);
      break;
    case DensifyMethod::kDomainTransformNc:
      res.disparity = DensifyDomainTransformNc(rgb, used, options, geo_fill);
      break;
    case DensifyMethod::kNearestJointBilateral:
      res.disparity = DensifyNearestJbf(rgb, used, options);
      break;
    case DensifyMethod::kGeodesicNearest:
      res.disparity = geo_fill;
      break;
  }
  // Guarantee a finite output: any non-finite value from a filter gets the geodesic fill.
  for (int r = 0; r < h; ++r)
    for (int c = 0; c < w; ++c) {
      float& d = res.disparity.at<float>(r, c);
      if (!std::isfinite(d)) d = geo_fill.at<float>(r, c);
    }
  diag.time_ms = MsSince(t0);
  return res;
}

}  // namespace

Result<DensifyMethod> ParseDensifyMethod(const std::string& name) {
  if (name == "epic") return DensifyMethod::kEpic;
  if (name == "fbs") return DensifyMethod::kBilateralSolver;
  if (name == "dtnc") return DensifyMethod::kDomainTransformNc;
  if (name == "nnjbf") return DensifyMethod::kNearestJointBilateral;
  if (name == "geonn") return DensifyMethod::kGeodesicNearest;
  return Status::Error("unknown densification method '" + name +
                       "' (expected epic, fbs, dtnc, nnjbf or geonn)");
}

std::string DensifyMethodName(DensifyMethod method) {
  switch (method) {
    case DensifyMethod::kEpic:
      return "epic";
    case DensifyMethod::kBilateralSolver:
      return "fbs";
    case DensifyMethod::kDomainTransformNc:
      return "dtnc";
    case DensifyMethod::kNearestJointBilateral:
      return "nnjbf";
    case DensifyMethod::kGeodesicNearest:
      return "geonn";
  }
  return "?";
}

Status SeeThroughOptions::Validate() const {
  if (radius < 1 || radius > 64)
    return Status::Error("see_through.radius must be in [1, 64], got " + std::to_string(radius));
  if (!(relative_margin >= 0) || !std::isfinite(relative_margin))
    return Status::Error("see_through.relative_margin must be finite and >= 0");
  if (!(absolute_margin_px >= 0) || !std::isfinite(absolute_margin_px))
    return Status::Error("see_through.absolute_margin_px must be finite and >= 0");
  if (min_quadrants < 1 || min_quadrants > 4)
    return Status::Error("see_through.min_quadrants must be in [1, 4], got " +
                         std::to_string(min_quadrants));
  if (!(down_weight > 0 && down_weight <= 1))
    return Status::Error("see_through.down_weight must be in (0, 1]");
  return Status::Ok();
}

Status DensifyOptions::Validate() const {
  auto bad = [](const std::string& what) { return Status::Error("densify options: " + what); };
  if (epic_k < 1) return bad("epic_k must be >= 1");
  if (!(epic_sigma > 0)) return bad("epic_sigma must be > 0");
  if (!(epic_lambda >= 0 && epic_lambda <= 1000)) return bad("epic_lambda must be in [0, 1000]");
  if (!(epic_fgs_lambda > 0) || !(epic_fgs_sigma > 0))
    return bad("epic_fgs_lambda and epic_fgs_sigma must be > 0");
  if (!(fbs_sigma_spatial > 0) || !(fbs_sigma_luma > 0) || !(fbs_sigma_chroma > 0))
    return bad("fbs sigmas must be > 0");
  if (!(fbs_lambda > 0)) return bad("fbs_lambda must be > 0");
  if (fbs_iterations < 1) return bad("fbs_iterations must be >= 1");
  if (!(fbs_fill_confidence >= 0 && fbs_fill_confidence <= 1))
    return bad("fbs_fill_confidence must be in [0, 1]");
  if (!(dt_sigma_spatial > 0) || !(dt_sigma_color > 0)) return bad("dt sigmas must be > 0");
  if (dt_iterations < 1) return bad("dt_iterations must be >= 1");
  if (jbf_diameter < 1 || jbf_diameter % 2 == 0) return bad("jbf_diameter must be odd and >= 1");
  if (!(jbf_sigma_color > 0) || !(jbf_sigma_space > 0)) return bad("jbf sigmas must be > 0");
  if (!(geodesic_edge_weight >= 0) || !std::isfinite(geodesic_edge_weight))
    return bad("geodesic_edge_weight must be finite and >= 0");
  if (!(confidence_scale > 0) || !std::isfinite(confidence_scale))
    return bad("confidence_scale must be finite and > 0");
  return see_through.Validate().WithContext("densify options");
}

Result<cv::Mat> NearestFill(const cv::Mat& sparse_raster) {
  if (sparse_raster.empty() || sparse_raster.type() != CV_32FC1)
    return Status::Error("NearestFill: the sparse raster must be a non-empty CV_32FC1 map");
  std::vector<PixelPoint> pts;
  for (int r = 0; r < sparse_raster.rows; ++r)
    for (int c = 0; c < sparse_raster.cols; ++c) {
      const float d = sparse_raster.at<float>(r, c);
      if (std::isfinite(d) && d > 0) pts.push_back({c, r, d, 1.0f});
    }
  if (pts.empty()) return cv::Mat(sparse_raster.size(), CV_32FC1, cv::Scalar(0.0f));
  return EuclideanNearestFill(pts, sparse_raster.rows, sparse_raster.cols);
}

std::vector<bool> DetectSeeThrough(const std::vector<LidarPoint>& points, int width, int height,
                                   const SeeThroughOptions& o) {
  std::vector<bool> flags(points.size(), false);
  if (points.empty() || width <= 0 || height <= 0) return flags;
  // Raster of the largest disparity per pixel (0 = none).
  cv::Mat raster(height, width, CV_32FC1, cv::Scalar(0));
  for (const auto& p : points) {
    const long c = std::lround(p.x), r = std::lround(p.y);
    if (c < 0 || c >= width || r < 0 || r >= height) continue;
    float& v = raster.at<float>(int(r), int(c));
    v = std::max(v, p.d);
  }
  const int rad = o.radius;
  for (size_t i = 0; i < points.size(); ++i) {
    const auto& p = points[i];
    const long pc = std::lround(p.x), pr = std::lround(p.y);
    if (pc < 0 || pc >= width || pr < 0 || pr >= height) continue;
    const float thresh = p.d * (1.0f + o.relative_margin) + o.absolute_margin_px;
    std::array<bool, 4> quad{false, false, false, false};
    for (int dy = -rad; dy <= rad; ++dy) {
      const int r = int(pr) + dy;
      if (r < 0 || r >= height) continue;
      const float* row = raster.ptr<float>(r);
      for (int dx = -rad; dx <= rad; ++dx) {
        if (dx == 0 && dy == 0) continue;
        const int c = int(pc) + dx;
        if (c < 0 || c >= width) continue;
        if (row[c] > thresh) quad[(dx >= 0 ? 1 : 0) + (dy >= 0 ? 2 : 0)] = true;
      }
    }
    const int n = int(quad[0]) + int(quad[1]) + int(quad[2]) + int(quad[3]);
    flags[i] = n >= o.min_quadrants;
  }
  return flags;
}

cv::Mat GeodesicDistance(const cv::Mat& rgb, const cv::Mat& seeds, float edge_weight,
                         cv::Mat* nearest, int passes) {
  DLF_CHECK(rgb.type() == CV_8UC3 && seeds.type() == CV_8UC1 && rgb.size() == seeds.size());
  const int h = rgb.rows, w = rgb.cols;
  const cv::Mat cost = StepCost(rgb, edge_weight);
  cv::Mat dist(h, w, CV_32FC1, cv::Scalar(std::numeric_limits<float>::infinity()));
  cv::Mat near(h, w, CV_32SC1, cv::Scalar(0));
  for (int r = 0; r < h; ++r)
    for (int c = 0; c < w; ++c)
      if (seeds.at<uchar>(r, c)) {
        dist.at<float>(r, c) = 0;
        near.at<int>(r, c) = r * w + c;
      }
  constexpr float kDiag = 1.41421356f;
  auto relax = [&](int r, int c, int nr, int nc, float len) {
    if (nr < 0 || nr >= h || nc < 0 || nc >= w) return;
    const float cand =
        dist.at<float>(nr, nc) + len * 0.5f * (cost.at<float>(r, c) + cost.at<float>(nr, nc));
    if (cand < dist.at<float>(r, c)) {
      dist.at<float>(r, c) = cand;
      near.at<int>(r, c) = near.at<int>(nr, nc);
    }
  };
  for (int pass = 0; pass < passes; ++pass) {
    for (int r = 0; r < h; ++r)
      for (int c = 0; c < w; ++c) {
        relax(r, c, r - 1, c - 1, kDiag);
        relax(r, c, r - 1, c, 1.0f);
        relax(r, c, r - 1, c + 1, kDiag);
        relax(r, c, r, c - 1, 1.0f);
      }
    for (int r = h - 1; r >= 0; --r)
      for (int c = w - 1; c >= 0; --c) {
        relax(r, c, r + 1, c + 1, kDiag);
        relax(r, c, r + 1, c, 1.0f);
        relax(r, c, r + 1, c - 1, kDiag);
        relax(r, c, r, c + 1, 1.0f);
      }
  }
  if (nearest) *nearest = near;
  return dist;
}

Result<DensifyResult> Densify(const cv::Mat& rgb, const SparseDepth& sparse,
                              const DensifyOptions& options) {
  DLF_RETURN_IF_ERROR(CheckImage(rgb));
  if (sparse.width != rgb.cols || sparse.height != rgb.rows)
    return Status::Error("densify: the LiDAR points belong to a " + std::to_string(sparse.width) +
                         "x" + std::to_string(sparse.height) + " image but the guide image is " +
                         std::to_string(rgb.cols) + "x" + std::to_string(rgb.rows));
  return DensifyPoints(rgb, sparse.points, options);
}

Result<DensifyResult> Densify(const cv::Mat& rgb, const cv::Mat& sparse_raster,
                              const DensifyOptions& options) {
  DLF_RETURN_IF_ERROR(CheckImage(rgb));
  if (sparse_raster.type() != CV_32FC1)
    return Status::Error("densify: the sparse LiDAR raster must be CV_32FC1, got type " +
                         std::to_string(sparse_raster.type()));
  if (sparse_raster.size() != rgb.size())
    return Status::Error("densify: the sparse LiDAR raster is " +
                         std::to_string(sparse_raster.cols) + "x" +
                         std::to_string(sparse_raster.rows) + " but the guide image is " +
                         std::to_string(rgb.cols) + "x" + std::to_string(rgb.rows));
  return DensifyPoints(rgb, SparseDepth::FromRaster(sparse_raster).points, options);
}

Result<cv::Mat> LidarScaleCorrection(const cv::Mat& disparity, const SparseDepth& lidar,
                                     double sigma_px) {
  if (disparity.empty() || disparity.type() != CV_32FC1)
    return Status::Error("LidarScaleCorrection: the disparity must be a non-empty CV_32FC1 map");
  if (!(sigma_px >= 0) || !std::isfinite(sigma_px))
    return Status::Error("LidarScaleCorrection: sigma_px must be >= 0");
  const int w = disparity.cols, h = disparity.rows;
  cv::Mat num(h, w, CV_32FC1, cv::Scalar(0)), den(h, w, CV_32FC1, cv::Scalar(0));
  std::vector<float> logs;
  for (const LidarPoint& p : lidar.points) {
    const int c = static_cast<int>(std::lround(p.x)), r = static_cast<int>(std::lround(p.y));
    if (c < 0 || r < 0 || c >= w || r >= h || !(p.d > 0) || !std::isfinite(p.d)) continue;
    const float e = disparity.at<float>(r, c);
    if (!(e > 0) || !std::isfinite(e)) continue;
    const float lr = std::log(std::clamp(p.d / e, 0.25f, 4.0f));
    num.at<float>(r, c) += lr;
    den.at<float>(r, c) += 1.0f;
    logs.push_back(lr);
  }
  cv::Mat scale(h, w, CV_32FC1, cv::Scalar(1.0f));
  if (logs.size() < 3) return scale;
  std::nth_element(logs.begin(), logs.begin() + logs.size() / 2, logs.end());
  const float median = logs[logs.size() / 2];
  const double sigma =
      sigma_px > 0 ? sigma_px
                   : std::max(2.0, std::sqrt(static_cast<double>(w) * h / logs.size()) / 3.0);
  cv::GaussianBlur(num, num, cv::Size(0, 0), sigma, sigma, cv::BORDER_CONSTANT);
  cv::GaussianBlur(den, den, cv::Size(0, 0), sigma, sigma, cv::BORDER_CONSTANT);
  // One point's peak after the blur is 1 / (2 pi sigma^2).
  const float floor = static_cast<float>(1e-3 / (2 * 3.14159265358979 * sigma * sigma));
  for (int r = 0; r < h; ++r)
    for (int c = 0; c < w; ++c) {
      const float d = den.at<float>(r, c);
      scale.at<float>(r, c) = std::exp(d > floor ? num.at<float>(r, c) / d : median);
    }
  return scale;
}

}  // namespace dlf::densify
