#include <dlf/core/visualization.h>

#include <dlf/core/file_util.h>

#include <opencv2/imgproc.hpp>

#include <algorithm>
#include <array>
#include <cmath>
#include <cstdio>

namespace dlf {
namespace {

constexpr double kPi = 3.14159265358979323846;

inline bool Finite2(float a, float b) { return std::isfinite(a) && std::isfinite(b); }

// The devkit's 10-bin log error colour table: [lower, upper) bounds of the normalised error
// and the R, G, B colour of the bin.
struct LogBin {
  float lo, hi;
  uint8_t r, g, b;
};
constexpr std::array<LogBin, 10> kLogBins = {{{0.0f, 0.0625f, 49, 54, 149},
                                              {0.0625f, 0.125f, 69, 117, 180},
                                              {0.125f, 0.25f, 116, 173, 209},
                                              {0.25f, 0.5f, 171, 217, 233},
                                              {0.5f, 1.0f, 224, 243, 248},
                                              {1.0f, 2.0f, 254, 224, 144},
                                              {2.0f, 4.0f, 253, 174, 97},
                                              {4.0f, 8.0f, 244, 109, 67},
                                              {8.0f, 16.0f, 215, 48, 39},
                                              {16.0f, 1e9f, 165, 0, 38}}};

// Normalised error of the devkit: min(err / 3, 20 err / |gt|), in float as the devkit does.
inline float NormalizedError(float err, float mag) {
  return std::min(err / 3.0f, 20.0f * err / mag);
}

inline cv::Vec3b Halve(cv::Vec3b c) {
  return cv::Vec3b(uint8_t(c[0] * 0.5), uint8_t(c[1] * 0.5), uint8_t(c[2] * 0.5));
}

// Paints the 3x3 neighbourhood of every interior pixel where `has_gt(r, c)`, in raster order.
template <typename HasGt, typename ColorAt>
cv::Mat PaintErrorBlocks(cv::Size size, HasGt has_gt, ColorAt color_at) {
  cv::Mat img(size, CV_8UC3, cv::Scalar(0, 0, 0));
  for (int r = 1; r < size.height - 1; ++r)
    for (int c = 1; c < size.width - 1; ++c) {
      if (!has_gt(r, c)) continue;
      const cv::Vec3b col = color_at(r, c);
      for (int r2 = r - 1; r2 <= r + 1; ++r2)
        for (int c2 = c - 1; c2 <= c + 1; ++c2) img.at<cv::Vec3b>(r2, c2) = col;
    }
  return img;
}

inline bool ValidDisp(float d) { return std::isfinite(d) && d >= 0.0f; }

float DispError(float est, float gt) {
  if (!ValidDisp(est)) return std::numeric_limits<float>::infinity();
  return NormalizedError(std::fabs(est - gt), std::fabs(gt));
}

float FlowError(float eu, float ev, float gu, float gv) {
  if (!Finite2(eu, ev)) return std::numeric_limits<float>::infinity();
  const float du = eu - gu, dv = ev - gv;
  return NormalizedError(std::sqrt(du * du + dv * dv), std::sqrt(gu * gu + gv * gv));
}

cv::Mat ToRgb(const cv::Mat& m) {
  if (m.type() == CV_8UC3) return m;
  cv::Mat out;
  cv::cvtColor(m, out, cv::COLOR_GRAY2RGB);
  return out;
}

}  // namespace

cv::Mat FlowToColorKitti(const cv::Mat& u, const cv::Mat& v, float max_flow) {
  DLF_CHECK(u.type() == CV_32FC1 && v.type() == CV_32FC1 && u.size() == v.size());
  if (max_flow <= 1.0f) {
    float m = 0.0f;
    for (int r = 0; r < u.rows; ++r)
      for (int c = 0; c < u.cols; ++c) {
        const float fu = u.at<float>(r, c), fv = v.at<float>(r, c);
        if (Finite2(fu, fv)) m = std::max(m, std::sqrt(fu * fu + fv * fv));
      }
    max_flow = std::max(m, 1.0f);
  }
  const float n = 8.0f;
  cv::Mat img(u.size(), CV_8UC3, cv::Scalar(0, 0, 0));
  for (int r = 0; r < u.rows; ++r)
    for (int c = 0; c < u.cols; ++c) {
      const float fu = u.at<float>(r, c), fv = v.at<float>(r, c);
      if (!Finite2(fu, fv)) continue;
      const float mag = std::sqrt(fu * fu + fv * fv);
      const float dir = std::atan2(fv, fu);
      const float h = static_cast<float>(std::fmod(dir / (2.0 * kPi) + 1.0, 1.0));
      const float s = std::min(std::max(mag * n / max_flow, 0.0f), 1.0f);
      const float val = std::min(std::max(n - s, 0.0f), 1.0f);
      // HSV -> RGB as in the devkit: chroma = val * s, no lightness offset.
      const float ch = val * s;
      const float h2 = 6.0f * h;
      const float x = static_cast<float>(ch * (1.0 - std::fabs(std::fmod(h2, 2.0) - 1.0)));
      float rr = 0, gg = 0, bb = 0;
      if (h2 < 1) {
        rr = ch;
        gg = x;
      } else if (h2 < 2) {
        rr = x;
        gg = ch;
      } else if (h2 < 3) {
        gg = ch;
        bb = x;
      } else if (h2 < 4) {
        gg = x;
        bb = ch;
      } else if (h2 < 5) {
        rr = x;
        bb = ch;
      } else {
        rr = ch;
        bb = x;
      }
      img.at<cv::Vec3b>(r, c) =
          cv::Vec3b(uint8_t(rr * 255.0f), uint8_t(gg * 255.0f), uint8_t(bb * 255.0f));
    }
  return img;
}

cv::Mat FlowToColorMiddlebury(const cv::Mat& u, const cv::Mat& v, float max_flow) {
  DLF_CHECK(u.type() == CV_32FC1 && v.type() == CV_32FC1 && u.size() == v.size());
  // The wheel: six ramps, each from one primary/secondary colour to the next.
  constexpr int kRamps[6] = {15, 6, 4, 11, 13, 6};  // RY, YG, GC, CB, BM, MR
  std::vector<cv::Vec3i> wheel;
  for (int i = 0; i < kRamps[0]; ++i) wheel.push_back({255, 255 * i / kRamps[0], 0});
  for (int i = 0; i < kRamps[1]; ++i) wheel.push_back({255 - 255 * i / kRamps[1], 255, 0});
  for (int i = 0; i < kRamps[2]; ++i) wheel.push_back({0, 255, 255 * i / kRamps[2]});
  for (int i = 0; i < kRamps[3]; ++i) wheel.push_back({0, 255 - 255 * i / kRamps[3], 255});
  for (int i = 0; i < kRamps[4]; ++i) wheel.push_back({255 * i / kRamps[4], 0, 255});
  for (int i = 0; i < kRamps[5]; ++i) wheel.push_back({255, 0, 255 - 255 * i / kRamps[5]});
  const int ncols = static_cast<int>(wheel.size());  // 55
  if (max_flow <= 0.0f) {
    double m = 0;
    for (int r = 0; r < u.rows; ++r)
      for (int c = 0; c < u.cols; ++c) {
        const float fu = u.at<float>(r, c), fv = v.at<float>(r, c);
        if (Finite2(fu, fv)) m = std::max(m, std::sqrt(double(fu) * fu + double(fv) * fv));
      }
    max_flow = m > 0 ? static_cast<float>(m) : 1.0f;
  }
  cv::Mat img(u.size(), CV_8UC3, cv::Scalar(0, 0, 0));
  for (int r = 0; r < u.rows; ++r)
    for (int c = 0; c < u.cols; ++c) {
      const float fu = u.at<float>(r, c), fv = v.at<float>(r, c);
      if (!Finite2(fu, fv)) continue;
      const double x = fu / max_flow, y = fv / max_flow;
      const double rad = std::sqrt(x * x + y * y);
      const double a = std::atan2(-y, -x) / kPi;
      const double fk = (a + 1.0) / 2.0 * (ncols - 1);
      const int k0 = static_cast<int>(fk);
      const int k1 = (k0 + 1) % ncols;
      const double f = fk - k0;
      cv::Vec3b out;
      for (int b = 0; b < 3; ++b) {
        double col = (1 - f) * wheel[k0][b] / 255.0 + f * wheel[k1][b] / 255.0;
        if (rad <= 1)
          col = 1 - rad * (1 - col);
        else
          col *= 0.75;
        out[b] = static_cast<uint8_t>(255.0 * col);
      }
      img.at<cv::Vec3b>(r, c) = out;
    }
  return img;
}

cv::Vec3b KittiDisparityColor(float t) {
  // Nodes (R, G, B in {0, 1}) and the relative width of the segment that starts at each node.
  static const float kMap[8][4] = {{0, 0, 0, 114}, {0, 0, 1, 185}, {1, 0, 0, 114}, {1, 0, 1, 174},
                                   {0, 1, 0, 114}, {0, 1, 1, 185}, {1, 1, 0, 114}, {1, 1, 1, 0}};
  float sum = 0;
  for (const auto& node : kMap) sum += node[3];
  float weights[7], cumsum[8];
  cumsum[0] = 0;
  for (int i = 0; i < 7; ++i) {
    weights[i] = sum / kMap[i][3];
    cumsum[i + 1] = cumsum[i] + kMap[i][3] / sum;
  }
  const float val = std::min(std::max(std::isfinite(t) ? t : 0.0f, 0.0f), 1.0f);
  int i = 0;
  while (i < 6 && !(val < cumsum[i + 1])) ++i;  // the last segment (6 -> 7) takes the rest
  const float w = 1.0f - (val - cumsum[i]) * weights[i];
  cv::Vec3b out;
  for (int ch = 0; ch < 3; ++ch)
    out[ch] = static_cast<uint8_t>(
        std::max(0.0f, (w * kMap[i][ch] + (1.0f - w) * kMap[i + 1][ch]) * 255.0f));
  return out;
}

cv::Mat DisparityToColorKitti(const cv::Mat& d, float max_disp) {
  DLF_CHECK(d.type() == CV_32FC1);
  if (max_disp <= 1.0f) {
    float m = -1.0f;
    for (int r = 0; r < d.rows; ++r)
      for (int c = 0; c < d.cols; ++c)
        if (ValidDisp(d.at<float>(r, c))) m = std::max(m, d.at<float>(r, c));
    max_disp = std::max(m, 1.0f);
  }
  cv::Mat img(d.size(), CV_8UC3);
  for (int r = 0; r < d.rows; ++r)
    for (int c = 0; c < d.cols; ++c) {
      const float x = d.at<float>(r, c);
      img.at<cv::Vec3b>(r, c) = KittiDisparityColor(ValidDisp(x) ? x / max_disp : 0.0f);
    }
  return img;
}

cv::Vec3b KittiErrorColor(float n) {
  if (std::isnan(n)) n = kLogBins.back().lo;
  for (const LogBin& b : kLogBins)
    if (n >= b.lo && n < b.hi) return cv::Vec3b(b.r, b.g, b.b);
  const LogBin& last = n < 0 ? kLogBins.front() : kLogBins.back();
  return cv::Vec3b(last.r, last.g, last.b);
}

cv::Mat DisparityErrorImage(const cv::Mat& est, const cv::Mat& gt_occ, const cv::Mat& gt_noc) {
  DLF_CHECK(est.type() == CV_32FC1 && gt_occ.type() == CV_32FC1 && est.size() == gt_occ.size());
  DLF_CHECK(gt_noc.empty() || (gt_noc.type() == CV_32FC1 && gt_noc.size() == est.size()));
  return PaintErrorBlocks(
      est.size(), [&](int r, int c) { return ValidDisp(gt_occ.at<float>(r, c)); },
      [&](int r, int c) {
        cv::Vec3b col = KittiErrorColor(DispError(est.at<float>(r, c), gt_occ.at<float>(r, c)));
        if (!gt_noc.empty() && !ValidDisp(gt_noc.at<float>(r, c))) col = Halve(col);
        return col;
      });
}

cv::Mat FlowErrorImage(const cv::Mat& ue, const cv::Mat& ve, const cv::Mat& uo, const cv::Mat& vo,
                       const cv::Mat& un, const cv::Mat& vn) {
  DLF_CHECK(ue.type() == CV_32FC1 && ve.type() == CV_32FC1 && uo.type() == CV_32FC1 &&
            vo.type() == CV_32FC1);
  DLF_CHECK(ue.size() == ve.size() && ue.size() == uo.size() && ue.size() == vo.size());
  const bool noc = !un.empty() && !vn.empty();
  DLF_CHECK(!noc || (un.size() == ue.size() && vn.size() == ue.size()));
  return PaintErrorBlocks(
      ue.size(), [&](int r, int c) { return Finite2(uo.at<float>(r, c), vo.at<float>(r, c)); },
      [&](int r, int c) {
        cv::Vec3b col = KittiErrorColor(FlowError(ue.at<float>(r, c), ve.at<float>(r, c),
                                                  uo.at<float>(r, c), vo.at<float>(r, c)));
        if (noc && !Finite2(un.at<float>(r, c), vn.at<float>(r, c))) col = Halve(col);
        return col;
      });
}

cv::Mat SceneFlowErrorImage(const SceneFlow& e, const SceneFlow& g, const SceneFlow& n) {
  DLF_CHECK(!e.u.empty() && !e.v.empty() && !e.d0.empty() && !e.d1.empty());
  DLF_CHECK(!g.u.empty() && !g.v.empty() && !g.d0.empty() && !g.d1.empty());
  for (const cv::Mat* m : {&e.v, &e.d0, &e.d1, &g.u, &g.v, &g.d0, &g.d1})
    DLF_CHECK(m->size() == e.u.size());
  const bool noc = !n.u.empty() && !n.v.empty();
  return PaintErrorBlocks(
      e.u.size(), [&](int r, int c) { return Finite2(g.u.at<float>(r, c), g.v.at<float>(r, c)); },
      [&](int r, int c) {
        float err = 0;
        // A disparity without ground truth is left out (the devkit would compare with its -1
        // marker).
        const float e0 = DispError(e.d0.at<float>(r, c), g.d0.at<float>(r, c));
        const float e1 = DispError(e.d1.at<float>(r, c), g.d1.at<float>(r, c));
        if (ValidDisp(g.d0.at<float>(r, c))) err = std::max(err, e0);
        if (ValidDisp(g.d1.at<float>(r, c))) err = std::max(err, e1);
        err = std::max(err, FlowError(e.u.at<float>(r, c), e.v.at<float>(r, c), g.u.at<float>(r, c),
                                      g.v.at<float>(r, c)));
        cv::Vec3b col = KittiErrorColor(err);
        if (noc && !Finite2(n.u.at<float>(r, c), n.v.at<float>(r, c))) col = Halve(col);
        return col;
      });
}

cv::Mat DrawLidarPoints(const cv::Mat& image, const SparseDepth& points, float max_disparity,
                        int radius) {
  DLF_CHECK(image.type() == CV_8UC3 || image.type() == CV_8UC1);
  cv::Mat out = ToRgb(image).clone();
  if (max_disparity <= 0) {
    max_disparity = 0;
    for (const LidarPoint& p : points.points)
      if (ValidDisp(p.d)) max_disparity = std::max(max_disparity, p.d);
    if (max_disparity <= 0) max_disparity = 1;
  }
  for (const LidarPoint& p : points.points) {
    if (!std::isfinite(p.x) || !std::isfinite(p.y) || !ValidDisp(p.d)) continue;
    const long c = std::lround(p.x), r = std::lround(p.y);
    if (c < 0 || r < 0 || c >= out.cols || r >= out.rows) continue;
    const cv::Vec3b col = KittiDisparityColor(p.d / max_disparity);
    if (radius <= 0)
      out.at<cv::Vec3b>(int(r), int(c)) = col;
    else
      cv::circle(out, cv::Point(int(c), int(r)), radius, cv::Scalar(col[0], col[1], col[2]),
                 cv::FILLED, cv::LINE_8);
  }
  return out;
}

Status PanelOptions::Validate() const {
  if (columns < 1) return Status::Error("PanelOptions: columns must be >= 1");
  if (tile_width < 0 || tile_height < 0)
    return Status::Error("PanelOptions: tile_width/tile_height must be >= 0");
  if (label_height < 0 || gap < 0)
    return Status::Error("PanelOptions: label_height and gap must be >= 0");
  if (!(font_scale > 0)) return Status::Error("PanelOptions: font_scale must be > 0");
  return Status::Ok();
}

Result<cv::Mat> MakePanel(const std::vector<PanelTile>& tiles, const PanelOptions& o) {
  DLF_RETURN_IF_ERROR(o.Validate());
  if (tiles.empty()) return Status::Error("MakePanel: no tiles");
  const cv::Mat* first = nullptr;
  for (size_t i = 0; i < tiles.size(); ++i) {
    const cv::Mat& m = tiles[i].image;
    if (m.empty()) continue;
    if (m.type() != CV_8UC3 && m.type() != CV_8UC1)
      return Status::Error("MakePanel: tile " + std::to_string(i) + " ('" + tiles[i].label +
                           "') must be 8-bit with 1 or 3 channels");
    if (!first) first = &m;
  }
  if (!first) return Status::Error("MakePanel: every tile is empty");
  const int tw = o.tile_width > 0 ? o.tile_width : first->cols;
  const int th = o.tile_height > 0
                     ? o.tile_height
                     : std::max(1, int(std::lround(double(tw) * first->rows / first->cols)));
  const int cols = std::min<int>(o.columns, int(tiles.size()));
  const int rows = (int(tiles.size()) + cols - 1) / cols;
  const int width = cols * tw + (cols + 1) * o.gap;
  const int height = rows * (o.label_height + th) + (rows + 1) * o.gap;
  cv::Mat panel(height, width, CV_8UC3, cv::Scalar(40, 40, 40));
  for (size_t i = 0; i < tiles.size(); ++i) {
    const int col = int(i) % cols, row = int(i) / cols;
    const int x0 = o.gap + col * (tw + o.gap);
    const int y0 = o.gap + row * (o.label_height + th + o.gap);
    if (o.label_height > 0 && !tiles[i].label.empty())
      cv::putText(panel, tiles[i].label, cv::Point(x0 + 2, y0 + o.label_height - 6),
                  cv::FONT_HERSHEY_SIMPLEX, o.font_scale, cv::Scalar(255, 255, 255), 1,
                  cv::LINE_AA);
    cv::Mat dst = panel(cv::Rect(x0, y0 + o.label_height, tw, th));
    if (tiles[i].image.empty()) {
      dst.setTo(cv::Scalar(0, 0, 0));
      continue;
    }
    const cv::Mat rgb = ToRgb(tiles[i].image);
    if (rgb.size() == dst.size()) {
      rgb.copyTo(dst);
    } else {
      const bool shrink = rgb.cols > tw || rgb.rows > th;
      cv::resize(rgb, dst, dst.size(), 0, 0, shrink ? cv::INTER_AREA : cv::INTER_NEAREST);
    }
  }
  return panel;
}

Status WritePanel(const std::string& path, const cv::Mat& rgb) {
  if (rgb.empty() || (rgb.type() != CV_8UC3 && rgb.type() != CV_8UC1))
    return Status::Error(path +
                         ": image to write must be a non-empty 8-bit R, G, B (or grey) image");
  cv::Mat bgr;
  if (rgb.type() == CV_8UC3)
    cv::cvtColor(rgb, bgr, cv::COLOR_RGB2BGR);
  else
    bgr = rgb;
  return WriteImageAtomically(path, bgr);
}

cv::Mat PanelLegend(int width, int height, float max_flow, float max_disparity) {
  cv::Mat img(std::max(height, 1), std::max(width, 1), CV_8UC3, cv::Scalar(40, 40, 40));
  if (height < 40 || width < 2 * height || !(max_flow > 0) || !(max_disparity > 0))
    return cv::Mat::zeros(img.size(), CV_8UC3);
  // Flow disc.
  const int radius = (height - 20) / 2, cx = radius + 8, cy = radius + 4;
  const float per_px = max_flow / 8.0f / static_cast<float>(radius);
  cv::Mat u(2 * radius + 1, 2 * radius + 1, CV_32FC1), v(u.size(), CV_32FC1);
  for (int r = 0; r < u.rows; ++r)
    for (int c = 0; c < u.cols; ++c) {
      const int dx = c - radius, dy = r - radius;
      const bool inside = dx * dx + dy * dy <= radius * radius;
      u.at<float>(r, c) = inside ? dx * per_px : kInvalid;
      v.at<float>(r, c) = inside ? dy * per_px : kInvalid;
    }
  const cv::Mat disc = FlowToColorKitti(u, v, max_flow);
  for (int r = 0; r < disc.rows; ++r)
    for (int c = 0; c < disc.cols; ++c)
      if (std::isfinite(u.at<float>(r, c)))
        img.at<cv::Vec3b>(cy - radius + r, cx - radius + c) = disc.at<cv::Vec3b>(r, c);
  char text[64];
  std::snprintf(text, sizeof text, "flow, rim %.3g px", max_flow / 8.0f);
  cv::putText(img, text, cv::Point(4, height - 5), cv::FONT_HERSHEY_SIMPLEX, 0.35,
              cv::Scalar(255, 255, 255), 1, cv::LINE_AA);
  // Disparity bar.
  const int x0 = 2 * radius + 24, x1 = width - 12, bar_top = height / 2 - 10, bar_h = 16;
  if (x1 - x0 < 20) return img;
  for (int x = x0; x <= x1; ++x) {
    const cv::Vec3b col =
        KittiDisparityColor(static_cast<float>(x - x0) / static_cast<float>(x1 - x0));
    for (int y = bar_top; y < bar_top + bar_h; ++y) img.at<cv::Vec3b>(y, x) = col;
  }
  for (int k = 0; k <= 2; ++k) {
    const int x = x0 + (x1 - x0) * k / 2;
    cv::line(img, cv::Point(x, bar_top + bar_h), cv::Point(x, bar_top + bar_h + 4),
             cv::Scalar(255, 255, 255));
    std::snprintf(text, sizeof text, "%.3g", max_disparity * k / 2.0f);
    int baseline = 0;
    const cv::Size ts = cv::getTextSize(text, cv::FONT_HERSHEY_SIMPLEX, 0.35, 1, &baseline);
    const int tx = std::clamp(x - ts.width / 2, 0, width - ts.width);
    cv::putText(img, text, cv::Point(tx, bar_top + bar_h + 16), cv::FONT_HERSHEY_SIMPLEX, 0.35,
                cv::Scalar(255, 255, 255), 1, cv::LINE_AA);
  }
  cv::putText(img, "disparity, px", cv::Point(x0, bar_top - 5), cv::FONT_HERSHEY_SIMPLEX, 0.35,
              cv::Scalar(255, 255, 255), 1, cv::LINE_AA);
  return img;
}

cv::Mat ErrorColourKey(int width, int height) {
  if (height < 16 || width < 200)
    return cv::Mat::zeros(std::max(height, 1), std::max(width, 1), CV_8UC3);
  cv::Mat img(height, width, CV_8UC3, cv::Scalar(40, 40, 40));
  const int n = static_cast<int>(kLogBins.size());
  // A caption where there is room for it.
  int left = 4;
  if (width >= 600) {
    cv::putText(img, "error / outlier threshold:", cv::Point(4, height / 2 + 4),
                cv::FONT_HERSHEY_SIMPLEX, 0.35, cv::Scalar(255, 255, 255), 1, cv::LINE_AA);
    left = 160;
  }
  const int box_w = (width - left - 4) / n;
  for (int k = 0; k < n; ++k) {
    const LogBin& b = kLogBins[k];
    const cv::Rect box(left + k * box_w, 2, box_w - 2, height - 4);
    cv::rectangle(img, box, cv::Scalar(b.r, b.g, b.b), cv::FILLED);
    char text[16];
    std::snprintf(text, sizeof text, "%g", b.lo);
    // Dark text on the light boxes, white on the dark ones.
    const double luma = 0.299 * b.r + 0.587 * b.g + 0.114 * b.b;
    const cv::Scalar ink = luma > 140 ? cv::Scalar(0, 0, 0) : cv::Scalar(255, 255, 255);
    cv::putText(img, text, cv::Point(box.x + 3, box.y + box.height - 4), cv::FONT_HERSHEY_SIMPLEX,
                0.35, ink, 1, cv::LINE_AA);
  }
  return img;
}

cv::Mat WithKeyBelow(const cv::Mat& picture, const cv::Mat& key) {
  DLF_CHECK(picture.type() == CV_8UC3 && key.type() == CV_8UC3);
  cv::Mat k = key;
  if (key.cols != picture.cols)
    cv::resize(key, k, cv::Size(picture.cols, key.rows), 0, 0, cv::INTER_AREA);
  cv::Mat out;
  cv::vconcat(picture, k, out);
  return out;
}

}  // namespace dlf
