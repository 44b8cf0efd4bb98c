// Statistics of scene-flow ground truth: how large the motions and disparities of a dataset
// are, so that a synthetic profile can be compared with real data (KITTI 2015) before anything
// is trained or tuned on it.
//
// Three distributions over a dataset's ground truth (KITTI "occ" semantic: every pixel with a
// value), each a count, a mean and the percentiles p10 / p50 / p90 / p99:
//   flow magnitude sqrt(u^2 + v^2), pixels, over the pixels with finite u and v;
//   disparity change |d1 - d0|, pixels, over the pixels with finite d0 and d1;
//   d0, pixels, over the pixels with a finite d0.
// and the shares of pixels with flow > 40 px, flow > 100 px and d0 > 100 px (strict, exact).
// Percentiles are nearest-rank (the smallest value with at least q of the values at or below
// it) on a histogram of 1/256 px bins, reported as the bin centre: within 1/512 px of the exact
// nearest-rank percentile (values beyond 4096 px are clamped into the last bin).
#pragma once

#include <dlf/core/status.h>

#include <opencv2/core.hpp>

#include <cstdint>
#include <string>
#include <vector>

namespace dlf {

/// One distribution's summary. Percentiles and mean are NaN when count is 0.
struct DistributionSummary {
  int64_t count = 0;
  double mean = 0, p10 = 0, p50 = 0, p90 = 0, p99 = 0;
};

struct GroundTruthStatistics {
  int frames = 0;
  DistributionSummary flow;                      ///< |(u, v)|, px
  DistributionSummary disparity_change;          ///< |d1 - d0|, px
  DistributionSummary d0;                        ///< px
  double flow_above_40 = 0, flow_above_100 = 0;  ///< shares in [0, 1] of the flow pixels
  double d0_above_100 = 0;                       ///< share in [0, 1] of the d0 pixels
};

/// Accumulates ground truth frame by frame (bounded memory: three fixed histograms).
class GroundTruthStatisticsAccumulator {
 public:
  GroundTruthStatisticsAccumulator();
  /// Adds one frame. Planes are CV_32FC1 of one size, NaN = no value; any plane may be empty
  /// (u and v together). Errors: wrong type, sizes that differ (the message names the planes
  /// and both sizes).
  Status Add(const cv::Mat& u, const cv::Mat& v, const cv::Mat& d0, const cv::Mat& d1);
  GroundTruthStatistics Summary() const;

 private:
  struct Histogram {
    std::vector<int64_t> bins;
    int64_t count = 0;
    double sum = 0;
    void Add(double value);
    DistributionSummary Summarise() const;
  };
  Histogram flow_, change_, d0_;
  int64_t flow_above_40_ = 0, flow_above_100_ = 0, d0_above_100_ = 0;
  int frames_ = 0;
};

/// The statistics as a fixed-width text table (one row per distribution) and as JSON text.
std::string FormatStatisticsTable(const GroundTruthStatistics& s);
std::string StatisticsJson(const GroundTruthStatistics& s);

}  // namespace dlf
