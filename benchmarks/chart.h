// Line charts drawn with OpenCV for the benchmark programs (no plotting package on the
// build machine): x on a log10 axis at the given ticks, y linear from 0.
#pragma once

#include <opencv2/imgproc.hpp>

#include <algorithm>
#include <cmath>
#include <cstdio>
#include <string>
#include <vector>

namespace dlf::bench {

/// One series: its y values at the chart's x ticks (NaN = no point) and its BGR colour.
struct ChartSeries {
  std::vector<double> y;
  cv::Scalar colour;
};

/// Draws a chart into `area` of `img` (CV_8UC3): x = log10(xs[k]) with xs[k] labelled by
/// `xtick_labels[k]` (or the number when empty), y from 0 to 1.1 x the largest value.
inline void DrawLogXChart(cv::Mat& img, cv::Rect area, const std::string& title,
                          const std::string& xlabel, const std::string& ylabel,
                          const std::vector<double>& xs, const std::vector<ChartSeries>& series,
                          const std::vector<std::string>& xtick_labels = {}) {
  const int left = area.x + 70, right = area.x + area.width - 20, top = area.y + 40,
            bottom = area.y + area.height - 60;
  double ymax = 0;
  for (const auto& s : series)
    for (double v : s.y)
      if (std::isfinite(v)) ymax = std::max(ymax, v);
  ymax = ymax > 0 ? ymax * 1.1 : 1;
  const double lx0 = std::log10(xs.front()), lx1 = std::log10(xs.back());
  auto px = [&](double x) {
    return left +
           static_cast<int>((std::log10(x) - lx0) / std::max(1e-9, lx1 - lx0) * (right - left));
  };
  auto py = [&](double v) { return bottom - static_cast<int>(v / ymax * (bottom - top)); };
  const cv::Scalar black(0, 0, 0), grey(210, 210, 210);
  const int font = cv::FONT_HERSHEY_SIMPLEX;
  for (int k = 0; k <= 5; ++k) {  // y ticks and grid
    const double v = ymax * k / 5;
    cv::line(img, {left, py(v)}, {right, py(v)}, grey, 1);
    char b[32];
    std::snprintf(b, sizeof b, v < 10 ? "%.2f" : "%.1f", v);
    cv::putText(img, b, {left - 60, py(v) + 5}, font, 0.4, black, 1, cv::LINE_AA);
  }
  for (size_t k = 0; k < xs.size(); ++k) {  // x ticks
    cv::line(img, {px(xs[k]), bottom}, {px(xs[k]), bottom + 5}, black, 1);
    char b[32];
    std::snprintf(b, sizeof b, "%g", xs[k]);
    const std::string t = k < xtick_labels.size() ? xtick_labels[k] : std::string(b);
    int base = 0;
    const int tw = cv::getTextSize(t, font, 0.4, 1, &base).width;
    // Centred under the tick, kept inside the chart's area.
    const int tx = std::clamp(px(xs[k]) - tw / 2, area.x + 2, area.x + area.width - tw - 2);
    cv::putText(img, t, {tx, bottom + 20}, font, 0.4, black, 1, cv::LINE_AA);
  }
  cv::line(img, {left, bottom}, {right, bottom}, black, 1);
  cv::line(img, {left, top}, {left, bottom}, black, 1);
  cv::putText(img, title, {(left + right) / 2 - 4 * static_cast<int>(title.size()), area.y + 22},
              font, 0.6, black, 1, cv::LINE_AA);
  cv::putText(img, xlabel, {(left + right) / 2 - 4 * static_cast<int>(xlabel.size()), bottom + 45},
              font, 0.45, black, 1, cv::LINE_AA);
  cv::putText(img, ylabel, {area.x + 8, top - 12}, font, 0.45, black, 1, cv::LINE_AA);
  for (const auto& s : series) {
    std::vector<cv::Point> pts;
    for (size_t k = 0; k < xs.size() && k < s.y.size(); ++k)
      if (std::isfinite(s.y[k])) pts.push_back({px(xs[k]), py(s.y[k])});
    cv::polylines(img, pts, false, s.colour, 2, cv::LINE_AA);
    for (const cv::Point& p : pts) cv::circle(img, p, 4, s.colour, cv::FILLED, cv::LINE_AA);
  }
}

/// A legend row at (x, y): a short line in each series' colour and its label.
inline void DrawLegend(cv::Mat& img, cv::Point at, const std::vector<std::string>& labels,
                       const std::vector<cv::Scalar>& colours, int step = 260) {
  for (size_t m = 0; m < labels.size() && m < colours.size(); ++m) {
    const int x = at.x + static_cast<int>(m) * step;
    cv::line(img, {x, at.y}, {x + 30, at.y}, colours[m], 2, cv::LINE_AA);
    cv::putText(img, labels[m], {x + 38, at.y + 5}, cv::FONT_HERSHEY_SIMPLEX, 0.45,
                cv::Scalar(0, 0, 0), 1, cv::LINE_AA);
  }
}

}  // namespace dlf::bench
