#include <dlf/calib/alignment.h>

#include <Eigen/Geometry>
#include <opencv2/imgproc.hpp>

#include <algorithm>
#include <cmath>
#include <cstdio>
#include <memory>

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
  cv::Mat planes[3] = {mag, cv::abs(gx), cv::abs(gy)};
  for (auto& m : planes) {
    if (p99 > 0) m = cv::min(m / p99, 1.0);
    cv::GaussianBlur(m, m, cv::Size(), sigma);
  }
  cv::Mat out;
  cv::merge(planes, 3, out);
  return out;
}

float Bilinear(const cv::Mat& m, int channel, double x, double y) {
  const int x0 = static_cast<int>(std::floor(x)), y0 = static_cast<int>(std::floor(y));
  const float ax = static_cast<float>(x - x0), ay = static_cast<float>(y - y0);
  const float* r0 = m.ptr<float>(y0) + channel;
  const float* r1 = m.ptr<float>(y0 + 1) + channel;
  return (1 - ay) * ((1 - ax) * r0[3 * x0] + ax * r0[3 * x0 + 3]) +
         ay * ((1 - ax) * r1[3 * x0] + ax * r1[3 * x0 + 3]);
}

// One frame prepared for scoring: its edge-strength planes and its depth-edge points (X, Y, Z
// in the camera frame; w: the plane to read).
struct Prepared {
  cv::Mat edges;
  CameraIntrinsics camera;
  std::vector<Eigen::Vector4d> pts;
};

// Mean edge strength at the projections of R p + t over all frames' points (points
// projecting outside their image are left out; 0 when none is inside).
double Score(const std::vector<const Prepared*>& frames, const Eigen::Matrix3d& r,
             const Eigen::Vector3d& t) {
  double sum = 0;
  size_t n = 0;
  for (const Prepared* f : frames) {
    const CameraIntrinsics& cam = f->camera;
    for (const auto& p4 : f->pts) {
      const Eigen::Vector3d q = r * p4.head<3>() + t;
      if (!(q.z() > 0)) continue;
      const double x = cam.fx * q.x() / q.z() + cam.cx, y = cam.fy * q.y() / q.z() + cam.cy;
      if (!(x >= 0 && y >= 0 && x < f->edges.cols - 1 && y < f->edges.rows - 1)) continue;
      sum += Bilinear(f->edges, static_cast<int>(p4.w()), x, y);
      ++n;
    }
  }
  return n > 0 ? sum / static_cast<double>(n) : 0.0;
}

bool Usable(const LidarPoint& p) {
  return std::isfinite(p.X) && std::isfinite(p.Y) && std::isfinite(p.Z) && p.Z > 0 &&
         std::isfinite(p.x) && std::isfinite(p.y);
}

struct Search {
  Eigen::Matrix3d r = Eigen::Matrix3d::Identity();
  Eigen::Vector3d t = Eigen::Vector3d::Zero();
  double score = 0;  // at the identity
  double best = 0;   // at (r, t)
};

// Greedy search: each round tries every single-axis step on top of the perturbation found so
// far and keeps the best, while it improves the score.
Search GreedySearch(const std::vector<const Prepared*>& frames, const AlignmentOptions& options) {
  Search out;
  out.score = out.best = Score(frames, out.r, out.t);
  for (int round = 0; round < options.search_rounds; ++round) {
    double round_best = out.best;
    Eigen::Matrix3d r_best = out.r;
    Eigen::Vector3d t_best = out.t;
    auto consider = [&](const Eigen::Matrix3d& r, const Eigen::Vector3d& t) {
      const Eigen::Matrix3d rr = r * out.r;
      const Eigen::Vector3d tt = r * out.t + t;
      const double s = Score(frames, rr, tt);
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
    if (!(round_best > out.best)) break;
    out.best = round_best;
    out.r = r_best;
    out.t = t_best;
  }
  return out;
}

}  // namespace

