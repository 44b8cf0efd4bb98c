#include <dlf/calib/alignment.h>

#include <Eigen/Geometry>
#include <opencv2/imgproc.hpp>

#include <algorithm>
#include <cmath>
#include <cstdio>

namespace dlf::calib {
namespace {

constexpr double kPi = 3.14159265358979323846;

// Gradient magnitude (Sobel 3x3) of the grey image, divided by its 99th percentile and
// clipped to 1 (so a few very strong edges do not dominate), then blurred.
cv::Mat EdgeStrength(const cv::Mat& image, double sigma) {
  cv::Mat grey;
  if (image.channels() == 3) {
    cv::Mat f;
    image.convertTo(f, CV_32FC3);
    cv::transform(f, grey, cv::Matx13f(1.f / 3, 1.f / 3, 1.f / 3));
  } else {
    image.convertTo(grey, CV_32F);
  }
  cv::Mat gx, gy, mag;
  cv::Sobel(grey, gx, CV_32F, 1, 0, 3);
  cv::Sobel(grey, gy, CV_32F, 0, 1, 3);
  cv::magnitude(gx, gy, mag);
  std::vector<float> values(mag.begin<float>(), mag.end<float>());
  const size_t k = std::min(values.size() - 1, static_cast<size_t>(0.99 * values.size()));
  std::nth_element(values.begin(), values.begin() + static_cast<std::ptrdiff_t>(k), values.end());
  const float p99 = values[k];
  if (p99 > 0) mag = cv::min(mag / p99, 1.0);
  cv::GaussianBlur(mag, mag, cv::Size(), sigma);
  return mag;
}

float Bilinear(const cv::Mat& m, double x, double y) {
  const int x0 = static_cast<int>(std::floor(x)), y0 = static_cast<int>(std::floor(y));
  const float ax = static_cast<float>(x - x0), ay = static_cast<float>(y - y0);
  const float* r0 = m.ptr<float>(y0);
  const float* r1 = m.ptr<float>(y0 + 1);
  return (1 - ay) * ((1 - ax) * r0[x0] + ax * r0[x0 + 1]) +
         ay * ((1 - ax) * r1[x0] + ax * r1[x0 + 1]);
}

// Mean edge strength at the projections of R p + t (points projecting outside the image are
// left out; 0 when none is inside).
double Score(const cv::Mat& edges, const CameraIntrinsics& cam,
             const std::vector<Eigen::Vector3d>& pts, const Eigen::Matrix3d& r,
             const Eigen::Vector3d& t) {
  double sum = 0;
  size_t n = 0;
  for (const auto& p : pts) {
    const Eigen::Vector3d q = r * p + t;
    if (!(q.z() > 0)) continue;
    const double x = cam.fx * q.x() / q.z() + cam.cx, y = cam.fy * q.y() / q.z() + cam.cy;
    if (!(x >= 0 && y >= 0 && x < edges.cols - 1 && y < edges.rows - 1)) continue;
    sum += Bilinear(edges, x, y);
    ++n;
  }
  return n > 0 ? sum / static_cast<double>(n) : 0.0;
}

bool Usable(const LidarPoint& p) {
  return std::isfinite(p.X) && std::isfinite(p.Y) && std::isfinite(p.Z) && p.Z > 0 &&
         std::isfinite(p.x) && std::isfinite(p.y);
}

}  // namespace

Status AlignmentOptions::Validate() const {
  auto positive = [](const std::vector<double>& v) {
    return !v.empty() &&
           std::all_of(v.begin(), v.end(), [](double s) { return std::isfinite(s) && s > 0; });
  };
  if (neighbour_radius_px < 1)
    return Status::Error("AlignmentOptions: neighbour_radius_px must be >= 1");
  if (!(std::isfinite(depth_jump) && depth_jump > 1))
    return Status::Error("AlignmentOptions: depth_jump must be finite and > 1");
  if (!(std::isfinite(edge_blur_sigma_px) && edge_blur_sigma_px > 0))
    return Status::Error("AlignmentOptions: edge_blur_sigma_px must be finite and > 0");
  if (!positive(rotation_steps_deg) || !positive(translation_steps_m))
    return Status::Error(
        "AlignmentOptions: rotation_steps_deg and translation_steps_m need values, all > 0");
  if (search_rounds < 1) return Status::Error("AlignmentOptions: search_rounds must be >= 1");
  if (min_edge_points < 1) return Status::Error("AlignmentOptions: min_edge_points must be >= 1");
  if (!(std::isfinite(warn_gain) && warn_gain > 1))
    return Status::Error("AlignmentOptions: warn_gain must be finite and > 1");
  return Status::Ok();
}

std::string AlignmentCheck::BestPerturbationText() const {
  static const char* kAxis[3] = {"x", "y", "z"};
  auto single = [](const Eigen::Vector3d& v, int* axis) {
    int n = 0;
    for (int a = 0; a < 3; ++a)
      if (std::abs(v[a]) > 1e-9) {
        ++n;
        *axis = a;
      }
    return n;
  };
  int ra = -1, ta = -1;
  const int nr = single(best_rotation_deg, &ra), nt = single(best_translation_m, &ta);
  char buf[240];
  if (nr == 1 && nt == 0) {
    std::snprintf(buf, sizeof buf, "rotating the scan by %+.2f degrees about the camera's %s axis",
                  best_rotation_deg[ra], kAxis[ra]);
    return buf;
  }
  if (nr == 0 && nt == 1) {
    std::snprintf(buf, sizeof buf, "moving the scan by %+.2f m along the camera's %s axis",
                  best_translation_m[ta], kAxis[ta]);
    return buf;
  }
  std::string text;
  if (nr > 0) {
    std::snprintf(
        buf, sizeof buf,
        "rotating the scan by (%+.2f, %+.2f, %+.2f) degrees (rotation vector, camera axes)",
        best_rotation_deg.x(), best_rotation_deg.y(), best_rotation_deg.z());
    text = buf;
  }
  if (nt > 0) {
    std::snprintf(buf, sizeof buf, "%s by (%+.2f, %+.2f, %+.2f) m",
                  nr > 0 ? " and moving it" : "moving the scan", best_translation_m.x(),
                  best_translation_m.y(), best_translation_m.z());
    text += buf;
  }
  return text;
}

Result<AlignmentCheck> CheckLidarAlignment(const cv::Mat& image, const CameraIntrinsics& camera,
                                           const std::vector<LidarPoint>& points,
                                           const AlignmentOptions& options) {
  DLF_RETURN_IF_ERROR(options.Validate());
  DLF_RETURN_IF_ERROR(camera.Validate());
  if (image.empty() || (image.type() != CV_8UC1 && image.type() != CV_8UC3) || image.rows < 3 ||
      image.cols < 3)
    return Status::Error("CheckLidarAlignment: need a CV_8UC1 or CV_8UC3 image of at least 3x3");
  const int w = image.cols, h = image.rows;

  // Depth edges at the given calibration: the largest Z per pixel, dilated over the
  // neighbourhood, against each point's own Z.
  cv::Mat zmax(h, w, CV_32F, cv::Scalar(0));
  auto pixel = [&](const LidarPoint& p, int* c, int* r) {
    *c = static_cast<int>(std::lround(p.x));
    *r = static_cast<int>(std::lround(p.y));
    return *c >= 0 && *c < w && *r >= 0 && *r < h;
  };
  for (const auto& p : points) {
    int c, r;
    if (Usable(p) && pixel(p, &c, &r)) zmax.at<float>(r, c) = std::max(zmax.at<float>(r, c), p.Z);
  }
  const int side = 2 * options.neighbour_radius_px + 1;
  cv::dilate(zmax, zmax, cv::Mat::ones(side, side, CV_8U));
  std::vector<Eigen::Vector3d> edge_points;
  for (const auto& p : points) {
    int c, r;
    if (Usable(p) && pixel(p, &c, &r) && zmax.at<float>(r, c) > options.depth_jump * p.Z)
      edge_points.emplace_back(p.X, p.Y, p.Z);
  }
  AlignmentCheck check;
  check.edge_points = static_cast<int>(edge_points.size());
  if (check.edge_points < options.min_edge_points) return check;

  const cv::Mat edges = EdgeStrength(image, options.edge_blur_sigma_px);
  const double image_mean = cv::mean(edges)[0];
  check.checked = true;
  check.score =
      Score(edges, camera, edge_points, Eigen::Matrix3d::Identity(), Eigen::Vector3d::Zero());
  check.lift = image_mean > 0 ? check.score / image_mean : 0.0;
  // Greedy search: each round tries every single-axis step on top of the perturbation found so
  // far and keeps the best, while it improves the score.
  double best = check.score;
  Eigen::Matrix3d r_acc = Eigen::Matrix3d::Identity();
  Eigen::Vector3d t_acc = Eigen::Vector3d::Zero();
  for (int round = 0; round < options.search_rounds; ++round) {
    double round_best = best;
    Eigen::Matrix3d r_best = r_acc;
    Eigen::Vector3d t_best = t_acc;
    auto consider = [&](const Eigen::Matrix3d& r, const Eigen::Vector3d& t) {
      const Eigen::Matrix3d rr = r * r_acc;
      const Eigen::Vector3d tt = r * t_acc + t;
      const double s = Score(edges, camera, edge_points, rr, tt);
      if (s > round_best) {
        round_best = s;
        r_best = rr;
        t_best = tt;
      }
    };
    for (int axis = 0; axis < 3; ++axis)
      for (double step : options.rotation_steps_deg)
        for (double sign : {-1.0, 1.0})
          consider(Eigen::AngleAxisd(sign * step * kPi / 180, Eigen::Vector3d::Unit(axis))
                       .toRotationMatrix(),
                   Eigen::Vector3d::Zero());
    for (int axis = 0; axis < 2; ++axis)
      for (double step : options.translation_steps_m)
        for (double sign : {-1.0, 1.0})
          consider(Eigen::Matrix3d::Identity(), sign * step * Eigen::Vector3d::Unit(axis));
    if (!(round_best > best)) break;
    best = round_best;
    r_acc = r_best;
    t_acc = t_best;
  }
  const Eigen::AngleAxisd aa(r_acc);
  check.best_rotation_deg = aa.angle() * 180 / kPi * aa.axis();
  if (aa.angle() == 0) check.best_rotation_deg.setZero();
  check.best_translation_m = t_acc;
  check.gain = check.score > 0 ? best / check.score : 1.0;
  check.looks_wrong = check.gain >= options.warn_gain;
  return check;
}

}  // namespace dlf::calib
