#include <dlf/core/statistics.h>

#include <nlohmann/json.hpp>

#include <algorithm>
#include <cmath>
#include <cstdio>
#include <limits>

namespace dlf {

namespace {

constexpr double kBinsPerPixel = 256.0;
constexpr double kMaxValue = 4096.0;
constexpr double kNaN = std::numeric_limits<double>::quiet_NaN();

std::string Size(const cv::Mat& m) { return std::to_string(m.cols) + "x" + std::to_string(m.rows); }

Status CheckPlane(const char* name, const cv::Mat& m, const cv::Mat& ref, const char* ref_name) {
  if (m.empty()) return Status::Ok();
  if (m.type() != CV_32FC1) return Status::Error(std::string(name) + ": expected a CV_32FC1 plane");
  if (!ref.empty() && m.size() != ref.size())
    return Status::Error(std::string(name) + " is " + Size(m) + " but " + ref_name + " is " +
                         Size(ref));
  return Status::Ok();
}

}  // namespace

void GroundTruthStatisticsAccumulator::Histogram::Add(double value) {
  const double clamped = std::min(value, kMaxValue);
  const size_t bin = std::min(bins.size() - 1, static_cast<size_t>(clamped * kBinsPerPixel));
  ++bins[bin];
  ++count;
  sum += value;
}

DistributionSummary GroundTruthStatisticsAccumulator::Histogram::Summarise() const {
  DistributionSummary d;
  d.count = count;
  if (count == 0) {
    d.mean = d.p10 = d.p50 = d.p90 = d.p99 = kNaN;
    return d;
  }
  d.mean = sum / static_cast<double>(count);
  const double qs[4] = {0.10, 0.50, 0.90, 0.99};
  double* outs[4] = {&d.p10, &d.p50, &d.p90, &d.p99};
  int next = 0;
  int64_t seen = 0;
  for (size_t b = 0; b < bins.size() && next < 4; ++b) {
    seen += bins[b];
    // Nearest rank: the smallest value whose cumulative count reaches ceil(q * n).
    while (next < 4 &&
           seen >= static_cast<int64_t>(std::ceil(qs[next] * static_cast<double>(count)))) {
      *outs[next] = (static_cast<double>(b) + 0.5) / kBinsPerPixel;
      ++next;
    }
  }
  return d;
}

GroundTruthStatisticsAccumulator::GroundTruthStatisticsAccumulator() {
  const size_t n = static_cast<size_t>(kMaxValue * kBinsPerPixel) + 1;
  for (Histogram* h : {&flow_, &change_, &d0_}) h->bins.assign(n, 0);
}

Status GroundTruthStatisticsAccumulator::Add(const cv::Mat& u, const cv::Mat& v, const cv::Mat& d0,
                                             const cv::Mat& d1) {
  if (u.empty() != v.empty())
    return Status::Error("ground-truth statistics: u and v must be given together");
  DLF_RETURN_IF_ERROR(CheckPlane("u", u, cv::Mat(), ""));
  DLF_RETURN_IF_ERROR(CheckPlane("v", v, u, "u"));
  const cv::Mat& ref = !u.empty() ? u : d0;
  const char* ref_name = !u.empty() ? "the flow" : "d0";
  DLF_RETURN_IF_ERROR(CheckPlane("d0", d0, u, "the flow"));
  DLF_RETURN_IF_ERROR(CheckPlane("d1", d1, ref, ref_name));
  if (!u.empty()) {
    for (int r = 0; r < u.rows; ++r) {
      const float* pu = u.ptr<float>(r);
      const float* pv = v.ptr<float>(r);
      for (int c = 0; c < u.cols; ++c) {
        if (!std::isfinite(pu[c]) || !std::isfinite(pv[c])) continue;
        const double m =
            std::sqrt(static_cast<double>(pu[c]) * pu[c] + static_cast<double>(pv[c]) * pv[c]);
        flow_.Add(m);
        flow_above_40_ += m > 40.0;
        flow_above_100_ += m > 100.0;
      }
    }
  }
  if (!d0.empty()) {
    for (int r = 0; r < d0.rows; ++r) {
      const float* a = d0.ptr<float>(r);
      const float* b = d1.empty() ? nullptr : d1.ptr<float>(r);
      for (int c = 0; c < d0.cols; ++c) {
        if (!std::isfinite(a[c])) continue;
        d0_.Add(a[c]);
        d0_above_100_ += a[c] > 100.0f;
        if (b && std::isfinite(b[c])) change_.Add(std::abs(static_cast<double>(b[c]) - a[c]));
      }
    }
  }
  ++frames_;
  return Status::Ok();
}

GroundTruthStatistics GroundTruthStatisticsAccumulator::Summary() const {
  GroundTruthStatistics s;
  s.frames = frames_;
  s.flow = flow_.Summarise();
  s.disparity_change = change_.Summarise();
  s.d0 = d0_.Summarise();
  auto share = [](int64_t k, int64_t n) {
    return n > 0 ? static_cast<double>(k) / static_cast<double>(n) : kNaN;
  };
  s.flow_above_40 = share(flow_above_40_, flow_.count);
  s.flow_above_100 = share(flow_above_100_, flow_.count);
  s.d0_above_100 = share(d0_above_100_, d0_.count);
  return s;
}

std::string FormatStatisticsTable(const GroundTruthStatistics& s) {
  std::string out;
  char line[256];
  std::snprintf(line, sizeof(line), "%-22s %12s %8s %8s %8s %8s %8s   %s\n", "statistic (px)",
                "pixels", "mean", "p10", "p50", "p90", "p99", "shares");
  out += line;
  auto row = [&](const char* name, const DistributionSummary& d, const std::string& extra) {
    std::snprintf(line, sizeof(line), "%-22s %12lld %8.2f %8.2f %8.2f %8.2f %8.2f   %s\n", name,
                  static_cast<long long>(d.count), d.mean, d.p10, d.p50, d.p90, d.p99,
                  extra.c_str());
    out += line;
  };
  char shares[128];
  std::snprintf(shares, sizeof(shares), "> 40 px: %.2f %%, > 100 px: %.2f %%",
                100 * s.flow_above_40, 100 * s.flow_above_100);
  row("flow magnitude", s.flow, shares);
  row("|d1 - d0|", s.disparity_change, "");
  std::snprintf(shares, sizeof(shares), "> 100 px: %.2f %%", 100 * s.d0_above_100);
  row("d0", s.d0, shares);
  return out;
}

std::string StatisticsJson(const GroundTruthStatistics& s) {
  auto dist = [](const DistributionSummary& d) {
    auto num = [](double v) {
      return std::isfinite(v) ? nlohmann::json(v) : nlohmann::json(nullptr);
    };
    return nlohmann::json{{"pixels", d.count}, {"mean", num(d.mean)}, {"p10", num(d.p10)},
                          {"p50", num(d.p50)}, {"p90", num(d.p90)},   {"p99", num(d.p99)}};
  };
  auto num = [](double v) {
    return std::isfinite(v) ? nlohmann::json(v) : nlohmann::json(nullptr);
  };
  nlohmann::json j{{"frames", s.frames},
                   {"flow_magnitude", dist(s.flow)},
                   {"disparity_change", dist(s.disparity_change)},
                   {"d0", dist(s.d0)},
                   {"flow_above_40", num(s.flow_above_40)},
                   {"flow_above_100", num(s.flow_above_100)},
                   {"d0_above_100", num(s.d0_above_100)}};
  return j.dump(2) + "\n";
}

}  // namespace dlf
