#include <dlf/core/metrics.h>
#include <dlf/core/util.h>

#include <algorithm>
#include <cmath>
#include <cstdio>
#include <limits>
#include <sstream>

namespace dlf {
namespace {

constexpr double kNaN = std::numeric_limits<double>::quiet_NaN();

inline bool ValidDisp(float d) { return std::isfinite(d) && d >= 0.0f; }
inline bool ValidFlow(float u, float v) { return std::isfinite(u) && std::isfinite(v); }

using dlf::SizeText;

// ---- background interpolation of N planes that share one validity predicate.
// The planes are filled together; `valid(r, c)` tells whether a pixel is valid; a gap takes the
// per-plane minimum of its two neighbours.
template <int N, typename Valid>
void InterpolatePlanes(std::array<cv::Mat*, N> planes, Valid valid) {
  const int rows = planes[0]->rows, cols = planes[0]->cols;
  auto copy_px = [&](int r_dst, int c_dst, int r_src, int c_src) {
    for (cv::Mat* p : planes) p->at<float>(r_dst, c_dst) = p->at<float>(r_src, c_src);
  };
  for (int r = 0; r < rows; ++r) {
    int first = -1, last = -1, prev_valid = -1;
    for (int c = 0; c < cols; ++c) {
      if (!valid(r, c)) continue;
      if (first < 0) first = c;
      if (prev_valid >= 0 && c - prev_valid > 1) {
        // invalid run (prev_valid, c): fill with the smaller neighbour, per plane
        for (cv::Mat* p : planes) {
          const float fill = std::min(p->at<float>(r, prev_valid), p->at<float>(r, c));
          for (int k = prev_valid + 1; k < c; ++k) p->at<float>(r, k) = fill;
        }
      }
      prev_valid = c;
      last = c;
    }
    if (first < 0) continue;
    for (int c = 0; c < first; ++c) copy_px(r, c, r, first);
    for (int c = last + 1; c < cols; ++c) copy_px(r, c, r, last);
  }
  for (int c = 0; c < cols; ++c) {
    int first = -1, last = -1;
    for (int r = 0; r < rows; ++r)
      if (valid(r, c)) {
        first = r;
        break;
      }
    if (first < 0) continue;
    for (int r = rows - 1; r >= 0; --r)
      if (valid(r, c)) {
        last = r;
        break;
      }
    for (int r = 0; r < first; ++r) copy_px(r, c, first, c);
    for (int r = last + 1; r < rows; ++r) copy_px(r, c, last, c);
  }
}

Status CheckPlane(const cv::Mat& m, const std::string& name, const cv::Size& size) {
  if (m.empty()) return Status::Ok();
  if (m.type() != CV_32FC1) return Status::Error(name + " must be CV_32FC1 (float, one channel)");
  if (m.size() != size)
    return Status::Error(name + " is " + SizeText(m) +
                         " (width x height) but the reference plane is " +
                         std::to_string(size.width) + "x" + std::to_string(size.height));
  return Status::Ok();
}

// Finds the size every non-empty plane must share (the first non-empty GT plane, else estimate).
cv::Size ReferenceSize(const SceneFlow& gt, const SceneFlow& est) {
  for (const cv::Mat* m : {&gt.d0, &gt.d1, &gt.u, &gt.v, &est.d0, &est.d1, &est.u, &est.v})
    if (!m->empty()) return m->size();
  return cv::Size(0, 0);
}

Status CheckSceneFlow(const SceneFlow& s, const std::string& what, const cv::Size& size) {
  DLF_RETURN_IF_ERROR(CheckPlane(s.u, what + " u", size));
  DLF_RETURN_IF_ERROR(CheckPlane(s.v, what + " v", size));
  DLF_RETURN_IF_ERROR(CheckPlane(s.d0, what + " d0", size));
  DLF_RETURN_IF_ERROR(CheckPlane(s.d1, what + " d1", size));
  if (s.u.empty() != s.v.empty())
    return Status::Error(what + ": u and v must both be present or both empty");
  return Status::Ok();
}

Status CheckSamePlanes(const SceneFlow& a, const SceneFlow& b) {
  if (a.u.empty() != b.u.empty() || a.v.empty() != b.v.empty() || a.d0.empty() != b.d0.empty() ||
      a.d1.empty() != b.d1.empty())
    return Status::Error("original and scored estimates must have the same planes present");
  return Status::Ok();
}

// Outcome of one metric at one pixel.
struct PixelScore {
  bool outlier = false;
  double error = kNaN;  // NaN when the scored estimate is missing
};

inline PixelScore ScoreDisp(float est, float gt, const OutlierRule& rule) {
  PixelScore s;
  if (ValidDisp(est)) s.error = std::fabs(double(est) - double(gt));
  s.outlier = rule.IsOutlier(s.error, std::fabs(double(gt)));
  return s;
}

inline PixelScore ScoreFlow(float eu, float ev, float gu, float gv, const OutlierRule& rule,
                            double* du, double* dv) {
  PixelScore s;
  *du = kNaN;
  *dv = kNaN;
  if (ValidFlow(eu, ev)) {
    *du = double(eu) - double(gu);
    *dv = double(ev) - double(gv);
    s.error = std::sqrt(*du * *du + *dv * *dv);
  }
  s.outlier = rule.IsOutlier(s.error, std::sqrt(double(gu) * gu + double(gv) * gv));
  return s;
}

inline void Tally(ErrorCounts* c, const PixelScore& s, bool orig_valid) {
  ++c->pixels;
  if (s.outlier) ++c->outliers;
  if (orig_valid) {
    ++c->pixels_est;
    if (s.outlier) ++c->outliers_est;
  }
  if (std::isfinite(s.error)) {
    c->epe_sum += s.error;
    ++c->epe_pixels;
  }
}

inline cv::Vec3d BackProject(double x, double y, double d, const CameraIntrinsics& k) {
  const double z = k.fx * k.baseline / d;
  return {(x - k.cx) * z / k.fx, (y - k.cy) * z / k.fy, z};
}

}  // namespace

// ---------------------------------------------------------------------------------------------

bool OutlierRule::IsOutlier(double error, double gt_magnitude) const {
  if (std::isnan(error)) return true;
  return error > abs_threshold && error / gt_magnitude > rel_threshold;
}

Status OutlierRule::Validate() const {
  if (!std::isfinite(abs_threshold) || abs_threshold < 0)
    return Status::Error("OutlierRule: abs_threshold must be finite and >= 0, got " +
                         std::to_string(abs_threshold));
  if (!std::isfinite(rel_threshold) || rel_threshold < 0)
    return Status::Error("OutlierRule: rel_threshold must be finite and >= 0, got " +
                         std::to_string(rel_threshold));
  return Status::Ok();
}

cv::Mat InterpolateDisparityBackground(const cv::Mat& disparity) {
  DLF_CHECK(disparity.empty() || disparity.type() == CV_32FC1);
  cv::Mat out = disparity.clone();
  if (out.empty()) return out;
  // Invalid pixels become NaN first so that the output marks the unfilled ones uniformly.
  for (int r = 0; r < out.rows; ++r)
    for (int c = 0; c < out.cols; ++c)
      if (!ValidDisp(out.at<float>(r, c))) out.at<float>(r, c) = kInvalid;
  InterpolatePlanes<1>({&out}, [&](int r, int c) { return ValidDisp(out.at<float>(r, c)); });
  return out;
}

void InterpolateFlowBackground(const cv::Mat& u, const cv::Mat& v, cv::Mat* u_out, cv::Mat* v_out) {
  DLF_CHECK(u.type() == CV_32FC1 && v.type() == CV_32FC1 && u.size() == v.size());
  cv::Mat uo = u.clone(), vo = v.clone();
  for (int r = 0; r < uo.rows; ++r)
    for (int c = 0; c < uo.cols; ++c)
      if (!ValidFlow(uo.at<float>(r, c), vo.at<float>(r, c))) {
        uo.at<float>(r, c) = kInvalid;
        vo.at<float>(r, c) = kInvalid;
      }
  InterpolatePlanes<2>(
      {&uo, &vo}, [&](int r, int c) { return ValidFlow(uo.at<float>(r, c), vo.at<float>(r, c)); });
  *u_out = uo;
  *v_out = vo;
}

SceneFlow InterpolateBackground(const SceneFlow& e) {
  SceneFlow out;
  if (!e.u.empty() && !e.v.empty()) InterpolateFlowBackground(e.u, e.v, &out.u, &out.v);
  if (!e.d0.empty()) out.d0 = InterpolateDisparityBackground(e.d0);
  if (!e.d1.empty()) out.d1 = InterpolateDisparityBackground(e.d1);
  return out;
}

const char* MetricName(Metric m) {
  switch (m) {
    case Metric::kD1:
      return "D1";
    case Metric::kD2:
      return "D2";
    case Metric::kFl:
      return "Fl";
    case Metric::kSF:
      return "SF";
  }
  return "?";
}

const char* RegionName(Region r) {
  switch (r) {
    case Region::kBackground:
      return "bg";
    case Region::kForeground:
      return "fg";
    case Region::kAll:
      return "all";
  }
  return "?";
}

ErrorCounts& ErrorCounts::operator+=(const ErrorCounts& o) {
  outliers += o.outliers;
  pixels += o.pixels;
  outliers_est += o.outliers_est;
  pixels_est += o.pixels_est;
  epe_sum += o.epe_sum;
  epe_pixels += o.epe_pixels;
  return *this;
}
double ErrorCounts::OutlierPercent() const {
  return pixels > 0 ? 100.0 * double(outliers) / double(pixels) : kNaN;
}
double ErrorCounts::OutlierPercentEst() const {
  return pixels_est > 0 ? 100.0 * double(outliers_est) / double(pixels_est) : kNaN;
}
double ErrorCounts::DensityPercent() const {
  return pixels > 0 ? 100.0 * double(pixels_est) / double(pixels) : kNaN;
}
double ErrorCounts::Epe() const { return epe_pixels > 0 ? epe_sum / double(epe_pixels) : kNaN; }

MetricCounts& MetricCounts::operator+=(const MetricCounts& o) {
  if (!o.evaluated) return *this;
  evaluated = true;
  frames += o.frames;
  frames_with_object_map += o.frames_with_object_map;
  for (int i = 0; i < kNumRegions; ++i) region[i] += o.region[i];
  return *this;
}

FrameCounts& FrameCounts::operator+=(const FrameCounts& o) {
  for (int i = 0; i < kNumMetrics; ++i) metric[i] += o.metric[i];
  return *this;
}

Result<FrameCounts> CountFrameErrors(const SceneFlow& original, const SceneFlow& scored,
                                     const SceneFlow& gt, const cv::Mat& obj_map,
                                     const OutlierRule& rule) {
  DLF_RETURN_IF_ERROR(rule.Validate());
  const cv::Size size = ReferenceSize(gt, scored);
  DLF_RETURN_IF_ERROR(CheckSceneFlow(gt, "ground truth", size));
  DLF_RETURN_IF_ERROR(CheckSceneFlow(original, "estimate", size));
  DLF_RETURN_IF_ERROR(CheckSceneFlow(scored, "scored estimate", size));
  DLF_RETURN_IF_ERROR(CheckSamePlanes(original, scored));
  if (!obj_map.empty()) {
    if (obj_map.type() != CV_8UC1) return Status::Error("object map must be CV_8UC1");
    if (obj_map.size() != size)
      return Status::Error("object map is " + SizeText(obj_map) +
                           " (width x height) but the planes are " + std::to_string(size.width) +
                           "x" + std::to_string(size.height));
  }

  FrameCounts fc;
  const bool do_d1 = !scored.d0.empty() && !gt.d0.empty();
  const bool do_d2 = !scored.d1.empty() && !gt.d1.empty();
  const bool do_fl = !scored.u.empty() && !gt.u.empty();
  const bool do_sf = do_d1 && do_d2 && do_fl;
  const bool have_obj = !obj_map.empty();
  const bool flags[kNumMetrics] = {do_d1, do_d2, do_fl, do_sf};
  for (int i = 0; i < kNumMetrics; ++i) {
    fc.metric[i].evaluated = flags[i];
    fc.metric[i].frames = flags[i] ? 1 : 0;
    fc.metric[i].frames_with_object_map = (flags[i] && have_obj) ? 1 : 0;
  }

  for (int r = 0; r < size.height; ++r) {
    for (int c = 0; c < size.width; ++c) {
      const int region = have_obj ? (obj_map.at<uint8_t>(r, c) == 0 ? 0 : 1) : -1;
      auto tally = [&](Metric m, const PixelScore& s, bool orig_valid) {
        MetricCounts& mc = fc[m];
        Tally(&mc[Region::kAll], s, orig_valid);
        if (region >= 0) Tally(&mc.region[region], s, orig_valid);
      };
      PixelScore s_d1, s_d2, s_fl;
      bool gt_d0 = false, gt_d1 = false, gt_fl = false;
      double du = kNaN, dv = kNaN;
      if (do_d1 && ValidDisp(gt.d0.at<float>(r, c))) {
        gt_d0 = true;
        s_d1 = ScoreDisp(scored.d0.at<float>(r, c), gt.d0.at<float>(r, c), rule);
        tally(Metric::kD1, s_d1, ValidDisp(original.d0.at<float>(r, c)));
      }
      if (do_d2 && ValidDisp(gt.d1.at<float>(r, c))) {
        gt_d1 = true;
        s_d2 = ScoreDisp(scored.d1.at<float>(r, c), gt.d1.at<float>(r, c), rule);
        tally(Metric::kD2, s_d2, ValidDisp(original.d1.at<float>(r, c)));
      }
      if (do_fl && ValidFlow(gt.u.at<float>(r, c), gt.v.at<float>(r, c))) {
        gt_fl = true;
        s_fl = ScoreFlow(scored.u.at<float>(r, c), scored.v.at<float>(r, c), gt.u.at<float>(r, c),
                         gt.v.at<float>(r, c), rule, &du, &dv);
        tally(Metric::kFl, s_fl, ValidFlow(original.u.at<float>(r, c), original.v.at<float>(r, c)));
      }
      if (do_sf && gt_d0 && gt_d1 && gt_fl) {
        PixelScore s;
        s.outlier = s_d1.outlier || s_d2.outlier || s_fl.outlier;
        s.error = std::sqrt(du * du + dv * dv + s_d1.error * s_d1.error + s_d2.error * s_d2.error);
        // The devkit counts SF density with the validity of the d0 estimate.
        tally(Metric::kSF, s, ValidDisp(original.d0.at<float>(r, c)));
      }
    }
  }
  return fc;
}

Status EvaluationOptions::Validate() const {
  if (!(max_depth_m > 0))
    return Status::Error("EvaluationOptions.max_depth_m must be > 0, got " +
                         std::to_string(max_depth_m));
  return rule.Validate().WithContext("EvaluationOptions.rule");
}

SceneFlowEvaluator::SceneFlowEvaluator(EvaluationOptions options) : options_(options) {}

Status SceneFlowEvaluator::AddFrame(const std::string& id, const SceneFlow& estimate,
                                    const GroundTruth& gt) {
  DLF_RETURN_IF_ERROR(options_.Validate());
  const std::string ctx = "frame " + id;
  // Check shapes before interpolating (interpolation assumes well-formed planes).
  {
    const cv::Size size = ReferenceSize(gt.occ, estimate);
    Status st = CheckSceneFlow(estimate, "estimate", size);
    if (!st.ok()) return st.WithContext(ctx);
  }
  const SceneFlow scored =
      options_.interpolate_background ? InterpolateBackground(estimate) : estimate;
  FrameEvaluation fe;
  fe.id = id;
  Result<FrameCounts> occ = CountFrameErrors(estimate, scored, gt.occ, gt.obj_map, options_.rule);
  if (!occ.ok()) return occ.status().WithContext(ctx + " (occ ground truth)");
  fe.occ = *occ;
  if (gt.noc) {
    Result<FrameCounts> noc =
        CountFrameErrors(estimate, scored, *gt.noc, gt.obj_map, options_.rule);
    if (!noc.ok()) return noc.status().WithContext(ctx + " (noc ground truth)");
    fe.noc = *noc;
  }
  frames_.push_back(std::move(fe));
  return Status::Ok();
}

EvaluationReport SceneFlowEvaluator::Report() const {
  EvaluationReport rep;
  rep.interpolate_background = options_.interpolate_background;
  rep.frames = frames_;
  bool all_noc = !frames_.empty();
  FrameCounts noc;
  for (const FrameEvaluation& f : frames_) {
    rep.occ += f.occ;
    if (f.noc)
      noc += *f.noc;
    else
      all_noc = false;
  }
  if (all_noc) rep.noc = noc;
  return rep;
}

// ---------------------------------------------------------------------------------------------

SparseCounts& SparseCounts::operator+=(const SparseCounts& o) {
  points += o.points;
  points_outside += o.points_outside;
  for (int i = 0; i < kNumMetrics; ++i) metric[i] += o.metric[i];
  sf3d += o.sf3d;
  return *this;
}

Result<SparseCounts> CountSparseErrors(const SceneFlow& original, const SceneFlow& scored,
                                       const SceneFlow& gt, const SparseDepth& points,
                                       const CameraIntrinsics& camera, const OutlierRule& rule,
                                       const OutlierRule& rule_3d, double max_depth_m) {
  DLF_RETURN_IF_ERROR(rule.Validate());
  if (!(max_depth_m > 0))
    return Status::Error("3D evaluation: max_depth_m must be > 0, got " +
                         std::to_string(max_depth_m));
  DLF_RETURN_IF_ERROR(rule_3d.Validate().WithContext("3D rule"));
  DLF_RETURN_IF_ERROR(camera.Validate());
  for (const SceneFlow* s : {&original, &scored, &gt})
    if (s->u.empty() || s->v.empty() || s->d0.empty() || s->d1.empty())
      return Status::Error(
          "sparse evaluation needs all four planes (u, v, d0, d1) of estimate and ground truth");
  const cv::Size size = gt.u.size();
  DLF_RETURN_IF_ERROR(CheckSceneFlow(gt, "ground truth", size));
  DLF_RETURN_IF_ERROR(CheckSceneFlow(original, "estimate", size));
  DLF_RETURN_IF_ERROR(CheckSceneFlow(scored, "scored estimate", size));
  if (points.width != size.width || points.height != size.height)
    return Status::Error("LiDAR points belong to a " + std::to_string(points.width) + "x" +
                         std::to_string(points.height) + " image but the planes are " +
                         std::to_string(size.width) + "x" + std::to_string(size.height));
  // Disparity of a point at max_depth_m: nearer points have larger disparities.
  const double d_min = camera.fx * camera.baseline / max_depth_m;
  SparseCounts sc;
  for (const LidarPoint& p : points.points) {
    ++sc.points;
    if (!std::isfinite(p.x) || !std::isfinite(p.y)) {
      ++sc.points_outside;
      continue;
    }
    const long c = std::lround(p.x), r = std::lround(p.y);
    if (c < 0 || r < 0 || c >= size.width || r >= size.height) {
      ++sc.points_outside;
      continue;
    }
    const int ri = int(r), ci = int(c);
    const float g0 = gt.d0.at<float>(ri, ci), g1 = gt.d1.at<float>(ri, ci);
    const float gu = gt.u.at<float>(ri, ci), gv = gt.v.at<float>(ri, ci);
    const float e0 = scored.d0.at<float>(ri, ci), e1 = scored.d1.at<float>(ri, ci);
    const float eu = scored.u.at<float>(ri, ci), ev = scored.v.at<float>(ri, ci);
    const bool o0 = ValidDisp(original.d0.at<float>(ri, ci)),
               o1 = ValidDisp(original.d1.at<float>(ri, ci));
    const bool of = ValidFlow(original.u.at<float>(ri, ci), original.v.at<float>(ri, ci));
    PixelScore s0, s1, sf;
    double du = kNaN, dv = kNaN;
    const bool v0 = ValidDisp(g0), v1 = ValidDisp(g1), vf = ValidFlow(gu, gv);
    if (v0) Tally(&sc.metric[0], s0 = ScoreDisp(e0, g0, rule), o0);
    if (v1) Tally(&sc.metric[1], s1 = ScoreDisp(e1, g1, rule), o1);
    if (vf) Tally(&sc.metric[2], sf = ScoreFlow(eu, ev, gu, gv, rule, &du, &dv), of);
    if (!(v0 && v1 && vf)) continue;
    PixelScore s;
    s.outlier = s0.outlier || s1.outlier || sf.outlier;
    s.error = std::sqrt(du * du + dv * dv + s0.error * s0.error + s1.error * s1.error);
    Tally(&sc.metric[3], s, o0);
    if (!(g0 > 0 && g1 > 0) || g0 < d_min || g1 < d_min) continue;
    const cv::Vec3d mg =
        BackProject(c + double(gu), r + double(gv), g1, camera) - BackProject(c, r, g0, camera);
    PixelScore s3;
    if (e0 >= d_min && e1 >= d_min && std::isfinite(e0) && std::isfinite(e1) && ValidFlow(eu, ev)) {
      const cv::Vec3d me =
          BackProject(c + double(eu), r + double(ev), e1, camera) - BackProject(c, r, e0, camera);
      s3.error = cv::norm(me - mg);
    }
    s3.outlier = rule_3d.IsOutlier(s3.error, cv::norm(mg));
    Tally(&sc.sf3d, s3, o0 && o1 && of);
  }
  return sc;
}

double LidarAgreement::Percent() const {
  return points > 0 ? 100.0 * static_cast<double>(disagreeing) / static_cast<double>(points) : kNaN;
}

Result<LidarAgreement> CountLidarAgreement(const cv::Mat& disparity, const SparseDepth& points,
                                           const OutlierRule& rule) {
  DLF_RETURN_IF_ERROR(rule.Validate());
  if (disparity.type() != CV_32FC1)
    return Status::Error("LiDAR agreement: the disparity must be CV_32FC1");
  if (points.width != disparity.cols || points.height != disparity.rows)
    return Status::Error("LiDAR agreement: the points belong to a " + std::to_string(points.width) +
                         "x" + std::to_string(points.height) + " image but the disparity is " +
                         std::to_string(disparity.cols) + "x" + std::to_string(disparity.rows));
  LidarAgreement a;
  for (const LidarPoint& p : points.points) {
    if (!std::isfinite(p.x) || !std::isfinite(p.y) || !(p.d > 0) || !std::isfinite(p.d)) continue;
    const long c = std::lround(p.x), r = std::lround(p.y);
    if (c < 0 || r < 0 || c >= disparity.cols || r >= disparity.rows) continue;
    ++a.points;
    const float e = disparity.at<float>(static_cast<int>(r), static_cast<int>(c));
    if (rule.IsOutlier(std::abs(static_cast<double>(e) - p.d), p.d)) ++a.disagreeing;
  }
  return a;
}

}  // namespace dlf
