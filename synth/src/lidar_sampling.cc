#include <dlf/synth/lidar_sampling.h>

#include <dlf/synth/random.h>

#include <algorithm>
#include <cmath>
#include <numbers>
#include <string>
#include <vector>

namespace dlf::synth {
namespace {

bool ValidDisparity(float d) { return std::isfinite(d) && d > 0; }

Status CheckDense(const cv::Mat& dense, const char* fn) {
  if (dense.empty()) return Status::Error(std::string(fn) + ": the dense disparity is empty");
  if (dense.type() != CV_32FC1)
    return Status::Error(std::string(fn) +
                         ": the dense disparity must be CV_32FC1 (float), got type " +
                         std::to_string(dense.type()));
  return Status::Ok();
}

// Row-major indices (r * cols + c) of the valid pixels.
std::vector<size_t> ValidPixels(const cv::Mat& dense) {
  std::vector<size_t> idx;
  for (int r = 0; r < dense.rows; ++r) {
    const float* row = dense.ptr<float>(r);
    for (int c = 0; c < dense.cols; ++c)
      if (ValidDisparity(row[c])) idx.push_back(static_cast<size_t>(r) * dense.cols + c);
  }
  return idx;
}

SparseDepth FromIndices(const cv::Mat& dense, const std::vector<size_t>& indices) {
  SparseDepth s;
  s.width = dense.cols;
  s.height = dense.rows;
  s.points.reserve(indices.size());
  for (size_t i : indices) {
    const int r = static_cast<int>(i / dense.cols), c = static_cast<int>(i % dense.cols);
    LidarPoint p;
    p.x = static_cast<float>(c);
    p.y = static_cast<float>(r);
    p.d = dense.at<float>(r, c);
    s.points.push_back(p);
  }
  return s;
}

constexpr double kDegToRad = std::numbers::pi / 180.0;

}  // namespace

Result<SparseDepth> SampleUniform(const cv::Mat& dense_disparity, size_t n, uint64_t seed) {
  DLF_RETURN_IF_ERROR(CheckDense(dense_disparity, "SampleUniform"));
  std::vector<size_t> valid = ValidPixels(dense_disparity);
  const size_t k = std::min(n, valid.size());
  DeterministicRng rng(seed);
  for (size_t i = 0; i < k; ++i) {
    const size_t j = i + static_cast<size_t>(rng.UniformIndex(valid.size() - i));
    std::swap(valid[i], valid[j]);
  }
  valid.resize(k);
  std::sort(valid.begin(), valid.end());
  return FromIndices(dense_disparity, valid);
}

Result<SparseDepth> SampleBernoulli(const cv::Mat& dense_disparity, size_t n, uint64_t seed) {
  DLF_RETURN_IF_ERROR(CheckDense(dense_disparity, "SampleBernoulli"));
  const std::vector<size_t> valid = ValidPixels(dense_disparity);
  if (valid.empty() || n >= valid.size()) return FromIndices(dense_disparity, valid);
  const double p = static_cast<double>(n) / static_cast<double>(valid.size());
  DeterministicRng rng(seed);
  std::vector<size_t> kept;
  kept.reserve(n + n / 4 + 16);
  for (size_t i : valid)
    if (rng.Uniform01() < p) kept.push_back(i);
  return FromIndices(dense_disparity, kept);
}

Status ScanLineOptions::Validate() const {
  if (rings < 1)
    return Status::Error("ScanLineOptions: rings must be >= 1 (got " + std::to_string(rings) + ")");
  if (!std::isfinite(elevation_max_deg) || !std::isfinite(elevation_min_deg) ||
      !(elevation_min_deg < elevation_max_deg) || elevation_max_deg >= 90 ||
      elevation_min_deg <= -90)
    return Status::Error(
        "ScanLineOptions: need -90 < elevation_min_deg < elevation_max_deg < 90 (got " +
        std::to_string(elevation_min_deg) + ", " + std::to_string(elevation_max_deg) + ")");
  if (!std::isfinite(azimuth_step_deg) || !(azimuth_step_deg > 0) || azimuth_step_deg > 360)
    return Status::Error("ScanLineOptions: azimuth_step_deg must be in (0, 360] (got " +
                         std::to_string(azimuth_step_deg) + ")");
  if (!std::isfinite(elevation_tolerance_px) || !(elevation_tolerance_px > 0))
    return Status::Error("ScanLineOptions: elevation_tolerance_px must be finite and > 0");
  if (!sensor_in_camera.allFinite())
    return Status::Error("ScanLineOptions: sensor_in_camera must be finite");
  return Status::Ok();
}

Result<SparseDepth> SampleScanLines(const cv::Mat& dense_disparity, const CameraIntrinsics& camera,
                                    const ScanLineOptions& options) {
  DLF_RETURN_IF_ERROR(CheckDense(dense_disparity, "SampleScanLines"));
  DLF_RETURN_IF_ERROR(options.Validate());
  DLF_RETURN_IF_ERROR(camera.Validate());
  const double top = options.elevation_max_deg * kDegToRad;
  const double bottom = options.elevation_min_deg * kDegToRad;
  const double spacing = options.rings > 1 ? (top - bottom) / (options.rings - 1) : 0.0;
  const double tol = options.elevation_tolerance_px / camera.fy;
  const double step = options.azimuth_step_deg * kDegToRad;
  const long bins = static_cast<long>(std::ceil(2.0 * std::numbers::pi / step)) + 1;

  struct Best {
    double error = 0;
    size_t pixel = 0;
    Eigen::Vector3d p;
    int cell_set = 0;
  };
  std::vector<Best> cells(static_cast<size_t>(options.rings) * bins);
  const int w = dense_disparity.cols;
  for (int r = 0; r < dense_disparity.rows; ++r) {
    const float* row = dense_disparity.ptr<float>(r);
    for (int c = 0; c < w; ++c) {
      if (!ValidDisparity(row[c])) continue;
      const Eigen::Vector3d p = camera.BackProject(c, r, row[c]);
      const Eigen::Vector3d q = p - options.sensor_in_camera;
      const double horizontal = std::hypot(q.x(), q.z());
      if (!(horizontal > 0)) continue;
      const double elevation = std::atan2(-q.y(), horizontal);
      long ring = 0;
      if (options.rings > 1) ring = std::lround((top - elevation) / spacing);
      if (ring < 0 || ring >= options.rings) continue;
      const double de = elevation - (top - ring * spacing);
      if (std::abs(de) > tol) continue;
      const double azimuth = std::atan2(q.x(), q.z());  // (-pi, pi]
      long bin = std::lround(azimuth / step);
      const double da = (azimuth - bin * step) * std::cos(elevation);
      bin = ((bin % bins) + bins) % bins;
      const double error = de * de + da * da;
      Best& b = cells[static_cast<size_t>(ring) * bins + bin];
      if (!b.cell_set || error < b.error) {
        b.error = error;
        b.pixel = static_cast<size_t>(r) * w + c;
        b.p = p;
        b.cell_set = 1;
      }
    }
  }
  std::vector<const Best*> chosen;
  for (const Best& b : cells)
    if (b.cell_set) chosen.push_back(&b);
  std::sort(chosen.begin(), chosen.end(),
            [](const Best* a, const Best* b) { return a->pixel < b->pixel; });
  SparseDepth s;
  s.width = w;
  s.height = dense_disparity.rows;
  s.points.reserve(chosen.size());
  for (const Best* b : chosen) {
    LidarPoint lp;
    lp.x = static_cast<float>(b->pixel % w);
    lp.y = static_cast<float>(b->pixel / w);
    lp.d =
        dense_disparity.at<float>(static_cast<int>(b->pixel / w), static_cast<int>(b->pixel % w));
    lp.X = static_cast<float>(b->p.x());
    lp.Y = static_cast<float>(b->p.y());
    lp.Z = static_cast<float>(b->p.z());
    s.points.push_back(lp);
  }
  return s;
}

Status NoiseModel::Validate() const {
  if (!std::isfinite(range_sigma_m) || range_sigma_m < 0)
    return Status::Error("NoiseModel: range_sigma_m must be finite and >= 0");
  if (!std::isfinite(disparity_sigma_px) || disparity_sigma_px < 0)
    return Status::Error("NoiseModel: disparity_sigma_px must be finite and >= 0");
  if (!(outlier_fraction >= 0 && outlier_fraction <= 1))
    return Status::Error("NoiseModel: outlier_fraction must be in [0, 1] (got " +
                         std::to_string(outlier_fraction) + ")");
  if (!std::isfinite(outlier_min_disparity) || !std::isfinite(outlier_max_disparity) ||
      !(outlier_min_disparity > 0) || !(outlier_max_disparity > outlier_min_disparity))
    return Status::Error("NoiseModel: need 0 < outlier_min_disparity < outlier_max_disparity");
  return Status::Ok();
}

Status ApplyNoise(const NoiseModel& noise, const CameraIntrinsics& camera, SparseDepth* depth) {
  DLF_RETURN_IF_ERROR(noise.Validate());
  DLF_RETURN_IF_ERROR(camera.Validate());
  DeterministicRng rng(noise.seed);
  std::vector<LidarPoint> out;
  out.reserve(depth->points.size());
  auto set_disparity = [&](LidarPoint& p, double d_new) {
    // Scale the 3D point along its ray: Z is proportional to 1 / d.
    const double scale = static_cast<double>(p.d) / d_new;
    p.X = static_cast<float>(p.X * scale);
    p.Y = static_cast<float>(p.Y * scale);
    p.Z = static_cast<float>(p.Z * scale);
    p.d = static_cast<float>(d_new);
  };
  for (LidarPoint p : depth->points) {
    if (!ValidDisparity(p.d)) continue;
    if (!std::isfinite(p.X) || !std::isfinite(p.Y) || !std::isfinite(p.Z)) {
      const Eigen::Vector3d q = camera.BackProject(p.x, p.y, p.d);
      p.X = static_cast<float>(q.x());
      p.Y = static_cast<float>(q.y());
      p.Z = static_cast<float>(q.z());
    }
    if (noise.range_sigma_m > 0) {
      const double range = Eigen::Vector3d(p.X, p.Y, p.Z).norm();
      const double noisy = range + noise.range_sigma_m * rng.Normal();
      if (!(noisy > 0) || !(range > 0)) continue;
      // d' = d * r / r' (the point moves along its ray).
      set_disparity(p, p.d * range / noisy);
    }
    if (noise.disparity_sigma_px > 0) {
      const double noisy = p.d + noise.disparity_sigma_px * rng.Normal();
      if (!(noisy > 0)) continue;
      set_disparity(p, noisy);
    }
    if (!ValidDisparity(p.d)) continue;
    out.push_back(p);
  }
  const size_t outliers = static_cast<size_t>(std::llround(noise.outlier_fraction * out.size()));
  std::vector<size_t> order(out.size());
  for (size_t i = 0; i < order.size(); ++i) order[i] = i;
  for (size_t i = 0; i < outliers; ++i) {
    const size_t j = i + static_cast<size_t>(rng.UniformIndex(order.size() - i));
    std::swap(order[i], order[j]);
    const double d = noise.outlier_min_disparity +
                     (noise.outlier_max_disparity - noise.outlier_min_disparity) * rng.Uniform01();
    set_disparity(out[order[i]], d);
  }
  depth->points = std::move(out);
  return Status::Ok();
}

}  // namespace dlf::synth
