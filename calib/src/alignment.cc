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

// A contour across the gap between two rings: the near point and the farther point next to
// it above or below (camera frame). The image's horizontal edge lies somewhere between their
// projections.
struct Gap {
  Eigen::Vector3d near, far;
};

// One frame prepared for scoring: its edge-strength planes, its depth-edge points (X, Y, Z
// in the camera frame; w: the plane to read) and its gap contours.
struct Prepared {
  cv::Mat edges;
  CameraIntrinsics camera;
  std::vector<Eigen::Vector4d> pts;
  std::vector<Gap> gaps;
  size_t items() const { return pts.size() + gaps.size(); }
};

// What a search scores: the depth-edge points or the gap contours.
enum class Items { kEdges, kGaps };

// Mean over all frames' depth-edge points (or gap contours), moved by R p + t, of the edge
// strength at a point's projection (of the strongest horizontal edge, on the vertical gradient
// plane, on the segment between a gap's two projections, sampled every pixel or closer). Items
// projecting outside their image are left out; 0 when none is inside.
double Score(const std::vector<const Prepared*>& frames, Items items, const Eigen::Matrix3d& r,
             const Eigen::Vector3d& t) {
  double sum = 0;
  size_t n = 0;
  for (const Prepared* f : frames) {
    const CameraIntrinsics& cam = f->camera;
    auto project = [&](const Eigen::Vector3d& p, Eigen::Vector2d* xy) {
      const Eigen::Vector3d q = r * p + t;
      if (!(q.z() > 0)) return false;
      *xy = {cam.fx * q.x() / q.z() + cam.cx, cam.fy * q.y() / q.z() + cam.cy};
      return xy->x() >= 0 && xy->y() >= 0 && xy->x() < f->edges.cols - 1 &&
             xy->y() < f->edges.rows - 1;
    };
    Eigen::Vector2d a, b;
    if (items == Items::kEdges) {
      for (const auto& p4 : f->pts) {
        if (!project(p4.head<3>(), &a)) continue;
        sum += Bilinear(f->edges, static_cast<int>(p4.w()), a.x(), a.y());
        ++n;
      }
      continue;
    }
    for (const Gap& g : f->gaps) {
      if (!project(g.near, &a) || !project(g.far, &b)) continue;
      const int steps = std::max(1, static_cast<int>(std::ceil((b - a).norm())));
      float best = 0;
      for (int k = 0; k <= steps; ++k) {
        const Eigen::Vector2d c = a + (b - a) * (static_cast<double>(k) / steps);
        best = std::max(best, Bilinear(f->edges, 2, c.x(), c.y()));
      }
      sum += best;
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
Search GreedySearch(const std::vector<const Prepared*>& frames, Items items,
                    const AlignmentOptions& options) {
  Search out;
  out.score = out.best = Score(frames, items, out.r, out.t);
  for (int round = 0; round < options.search_rounds; ++round) {
    double round_best = out.best;
    Eigen::Matrix3d r_best = out.r;
    Eigen::Vector3d t_best = out.t;
    auto consider = [&](const Eigen::Matrix3d& r, const Eigen::Vector3d& t) {
      const Eigen::Matrix3d rr = r * out.r;
      const Eigen::Vector3d tt = r * out.t + t;
      const double s = Score(frames, items, rr, tt);
      if (s > round_best) {
        round_best = s;
        r_best = rr;
        t_best = tt;
      }
    };
    // Gap contours see vertical misalignments only: rotations about x and z, moves along y.
    const bool gaps = items == Items::kGaps;
    for (int axis = 0; axis < 3; ++axis)
      for (double step : options.rotation_steps_deg)
        for (double sign : {-1.0, 1.0})
          if (!gaps || axis != 1)
            consider(Eigen::AngleAxisd(sign * step * kPi / 180, Eigen::Vector3d::Unit(axis))
                         .toRotationMatrix(),
                     Eigen::Vector3d::Zero());
    for (int axis = gaps ? 1 : 0; axis < 2; ++axis)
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
  if (gap_radius_px < 0) return Status::Error("AlignmentOptions: gap_radius_px must be >= 0");
  if (!(std::isfinite(gap_warn_gain) && gap_warn_gain > 1))
    return Status::Error("AlignmentOptions: gap_warn_gain must be finite and > 1");
  if (!(std::isfinite(gap_noise_gain) && gap_noise_gain >= 0))
    return Status::Error("AlignmentOptions: gap_noise_gain must be finite and >= 0");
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

bool AlignmentCheck::GapsDecide() const {
  if (!gaps.looks_wrong) return false;
  const bool edges_wrong = edges_checked && gain >= warn_threshold;
  return !edges_wrong ||
         (gaps.gain - 1) / (gaps.warn_threshold - 1) > (gain - 1) / (warn_threshold - 1);
}

std::string AlignmentCheck::BestPerturbationText() const {
  static const char* kAxis[3] = {"x", "y", "z"};
  const bool g = GapsDecide();
  const Eigen::Vector3d& best_rotation_deg = g ? gaps.best_rotation_deg : this->best_rotation_deg;
  const Eigen::Vector3d& best_translation_m =
      g ? gaps.best_translation_m : this->best_translation_m;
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
// one, both on the gradient magnitude. A point with no point within vertical_radius_px above
// (below) whose next point above (below), within gap_radius_px, is more than depth_jump times
// farther gives a gap contour.
Prepared Prepare(const cv::Mat& image, const CameraIntrinsics& camera,
                 const std::vector<LidarPoint>& points, const AlignmentOptions& options) {
  const int w = image.cols, h = image.rows;
  cv::Mat nearest(h, w, CV_32S, cv::Scalar(-1));  // index of each pixel's nearest point
  auto pixel = [&](const LidarPoint& p, int* c, int* r) {
    *c = static_cast<int>(std::lround(p.x));
    *r = static_cast<int>(std::lround(p.y));
    return *c >= 0 && *c < w && *r >= 0 && *r < h;
  };
  for (size_t i = 0; i < points.size(); ++i) {
    const LidarPoint& p = points[i];
    int c, r;
    if (!Usable(p) || !pixel(p, &c, &r)) continue;
    int& k = nearest.at<int>(r, c);
    if (k < 0 || p.Z < points[static_cast<size_t>(k)].Z) k = static_cast<int>(i);
  }
  // The farthest point of the first of steps first..last in direction (dc, dr) from (c, r)
  // that has a point (a band of +-1 px across); -1 if none.
  auto neighbour = [&](int c, int r, int dc, int dr, int first, int last) {
    for (int k = first; k <= last; ++k) {
      int far = -1;
      for (int b = -1; b <= 1; ++b) {
        const int cc = c + k * dc + b * dr, rr = r + k * dr + b * dc;
        if (cc < 0 || cc >= w || rr < 0 || rr >= h) continue;
        const int i = nearest.at<int>(rr, cc);
        if (i >= 0 &&
            (far < 0 || points[static_cast<size_t>(i)].Z > points[static_cast<size_t>(far)].Z))
          far = i;
      }
      if (far >= 0) return far;
    }
    return -1;
  };
  // Across a gap: the first of steps first..last up (dr = -1) or down from (c, r) that has a
  // point in columns c - 1 .. c + 1, that in column c, else the nearer of the other two (so
  // that a point at a box's side does not see the background beside the box); -1 if none.
  auto across_gap = [&](int c, int r, int dr, int first, int last) {
    for (int k = first; k <= last; ++k) {
      const int rr = r + k * dr;
      if (rr < 0 || rr >= h) return -1;
      if (nearest.at<int>(rr, c) >= 0) return nearest.at<int>(rr, c);
      int best = -1;
      for (int cc : {c - 1, c + 1}) {
        if (cc < 0 || cc >= w) continue;
        const int i = nearest.at<int>(rr, cc);
        if (i >= 0 &&
            (best < 0 || points[static_cast<size_t>(i)].Z < points[static_cast<size_t>(best)].Z))
          best = i;
      }
      if (best >= 0) return best;
    }
    return -1;
  };
  const int radius = options.neighbour_radius_px;
  const int vertical = std::min(radius, options.vertical_radius_px);
  // Gap contours only from a ring scan: most points have a neighbour left or right within
  // vertical_radius_px and none above or below (a dense scan's holes and a sparse uniform
  // sample's spacing are no ring gaps).
  size_t usable = 0, on_rings = 0;
  for (size_t i = 0; i < points.size(); ++i) {
    int c, r;
    if (!Usable(points[i]) || !pixel(points[i], &c, &r) ||
        nearest.at<int>(r, c) != static_cast<int>(i))
      continue;
    ++usable;
    if ((neighbour(c, r, -1, 0, 1, vertical) >= 0 || neighbour(c, r, 1, 0, 1, vertical) >= 0) &&
        neighbour(c, r, 0, -1, 1, vertical) < 0 && neighbour(c, r, 0, 1, 1, vertical) < 0)
      ++on_rings;
  }
  const bool ring_scan = options.gap_radius_px > vertical && 2 * on_rings > usable;
  Prepared out;
  out.camera = camera;
  for (size_t i = 0; i < points.size(); ++i) {
    const LidarPoint& p = points[i];
    int c, r;
    if (!Usable(p) || !pixel(p, &c, &r) || nearest.at<int>(r, c) != static_cast<int>(i)) continue;
    const float jump = static_cast<float>(options.depth_jump) * p.Z;
    auto farther = [&](int k) { return k >= 0 && points[static_cast<size_t>(k)].Z > jump; };
    const bool across =
        farther(neighbour(c, r, -1, 0, 1, radius)) || farther(neighbour(c, r, 1, 0, 1, radius));
    bool along = false;
    for (int dr : {-1, 1}) {
      const int k = neighbour(c, r, 0, dr, 1, vertical);
      if (k >= 0) {
        along = along || farther(k);
        continue;
      }
      if (!ring_scan) continue;
      // The far point must also leave the near surface: farther by depth_jump than the
      // plane through the near point and its neighbour on the other side predicts (inverse
      // depth is linear in the row along a column on a plane), so that a road or a wall seen
      // at a grazing angle, whose next ring is farther too, is no contour.
      const int g = across_gap(c, r, dr, vertical + 1, options.gap_radius_px);
      const int o = across_gap(c, r, -dr, 1, options.gap_radius_px);
      if (!farther(g) || o < 0) continue;
      const LidarPoint& q = points[static_cast<size_t>(g)];
      const LidarPoint& b = points[static_cast<size_t>(o)];
      const double dy_b = b.y - p.y, dy_q = q.y - p.y;
      if (!(std::abs(dy_b) > 0.5 && std::abs(dy_q) > 0.5)) continue;
      const double inv_p = 1.0 / p.Z, inv_b = 1.0 / b.Z;
      const double inv_plane = inv_p + (inv_p - inv_b) * (dy_q / -dy_b);
      if (inv_plane > 0 && q.Z > options.depth_jump / inv_plane)
        out.gaps.push_back({{p.X, p.Y, p.Z}, {q.X, q.Y, q.Z}});
    }
    if (across || along) out.pts.emplace_back(p.X, p.Y, p.Z, across && along ? 0 : across ? 1 : 2);
  }
  if (out.items() > 0) out.edges = EdgeStrength(image, options.edge_blur_sigma_px);
  return out;
}

AlignmentCheck PooledCheck(const std::vector<const Prepared*>& prepared,
                           const AlignmentOptions& options) {
  AlignmentCheck check;
  std::vector<const Prepared*> frames;
  for (const Prepared* f : prepared)
    if (f->items() > 0) frames.push_back(f);
  check.frames = static_cast<int>(frames.size());
  int scored = 0, gaps = 0;
  for (const Prepared* f : frames) {
    scored += static_cast<int>(f->pts.size());
    gaps += static_cast<int>(f->gaps.size());
  }
  check.edge_points = scored;
  check.gaps.contours = gaps;
  auto threshold = [&](int n) {
    return std::max(options.warn_gain, 1 + options.noise_gain / std::sqrt(static_cast<double>(n)));
  };
  auto rotation_deg = [](const Eigen::Matrix3d& r) {
    const Eigen::AngleAxisd aa(r);
    return aa.angle() == 0 ? Eigen::Vector3d::Zero().eval()
                           : (aa.angle() * 180 / kPi * aa.axis()).eval();
  };
  if (scored >= options.min_edge_points) {
    check.edges_checked = true;
    const Search s = GreedySearch(frames, Items::kEdges, options);
    check.score = s.score;
    double image_mean = 0;
    for (const Prepared* f : frames) {
      const cv::Scalar m = cv::mean(f->edges);
      double sum = 0;
      for (const auto& p : f->pts) sum += m[static_cast<int>(p.w())];
      image_mean += sum / static_cast<double>(scored);
    }
    check.lift = image_mean > 0 ? check.score / image_mean : 0.0;
    check.best_rotation_deg = rotation_deg(s.r);
    check.best_translation_m = s.t;
    check.gain = check.score > 0 ? s.best / check.score : 1.0;
    check.warn_threshold = threshold(scored);
    check.looks_wrong = check.gain >= check.warn_threshold;
  }
  GapCheck& g = check.gaps;
  if (gaps >= options.min_edge_points) {
    g.checked = true;
    const Search s = GreedySearch(frames, Items::kGaps, options);
    g.best_rotation_deg = rotation_deg(s.r);
    g.best_translation_m = s.t;
    g.gain = s.score > 0 ? s.best / s.score : 1.0;
    g.warn_threshold = std::max(options.gap_warn_gain,
                                1 + options.gap_noise_gain / std::sqrt(static_cast<double>(gaps)));
    g.looks_wrong = g.gain >= g.warn_threshold;
  }
  check.checked = check.edges_checked || g.checked;
  check.looks_wrong = check.looks_wrong || g.looks_wrong;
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