Status AlignmentOptions::Validate() const {
  auto positive = [](const std::vector<double>& v) {
    return !v.empty() &&
           std::all_of(v.begin(), v.end(), [](double s) { return std::isfinite(s) && s > 0; });
  };
  if (neighbour_radius_px < 1)
    return Status::Error("AlignmentOptions: neighbour_radius_px must be >= 1");
  if (vertical_radius_px < 1)
    return Status::Error("AlignmentOptions: vertical_radius_px must be >= 1");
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
  if (!(std::isfinite(noise_gain) && noise_gain >= 0))
    return Status::Error("AlignmentOptions: noise_gain must be finite and >= 0");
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

namespace {

Status ValidateFrame(const cv::Mat& image, const CameraIntrinsics& camera) {
  DLF_RETURN_IF_ERROR(camera.Validate());
  if (image.empty() || (image.type() != CV_8UC1 && image.type() != CV_8UC3) || image.rows < 3 ||
      image.cols < 3)
    return Status::Error("CheckLidarAlignment: need a CV_8UC1 or CV_8UC3 image of at least 3x3");
  return Status::Ok();
}

// Depth edges at the given calibration: a point whose nearest neighbour in one of the four
// directions (left, right, up, down: the first of the next neighbour_radius_px pixel steps with
// a point, in a band of +-1 px across) is more than depth_jump times farther. Each pixel keeps
// its nearest point (what the camera would see). A point with a jump only across (left or
// right) is scored on the image's horizontal gradient, only along (up or down) on the vertical
// one, both on the gradient magnitude.
Prepared Prepare(const cv::Mat& image, const CameraIntrinsics& camera,
                 const std::vector<LidarPoint>& points, const AlignmentOptions& options) {
  const int w = image.cols, h = image.rows;
  cv::Mat zmin(h, w, CV_32F, cv::Scalar(0));
  auto pixel = [&](const LidarPoint& p, int* c, int* r) {
    *c = static_cast<int>(std::lround(p.x));
    *r = static_cast<int>(std::lround(p.y));
    return *c >= 0 && *c < w && *r >= 0 && *r < h;
  };
  for (const auto& p : points) {
    int c, r;
    if (!Usable(p) || !pixel(p, &c, &r)) continue;
    float& z = zmin.at<float>(r, c);
    if (z == 0 || p.Z < z) z = p.Z;
  }
  const int radius = options.neighbour_radius_px;
  // The largest Z of the first step in direction (dc, dr) from (c, r) that has a point; 0 if
  // none within the radius.
  auto neighbour = [&](int c, int r, int dc, int dr) {
    const int steps = dr != 0 ? std::min(radius, options.vertical_radius_px) : radius;
    for (int k = 1; k <= steps; ++k) {
      float zmax = 0;
      for (int b = -1; b <= 1; ++b) {
        const int cc = c + k * dc + b * dr, rr = r + k * dr + b * dc;
        if (cc >= 0 && cc < w && rr >= 0 && rr < h) zmax = std::max(zmax, zmin.at<float>(rr, cc));
      }
      if (zmax > 0) return zmax;
    }
    return 0.f;
  };
  Prepared out;
  out.camera = camera;
  for (const auto& p : points) {
    int c, r;
    if (!Usable(p) || !pixel(p, &c, &r) || zmin.at<float>(r, c) != p.Z) continue;
    const float jump = static_cast<float>(options.depth_jump) * p.Z;
    const bool across = neighbour(c, r, -1, 0) > jump || neighbour(c, r, 1, 0) > jump;
    const bool along = neighbour(c, r, 0, -1) > jump || neighbour(c, r, 0, 1) > jump;
    if (across || along) out.pts.emplace_back(p.X, p.Y, p.Z, across && along ? 0 : across ? 1 : 2);
  }
  if (!out.pts.empty()) out.edges = EdgeStrength(image, options.edge_blur_sigma_px);
  return out;
}

AlignmentCheck PooledCheck(const std::vector<const Prepared*>& prepared,
                           const AlignmentOptions& options) {
  AlignmentCheck check;
  std::vector<const Prepared*> frames;
  for (const Prepared* f : prepared)
    if (!f->pts.empty()) frames.push_back(f);
  check.frames = static_cast<int>(frames.size());
  int scored = 0;
  for (const Prepared* f : frames) scored += static_cast<int>(f->pts.size());
  check.edge_points = scored;
  if (scored < options.min_edge_points) return check;
  check.checked = true;
  const Search s = GreedySearch(frames, options);
  check.score = s.score;
  double image_mean = 0;
  for (const Prepared* f : frames) {
    const cv::Scalar m = cv::mean(f->edges);
    double sum = 0;
    for (const auto& p : f->pts) sum += m[static_cast<int>(p.w())];
    image_mean += sum / static_cast<double>(scored);
  }
  check.lift = image_mean > 0 ? check.score / image_mean : 0.0;
  const Eigen::AngleAxisd aa(s.r);
  check.best_rotation_deg = aa.angle() * 180 / kPi * aa.axis();
  if (aa.angle() == 0) check.best_rotation_deg.setZero();
  check.best_translation_m = s.t;
  check.gain = check.score > 0 ? s.best / check.score : 1.0;
  check.warn_threshold =
      std::max(options.warn_gain, 1 + options.noise_gain / std::sqrt(static_cast<double>(scored)));
  check.looks_wrong = check.gain >= check.warn_threshold;
  return check;
}

}  // namespace

struct AlignmentPool::Frame {
  Prepared prepared;
};

AlignmentPool::AlignmentPool(const AlignmentOptions& options) : options_(options) {}
AlignmentPool::~AlignmentPool() = default;
AlignmentPool::AlignmentPool(const AlignmentPool&) = default;
AlignmentPool& AlignmentPool::operator=(const AlignmentPool&) = default;

Status AlignmentPool::Add(const cv::Mat& image, const CameraIntrinsics& camera,
                          const std::vector<LidarPoint>& points) {
  DLF_RETURN_IF_ERROR(options_.Validate());
  DLF_RETURN_IF_ERROR(ValidateFrame(image, camera));
  auto f = std::make_shared<Frame>();
  f->prepared = Prepare(image, camera, points, options_);
  frames_.push_back(std::move(f));
  return Status::Ok();
}

void AlignmentPool::Merge(const AlignmentPool& other) {
  frames_.insert(frames_.end(), other.frames_.begin(), other.frames_.end());
}

Result<AlignmentCheck> AlignmentPool::Check() const {
  DLF_RETURN_IF_ERROR(options_.Validate());
  std::vector<const Prepared*> prepared;
  for (const auto& f : frames_) prepared.push_back(&f->prepared);
  return PooledCheck(prepared, options_);
}

Result<AlignmentCheck> CheckLidarAlignment(const cv::Mat& image, const CameraIntrinsics& camera,
                                           const std::vector<LidarPoint>& points,
                                           const AlignmentOptions& options) {
  AlignmentPool pool(options);
  DLF_RETURN_IF_ERROR(pool.Add(image, camera, points));
  return pool.Check();
}

Result<AlignmentCheck> CheckLidarAlignment(const std::vector<AlignmentFrame>& frames,
                                           const AlignmentOptions& options) {
  DLF_RETURN_IF_ERROR(options.Validate());
  AlignmentPool pool(options);
  for (size_t i = 0; i < frames.size(); ++i) {
    const Status st = pool.Add(frames[i].image, frames[i].camera, frames[i].points);
    if (!st.ok()) return Status::Error("frame " + std::to_string(i) + ": " + st.message());
  }
  return pool.Check();
}

}  // namespace dlf::calib
