#include <dlf/refinement/refinement.h>

#include <dlf/core/nearest_fill.h>
#include <dlf/refinement/ego_motion.h>

#include "constants.h"
#include "cost_functions.h"
#include "level.h"
#include "level_problem.h"
#include "scene_model.h"

#include <ceres/autodiff_cost_function.h>
#include <ceres/context.h>
#include <ceres/loss_function.h>
#include <ceres/problem.h>
#include <ceres/solver.h>

#include <opencv2/imgproc.hpp>

#include <algorithm>
#include <chrono>
#include <cmath>
#include <cstdio>
#include <cstdlib>
#include <deque>
#include <limits>
#include <memory>
#include <optional>
#include <sstream>

namespace dlf::refinement {
namespace {

using internal::FloatGrid;
using internal::Interpolator;
using internal::Level;
using namespace internal;  // pyramid helpers of level.h
using Clock = std::chrono::steady_clock;

double Seconds(Clock::time_point a) {
  return std::chrono::duration<double>(Clock::now() - a).count();
}

std::string Num(double v) {
  std::ostringstream s;
  s << v;
  return s.str();
}

// Replaces NaN/Inf pixels of `m` (CV_32FC1) by the value of the nearest finite pixel.
// Returns the number of filled pixels; -1 when no pixel is finite.
int FillNearest(cv::Mat& m) {
  cv::Mat finite(m.size(), CV_8UC1);
  for (int r = 0; r < m.rows; ++r)
    for (int c = 0; c < m.cols; ++c) finite.at<uchar>(r, c) = std::isfinite(m.at<float>(r, c));
  return FillFromNearestKept(finite, &m);
}

// RefinementOptions::flow_selection: per pixel, the candidate flow with the lowest
// window-averaged photometric cost wins: the refined flow (ties), the initial flow, and when
// given the rigid flow of the estimated ego-motion at the refined d0 (its d1 comes with it).
// Returns the number of pixels that took the initial flow; *rigid_pixels those that took the
// rigid one.
int SelectFlow(const Level& L, const SceneFlow* rigid, const RefinementOptions& o,
               const cv::Mat* labels, SceneFlow* refined, int* rigid_pixels) {
  const SceneFlow& init = L.init;
  const int radius = o.flow_selection_radius;
  const cv::Mat ci = WindowMean(L.init_cost, radius);
  const cv::Mat cr = WindowMean(PhotometricCostMap(L, refined->u, refined->v, o), radius);
  cv::Mat cg;
  if (rigid) {
    // Rigid flow is NaN where d0 is invalid or the point passes behind the camera: those
    // pixels cannot take it (cost +inf before the window, so no window containing them wins).
    cv::Mat ru, rv;
    cv::Mat bad = FiniteRigidFlow(*rigid, &ru, &rv);
    if (L.has_d1) {
      // Static check with the t+1 LiDAR: a static point must be where the motion puts it with
      // the disparity it predicts; a moving object's pixel meets other depths there.
      cv::Mat d1s, c1s;
      SampleD1AtTargets(L, ru, rv, &d1s, &c1s);
      ParallelRows(L.h, [&](int r) {
        for (int c = 0; c < L.w; ++c) {
          const float d = rigid->d1.at<float>(r, c);
          if (c1s.at<float>(r, c) > internal::kMinAnchorConfidence &&
              !(std::abs(d1s.at<float>(r, c) - d) <=
                std::max(o.flow_selection_rigid_disparity_px,
                         static_cast<float>(internal::kRelativeDisparityTolerance) * d)))
            bad.at<uchar>(r, c) = 255;
        }
      });
    }
    cv::Mat c = PhotometricCostMap(L, ru, rv, o);
    c.setTo(std::numeric_limits<float>::infinity(), bad);
    cg = WindowMean(c, radius);
  }
  int kept = 0;
  *rigid_pixels = 0;
  for (int r = 0; r < L.h; ++r)
    for (int c = 0; c < L.w; ++c) {
      if (labels && labels->at<int>(r, c) >= 0)
        continue;  // the scene model's rigid pixels keep their motion
      const float e_ref = cr.at<float>(r, c), e_init = ci.at<float>(r, c);
      const float e_rigid = rigid ? cg.at<float>(r, c) : std::numeric_limits<float>::infinity();
      if (e_rigid < e_ref && e_rigid < e_init) {
        refined->u.at<float>(r, c) = rigid->u.at<float>(r, c);
        refined->v.at<float>(r, c) = rigid->v.at<float>(r, c);
        refined->d1.at<float>(r, c) = rigid->d1.at<float>(r, c);
        ++*rigid_pixels;
      } else if (e_init < e_ref) {
        refined->u.at<float>(r, c) = init.u.at<float>(r, c);
        refined->v.at<float>(r, c) = init.v.at<float>(r, c);
        ++kept;
      }
    }
  return kept;
}

// Builds and solves one level's problem (level_problem.h) in place in x.
LevelSummary SolveLevel(const Level& L, const RefinementOptions& o, const SceneFlow* rigid,
                        const cv::Mat* static_mask, const RigidLevel* rl, int iterations,
                        double time_limit, ceres::Context* context, std::vector<double>& x) {
  LevelSummary ls;
  ls.width = L.w;
  ls.height = L.h;
  const auto t0 = Clock::now();
  ceres::Solver::Summary sum;
  {  // the problem's destruction counts in the level's time
    LevelProblem level(L, o, rigid, static_mask, rl, x, context);
    level.Build();
    ls.build_seconds = Seconds(t0);
    ceres::Solve(LevelSolverOptions(o, iterations, time_limit), &level.problem(), &sum);
    ls.parameter_blocks = level.problem().NumParameterBlocks();
    ls.residual_blocks = level.problem().NumResidualBlocks();
  }
  if (o.keep_solver_reports) ls.solver_report = sum.FullReport();
  ls.solve_seconds = sum.total_time_in_seconds;
  ls.iterations = static_cast<int>(sum.iterations.size()) - 1;
  ls.initial_cost = sum.initial_cost;
  ls.final_cost = sum.final_cost;
  ls.termination =
      std::string(ceres::TerminationTypeToString(sum.termination_type)) + ": " + sum.message;
  ls.seconds = Seconds(t0);
  return ls;
}

void FlowToVector(const SceneFlow& s, std::vector<double>* x) {
  const int n = s.width() * s.height();
  x->resize(4 * static_cast<size_t>(n));
  const float* p[4] = {s.u.ptr<float>(), s.v.ptr<float>(), s.d0.ptr<float>(), s.d1.ptr<float>()};
  for (int i = 0; i < n; ++i)
    for (int k = 0; k < 4; ++k) (*x)[4 * static_cast<size_t>(i) + k] = p[k][i];
}

SceneFlow VectorToFlow(const std::vector<double>& x, int w, int h) {
  SceneFlow s = SceneFlow::Create(h, w, 0.0f);
  float* p[4] = {s.u.ptr<float>(), s.v.ptr<float>(), s.d0.ptr<float>(), s.d1.ptr<float>()};
  for (int i = 0; i < w * h; ++i)
    for (int k = 0; k < 4; ++k) p[k][i] = static_cast<float>(x[4 * static_cast<size_t>(i) + k]);
  return s;
}

Status CheckMap(const cv::Mat& m, int type, const cv::Size& size, const std::string& name) {
  if (m.empty()) return Status::Error("Refine: " + name + " is empty");
  if (m.type() != type) return Status::Error("Refine: " + name + " has the wrong pixel type");
  if (m.size() != size)
    return Status::Error("Refine: " + name + " is " + std::to_string(m.cols) + "x" +
                         std::to_string(m.rows) + " but image0 is " + std::to_string(size.width) +
                         "x" + std::to_string(size.height));
  return Status::Ok();
}

// Median over the LiDAR points of the image displacement the camera translation alone causes.
double MedianParallax(const SparseDepth& lidar0, const EgoMotion& m,
                      const calib::CameraIntrinsics& cam) {
  std::vector<double> px;
  for (const LidarPoint& p : lidar0.points) {
    if (!(p.d > 0) || !std::isfinite(p.d)) continue;
    const Eigen::Vector3d a = m.rotation * cam.BackProject(p.x, p.y, p.d), b = a + m.translation;
    if (!(a.z() > 1e-3) || !(b.z() > 1e-3)) continue;
    px.push_back((cam.Project(b) - cam.Project(a)).norm());
  }
  if (px.empty()) return 0;
  std::nth_element(px.begin(), px.begin() + px.size() / 2, px.end());
  return px[px.size() / 2];
}

// Labels, probability, pixel counts and the final object motions into the summary.
void FinishSceneModelSummary(const SceneModel& m, Summary* sum) {
  sum->static_probability = m.probability;
  sum->motion_labels = m.labels;
  sum->static_mask = m.labels == 0;
  sum->static_pixels = cv::countNonZero(sum->static_mask);
  sum->free_pixels = cv::countNonZero(m.labels < 0);
  sum->object_pixels = m.labels.rows * m.labels.cols - sum->static_pixels - sum->free_pixels;
  const EgoMotion ego = MotionFromPose(m.poses[0]);
  sum->ego_motion.rotation = ego.rotation;
  sum->ego_motion.translation = ego.translation;
  sum->objects = m.objects;
  for (ObjectMotion& obj : sum->objects) {
    const EgoMotion fitted = MotionFromPose(m.poses[obj.label]);
    obj.motion.rotation = fitted.rotation;
    obj.motion.translation = fitted.translation;
    obj.displacement_m = OwnDisplacement(ego, fitted, obj.centroid_m);
  }
}

// Refine, step 1: the options and every input map (size, type; the confidences only with
// their maps).
Status CheckInput(const RefinementInput& in, const RefinementOptions& o) {
  DLF_RETURN_IF_ERROR(o.Validate());
  if (in.image0.empty() || in.image1.empty())
    return Status::Error("Refine: image0 or image1 is empty");
  const cv::Size size = in.image0.size();
  DLF_RETURN_IF_ERROR(CheckMap(in.image0, CV_8UC3, size, "image0"));
  DLF_RETURN_IF_ERROR(CheckMap(in.image1, CV_8UC3, size, "image1"));
  DLF_RETURN_IF_ERROR(CheckMap(in.init.u, CV_32FC1, size, "init.u"));
  DLF_RETURN_IF_ERROR(CheckMap(in.init.v, CV_32FC1, size, "init.v"));
  DLF_RETURN_IF_ERROR(CheckMap(in.init.d0, CV_32FC1, size, "init.d0"));
  DLF_RETURN_IF_ERROR(CheckMap(in.init.d1, CV_32FC1, size, "init.d1"));
  if (!in.init_confidence.empty())
    DLF_RETURN_IF_ERROR(CheckMap(in.init_confidence, CV_32FC1, size, "init_confidence"));
  if (!in.lidar1_dense.empty())
    DLF_RETURN_IF_ERROR(CheckMap(in.lidar1_dense, CV_32FC1, size, "lidar1_dense"));
  if (!in.lidar0_dense.empty())
    DLF_RETURN_IF_ERROR(CheckMap(in.lidar0_dense, CV_32FC1, size, "lidar0_dense"));
  if (!in.lidar0_confidence.empty()) {
    if (in.lidar0_dense.empty())
      return Status::Error("Refine: lidar0_confidence given without lidar0_dense");
    DLF_RETURN_IF_ERROR(CheckMap(in.lidar0_confidence, CV_32FC1, size, "lidar0_confidence"));
  }
  if (!in.lidar1_confidence.empty()) {
    if (in.lidar1_dense.empty())
      return Status::Error("Refine: lidar1_confidence given without lidar1_dense");
    DLF_RETURN_IF_ERROR(CheckMap(in.lidar1_confidence, CV_32FC1, size, "lidar1_confidence"));
  }
  return Status::Ok();
}

// The inputs without NaN: the initial estimate nearest-filled (its prior is off where it was
// invalid) and the densified LiDAR maps (see PrepareInput).
struct PreparedInput {
  SceneFlow init;
  cv::Mat prior_conf;
  int filled = 0;  // pixels of init that had a non-finite value
  cv::Mat d0dense, d0conf, d1dense, d1conf;
  bool has_d0 = false, has_d1 = false;
};

// Refine, step 2.
Result<PreparedInput> PrepareInput(const RefinementInput& in) {
  const cv::Size size = in.image0.size();
  const int W = size.width, H = size.height;
  PreparedInput p;
  SceneFlow& init = p.init;
  cv::Mat& prior_conf = p.prior_conf;
  // Full-resolution initial estimate without NaN; the prior is off where it was invalid.
  init = in.init.Clone();
  prior_conf = in.init_confidence.empty() ? cv::Mat(size, CV_32FC1, cv::Scalar(1.0f))
                                          : in.init_confidence.clone();
  cv::Mat invalid(size, CV_8UC1, cv::Scalar(0));
  cv::Mat* planes[4] = {&init.u, &init.v, &init.d0, &init.d1};
  for (cv::Mat* p : planes)
    for (int r = 0; r < H; ++r)
      for (int c = 0; c < W; ++c)
        if (!std::isfinite(p->at<float>(r, c))) invalid.at<uchar>(r, c) = 1;
  p.filled = cv::countNonZero(invalid);
  prior_conf.setTo(0.0f, invalid);
  for (cv::Mat* p : planes)
    if (FillNearest(*p) < 0)
      return Status::Error(
          "Refine: the initial estimate has no finite value in one of u, v, d0, d1");
  cv::patchNaNs(prior_conf, 0.0);

  // Densified LiDAR maps: NaN-free values (nearest-filled) + confidence in [0, 1] (0 where
  // there was no value).
  auto prepare_dense = [&](const cv::Mat& dense, const cv::Mat& confidence, cv::Mat* d,
                           cv::Mat* cf) {
    if (dense.empty()) return false;
    *d = dense.clone();
    *cf = confidence.empty() ? cv::Mat(size, CV_32FC1, cv::Scalar(1.0f)) : confidence.clone();
    for (int r = 0; r < H; ++r)
      for (int c = 0; c < W; ++c) {
        float& v = d->at<float>(r, c);
        float& k = cf->at<float>(r, c);
        if (!std::isfinite(k)) k = 0.0f;
        k = std::clamp(k, 0.0f, 1.0f);
        if (!std::isfinite(v) || v <= 0) {
          v = kInvalid;
          k = 0.0f;
        }
      }
    return FillNearest(*d) >= 0;
  };
  p.has_d0 = prepare_dense(in.lidar0_dense, in.lidar0_confidence, &p.d0dense, &p.d0conf);
  p.has_d1 = prepare_dense(in.lidar1_dense, in.lidar1_confidence, &p.d1dense, &p.d1conf);
  return p;
}

// The free model's ego-motion pull: the camera motion of the initial estimate at the frame-t
// LiDAR points, the rigid flow it induces (NaN patched to 0) and the pixels whose initial
// flow agrees with it; `failure` says why there is none.
struct EgoPull {
  std::optional<EgoMotion> motion;
  SceneFlow rigid_full;
  cv::Mat static_full;
  int points = 0;  // the LiDAR points motion.inliers is counted among
  std::string failure = "use_ego_motion is off";
};

// Refine, step 3.
EgoPull EstimateEgoPull(const RefinementInput& in, const SceneFlow& init,
                        const RefinementOptions& o, Summary* sum) {
  const cv::Size size = in.image0.size();
  const int W = size.width, H = size.height;
  EgoPull e;
  if (o.use_ego_motion) {
    auto m = EstimateEgoMotionFromSceneFlow(in.lidar0, in.init, in.camera);
    int points = 0;  // the LiDAR points the inliers are counted among
    for (const auto& p : in.lidar0.points)
      points += p.x > -0.5f && p.y > -0.5f && p.x < W - 0.5f && p.y < H - 0.5f && p.d > 0 &&
                std::isfinite(p.d);
    // The flow's motion is trusted where enough of the points agree with it; it is then only
    // polished against the images at full resolution, from it alone (it stays in its basin,
    // which a search from other starts can leave for a large moving object's motion).
    const bool trusted = m.ok() && m->inliers >= o.ego_motion_photometric_below * points;
    if (o.ego_motion_photometric && (!trusted || o.ego_motion_photometric_polish)) {
      PhotometricEgoMotionOptions po;
      po.threads = o.num_threads;
      std::vector<EgoMotion> starts;
      if (trusted) {
        po.levels = 1;
        starts.push_back(*m);
      } else {
        starts.push_back(EgoMotion{});
        if (m.ok()) starts.push_back(*m);
      }
      auto pm = RefinePhotometricEgoMotion(in.image0, in.image1, in.lidar0, in.camera, starts, po);
      if (pm.ok()) {
        m = pm->motion;
        points = pm->points;
        sum->ego_motion_photometric = true;
        sum->ego_motion_polished = trusted;
        sum->ego_motion_photometric_residual = pm->residual;
      }
    }
    e.failure = !m.ok() ? m.message()
                : m->inliers < internal::kMinEgoMotionInliers
                    ? "ego-motion: only " + std::to_string(m->inliers) + " inliers"
                    : "";
    if (m.ok() && m->inliers >= internal::kMinEgoMotionInliers) {
      e.motion = *m;
      e.points = points;
      sum->ego_motion = *m;
      sum->ego_motion_initial = *m;
      sum->ego_motion_points = points;
      e.rigid_full = RigidSceneFlow(init.d0, *m, in.camera);
      e.static_full = cv::Mat(size, CV_8UC1, cv::Scalar(0));
      for (int r = 0; r < H; ++r)
        for (int c = 0; c < W; ++c) {
          const float ru = e.rigid_full.u.at<float>(r, c), rv = e.rigid_full.v.at<float>(r, c);
          if (!std::isfinite(ru) || !std::isfinite(e.rigid_full.d1.at<float>(r, c))) continue;
          const float du = init.u.at<float>(r, c) - ru, dv = init.v.at<float>(r, c) - rv;
          if (std::sqrt(du * du + dv * dv) < o.ego_motion_inlier_px)
            e.static_full.at<uchar>(r, c) = 1;
        }
      cv::Mat* rp[4] = {&e.rigid_full.u, &e.rigid_full.v, &e.rigid_full.d0, &e.rigid_full.d1};
      for (cv::Mat* p : rp) cv::patchNaNs(*p, 0.0);
      sum->ego_motion_used = true;
      sum->ego_motion_inliers = m->inliers;
    }
  }
  return e;
}

// Refine, step 3b (RefinementOptions::border_rigid_px): where the rigid target of the initial
// d0 is near or beyond the image border, the initial flow and d1 become the rigid ones.
// Returns the number of pixels changed.
// `dist`: LidarDistanceMap of the frame-t LiDAR (far from every point, d0 is an extrapolation
// and the initial flow, through motion stereo, is what corrects it).
int RigidInitNearBorder(const EgoPull& ego, const cv::Mat& dist, const RefinementOptions& o,
                        SceneFlow* init) {
  if (!ego.motion || !(o.border_rigid_px > 0)) return 0;
  const int w = init->width(), h = init->height();
  const double m = o.border_rigid_px;
  int changed = 0;
  for (int r = 0; r < h; ++r)
    for (int c = 0; c < w; ++c) {
      const float ru = ego.rigid_full.u.at<float>(r, c), rv = ego.rigid_full.v.at<float>(r, c),
                  rd1 = ego.rigid_full.d1.at<float>(r, c);
      if (!(rd1 > 0)) continue;  // no rigid flow (patched to 0 where it did not exist)
      const double tx = c + ru, ty = r + rv;
      if (tx >= m && ty >= m && tx <= w - 1 - m && ty <= h - 1 - m) continue;
      // Only a rigid flow worth trusting: of some length (the short flows of far points near
      // the top border are the matcher's easy case) and from a d0 that LiDAR points support.
      if (std::hypot(ru, rv) < o.border_rigid_min_flow_px) continue;
      if (dist.at<float>(r, c) > o.border_rigid_max_lidar_distance_px) continue;
      init->u.at<float>(r, c) = ru;
      init->v.at<float>(r, c) = rv;
      init->d1.at<float>(r, c) = rd1;
      ++changed;
    }
  return changed;
}

// Refine, step 4: the pyramid, level 0 = full resolution, with the photometric cost of the
// initial flow at level 0.
std::vector<Level> BuildPyramid(const RefinementInput& in, const PreparedInput& p,
                                const RefinementOptions& o) {
  const int W = in.image0.cols, H = in.image0.rows;
  const int nlev = std::max(
      1, std::min(o.levels, 1 + static_cast<int>(std::floor(std::log2(std::min(W, H) / 16.0)))));
  std::vector<Level> lv(nlev);
  cv::Mat rgb0f;
  in.image0.convertTo(rgb0f, CV_32FC3, 1.0 / 255.0);
  const cv::Mat grey0 = ToGrey01(in.image0), grey1 = ToGrey01(in.image1);
  for (int l = 0; l < nlev; ++l) {
    Level& L = lv[l];
    L.w = std::max(1, static_cast<int>(std::lround(W / std::pow(2.0, l))));
    L.h = std::max(1, static_cast<int>(std::lround(H / std::pow(2.0, l))));
    L.sx = double(L.w) / W;
    L.sy = double(L.h) / H;
    L.rgb0 = ResizeTo(rgb0f, L.w, L.h);
    L.grey0 = ResizeTo(grey0, L.w, L.h);
    L.grey1 = ResizeTo(grey1, L.w, L.h);
    Gradients(L.grey0, &L.gx0, &L.gy0);
    Gradients(L.grey1, &L.gx1, &L.gy1);
    L.init = ResizeFlow(p.init, L.w, L.h, cv::INTER_AREA);
    L.prior_conf = ResizeTo(p.prior_conf, L.w, L.h);
    if (p.has_d0) {
      L.has_d0 = true;
      L.d0dense = ResizeTo(p.d0dense, L.w, L.h) * L.sx;
      L.d0conf = ResizeTo(p.d0conf, L.w, L.h);
    }
    if (p.has_d1) {
      L.has_d1 = true;
      L.d1dense = ResizeTo(p.d1dense, L.w, L.h) * L.sx;
      L.d1conf = ResizeTo(p.d1conf, L.w, L.h);
    }
    for (const auto& p : in.lidar0.points) {
      LidarPoint q = p;
      q.x = static_cast<float>((p.x + 0.5) * L.sx - 0.5);
      q.y = static_cast<float>((p.y + 0.5) * L.sy - 0.5);
      q.d = static_cast<float>(p.d * L.sx);
      L.lidar0.push_back(q);
    }
  }

  lv[0].init_cost = PhotometricCostMap(lv[0], lv[0].init.u, lv[0].init.v, o);
  return lv;
}

// Refine, step 5: the scene model (static background and rigid objects) when the ego-motion
// allows one, else nullopt with the reason in sum->scene_model_note. With a model, the static
// pixels of `init` and of every level start from the d0 motion stereo and the LiDAR agree on.
std::optional<SceneModel> MaybeBuildSceneModel(const RefinementInput& in,
                                               const RefinementOptions& o, const EgoPull& ego,
                                               SceneFlow* init, std::vector<Level>* lv,
                                               Summary* sum) {
  std::optional<SceneModel> scene;
  if (o.scene_model) {
    std::string why = ego.failure;
    if (why.empty()) {
      if (ego.motion->inliers < o.min_ego_inlier_fraction * ego.points)
        why = "the ego-motion agrees with only " + std::to_string(ego.motion->inliers) + " of " +
              std::to_string(ego.points) + " LiDAR points (a mostly dynamic scene?)";
      else if (const double px = MedianParallax(in.lidar0, *ego.motion, in.camera);
               px < o.min_parallax_px)
        why = "static camera (translation " + Num(ego.motion->translation.norm()) +
              " m, median parallax " + Num(px) + " px): no motion stereo";
    }
    if (why.empty()) {
      scene = BuildSceneModel((*lv)[0], in.image0, in.lidar0, *ego.motion, in.camera, o);
      sum->scene_model_used = true;
      // Static pixels start from the d0 that motion stereo and the LiDAR agree on.
      scene->d0.copyTo(init->d0, scene->labels == 0);
      for (Level& L : *lv) L.init.d0 = ResizeTo(init->d0, L.w, L.h) * L.sx;
    } else {
      sum->scene_model_note = "scene model not used, free model: " + why;
    }
  }
  return scene;
}

// Refine, the finest level's last steps: the scene model's rigid pixels and refined ego-motion,
// the flow selection, and the free model's photometric guard (never a flow that explains the
// images worse than the input; the scene model's rigid flows trade photometric cost for
// geometry the LiDAR confirms, so they are not held to it).
void FinishFinestLevel(const Level& L, const RefinementInput& in, const RefinementOptions& o,
                       std::optional<SceneModel>& scene, std::optional<EgoMotion>& ego_motion,
                       SceneFlow* out, Summary* sum) {
  SceneFlow& solved = *out;
  if (scene) {
    ego_motion = MotionFromPose(scene->poses[0]);  // refined by the solve
    FinalizeRigidPixels(L.init, o, &*scene, &solved);
  }
  if (o.flow_selection) {
    SceneFlow rigid_final;
    if (ego_motion && o.flow_selection_rigid)
      rigid_final = RigidSceneFlow(solved.d0, *ego_motion, in.camera);
    sum->flow_kept_initial_pixels =
        SelectFlow(L, rigid_final.empty() ? nullptr : &rigid_final, o,
                   scene ? &scene->labels : nullptr, &solved, &sum->flow_rigid_pixels);
  }
  if (scene) FinishSceneModelSummary(*scene, sum);
  // Photometric guard of the free model: never return a flow that explains the images worse
  // than the input. (The scene model's rigid flows trade photometric cost for geometry the
  // LiDAR confirms, so they are not held to it.)
  sum->photometric_energy_initial = cv::sum(L.init_cost)[0];
  sum->photometric_energy_refined = cv::sum(PhotometricCostMap(L, solved.u, solved.v, o))[0];
  if (o.photometric_guard && !scene &&
      sum->photometric_energy_refined > sum->photometric_energy_initial) {
    sum->photometric_guard_used = true;
    sum->photometric_energy_refined = sum->photometric_energy_initial;
    L.init.u.copyTo(solved.u);
    L.init.v.copyTo(solved.v);
    L.init.d1.copyTo(solved.d1);
  }
}

}  // namespace

Status RefinementOptions::Validate() const {
  auto nonneg = [](double v, const char* n) -> Status {
    if (!(v >= 0) || !std::isfinite(v))
      return Status::Error(std::string("RefinementOptions.") + n +
                           " must be a finite value >= 0, got " + Num(v));
    return Status::Ok();
  };
  auto pos = [](double v, const char* n) -> Status {
    if (!(v > 0) || !std::isfinite(v))
      return Status::Error(std::string("RefinementOptions.") + n + " must be > 0, got " + Num(v));
    return Status::Ok();
  };
  DLF_RETURN_IF_ERROR(nonneg(photometric_weight, "photometric_weight"));
  DLF_RETURN_IF_ERROR(nonneg(gradient_weight, "gradient_weight"));
  DLF_RETURN_IF_ERROR(pos(photometric_zeta, "photometric_zeta"));
  DLF_RETURN_IF_ERROR(pos(photometric_loss_scale, "photometric_loss_scale"));
  DLF_RETURN_IF_ERROR(nonneg(anchor_d0_weight, "anchor_d0_weight"));
  DLF_RETURN_IF_ERROR(pos(anchor_d0_loss_scale, "anchor_d0_loss_scale"));
  DLF_RETURN_IF_ERROR(nonneg(anchor_d1_weight, "anchor_d1_weight"));
  DLF_RETURN_IF_ERROR(pos(anchor_d1_loss_scale, "anchor_d1_loss_scale"));
  DLF_RETURN_IF_ERROR(nonneg(smooth_weight, "smooth_weight"));
  DLF_RETURN_IF_ERROR(nonneg(smooth_flow_weight, "smooth_flow_weight"));
  DLF_RETURN_IF_ERROR(nonneg(smooth_alpha, "smooth_alpha"));
  DLF_RETURN_IF_ERROR(pos(smooth_beta, "smooth_beta"));
  DLF_RETURN_IF_ERROR(pos(smooth_flow_loss_scale, "smooth_flow_loss_scale"));
  DLF_RETURN_IF_ERROR(pos(smooth_disp_loss_scale, "smooth_disp_loss_scale"));
  DLF_RETURN_IF_ERROR(nonneg(smooth_scene_flow_scale, "smooth_scene_flow_scale"));
  DLF_RETURN_IF_ERROR(nonneg(prior_weight, "prior_weight"));
  DLF_RETURN_IF_ERROR(nonneg(occlusion_disparity_margin, "occlusion_disparity_margin"));
  DLF_RETURN_IF_ERROR(nonneg(ego_motion_weight, "ego_motion_weight"));
  DLF_RETURN_IF_ERROR(nonneg(border_rigid_px, "border_rigid_px"));
  DLF_RETURN_IF_ERROR(nonneg(ground_is_static_m, "ground_is_static_m"));
  DLF_RETURN_IF_ERROR(nonneg(border_rigid_min_flow_px, "border_rigid_min_flow_px"));
  DLF_RETURN_IF_ERROR(
      nonneg(border_rigid_max_lidar_distance_px, "border_rigid_max_lidar_distance_px"));
  DLF_RETURN_IF_ERROR(
      nonneg(motion_stereo_gate_max_lidar_distance_px, "motion_stereo_gate_max_lidar_distance_px"));
  DLF_RETURN_IF_ERROR(pos(ego_motion_inlier_px, "ego_motion_inlier_px"));
  DLF_RETURN_IF_ERROR(nonneg(time_budget_seconds, "time_budget_seconds"));
  DLF_RETURN_IF_ERROR(
      nonneg(flow_selection_rigid_disparity_px, "flow_selection_rigid_disparity_px"));
  DLF_RETURN_IF_ERROR(pos(function_tolerance, "function_tolerance"));
  if (!std::isfinite(static_prior_logodds))
    return Status::Error("RefinementOptions.static_prior_logodds must be finite, got " +
                         Num(static_prior_logodds));
  DLF_RETURN_IF_ERROR(pos(static_flow_px, "static_flow_px"));
  DLF_RETURN_IF_ERROR(pos(static_disparity_px, "static_disparity_px"));
  DLF_RETURN_IF_ERROR(pos(static_photometric_scale, "static_photometric_scale"));
  DLF_RETURN_IF_ERROR(nonneg(static_explained_scale, "static_explained_scale"));
  DLF_RETURN_IF_ERROR(nonneg(static_smoothing, "static_smoothing"));
  DLF_RETURN_IF_ERROR(pos(object_inlier_px, "object_inlier_px"));
  DLF_RETURN_IF_ERROR(nonneg(min_parallax_px, "min_parallax_px"));
  auto in_range = [](double v, double lo, double hi, const char* n) -> Status {
    if (!(v >= lo && v <= hi))
      return Status::Error(std::string("RefinementOptions.") + n + " must be in [" + Num(lo) +
                           ", " + Num(hi) + "], got " + Num(v));
    return Status::Ok();
  };
  DLF_RETURN_IF_ERROR(in_range(object_min_inlier_fraction, 0, 1, "object_min_inlier_fraction"));
  DLF_RETURN_IF_ERROR(
      in_range(free_to_static_min_confidence, 0, 1, "free_to_static_min_confidence"));
  DLF_RETURN_IF_ERROR(
      in_range(free_to_static_min_probability, 0, 0.5, "free_to_static_min_probability"));
  DLF_RETURN_IF_ERROR(in_range(min_ego_inlier_fraction, 0, 1, "min_ego_inlier_fraction"));
  DLF_RETURN_IF_ERROR(
      in_range(motion_stereo_gate_min_confidence, 0, 1, "motion_stereo_gate_min_confidence"));
  DLF_RETURN_IF_ERROR(in_range(ego_motion_photometric_below, 0, 1, "ego_motion_photometric_below"));
  if (!std::isfinite(object_min_photometric_gain) || !(object_min_photometric_gain < 1))
    return Status::Error(
        "RefinementOptions.object_min_photometric_gain must be finite and < 1, got " +
        Num(object_min_photometric_gain));
  if (object_min_pixels < 1)
    return Status::Error("RefinementOptions.object_min_pixels must be >= 1, got " +
                         std::to_string(object_min_pixels));
  if (object_min_lidar_points < 6)
    return Status::Error("RefinementOptions.object_min_lidar_points must be >= 6, got " +
                         std::to_string(object_min_lidar_points));
  if (levels < 1 || levels > 8)
    return Status::Error("RefinementOptions.levels must be in [1, 8], got " +
                         std::to_string(levels));
  if (finest_level < 0 || finest_level > 7)
    return Status::Error("RefinementOptions.finest_level must be in [0, 7], got " +
                         std::to_string(finest_level));
  if (iterations.empty()) return Status::Error("RefinementOptions.iterations must not be empty");
  for (int it : iterations)
    if (it < 0)
      return Status::Error("RefinementOptions.iterations must be >= 0, got " + std::to_string(it));
  if (flow_selection_radius < 0 || flow_selection_radius > 32)
    return Status::Error("RefinementOptions.flow_selection_radius must be in [0, 32], got " +
                         std::to_string(flow_selection_radius));
  if (max_linear_iterations < 1)
    return Status::Error("RefinementOptions.max_linear_iterations must be >= 1, got " +
                         std::to_string(max_linear_iterations));
  if (num_threads < 1)
    return Status::Error("RefinementOptions.num_threads must be >= 1, got " +
                         std::to_string(num_threads));
  return Status::Ok();
}

std::string Summary::BriefReport() const {
  std::ostringstream s;
  s << "refinement: " << levels.size() << " level(s), " << total_seconds << " s";
  if (filled_invalid_init_pixels)
    s << ", " << filled_invalid_init_pixels << " invalid initial pixels filled";
  if (ego_motion_used)
    s << ", ego-motion inliers " << ego_motion_inliers << " of " << ego_motion_points << " ("
      << (!ego_motion_photometric ? "flow"
          : ego_motion_polished   ? "flow, polished on the images"
                                  : "searched on the images")
      << ")";
  if (flow_kept_initial_pixels) s << ", initial flow kept at " << flow_kept_initial_pixels << " px";
  if (flow_rigid_pixels) s << ", rigid ego-motion flow taken at " << flow_rigid_pixels << " px";
  if (border_rigid_pixels)
    s << ", rigid initial flow near the border at " << border_rigid_pixels << " px";
  if (photometric_guard_used) s << ", photometric guard: the initial flow returned";
  s << "\n";
  if (scene_model_used) {
    s << "  scene model: " << static_pixels << " static px, " << objects.size()
      << " rigid object(s) on " << object_pixels << " px, " << free_pixels << " free px\n";
    for (const auto& obj : objects)
      s << "    object " << obj.label << ": " << obj.pixels << " px, " << obj.motion.inliers << "/"
        << obj.correspondences << (obj.from_lidar ? " LiDAR" : " pixel")
        << " inliers, displacement (" << obj.displacement_m.x() << ", " << obj.displacement_m.y()
        << ", " << obj.displacement_m.z() << ") m\n";
  } else if (!scene_model_note.empty()) {
    s << "  " << scene_model_note << "\n";
  }
  for (const auto& l : levels)
    s << "  level " << l.level << " " << l.width << "x" << l.height << ": " << l.residual_blocks
      << " residual blocks, " << l.iterations << " iterations, cost " << l.initial_cost << " -> "
      << l.final_cost << ", " << l.seconds << " s (" << l.termination << ")\n";
  return s.str();
}

namespace {

// The d0 whose fine detail a level finer than finest_level keeps: the initial d0, or with
// unsolved_d0_from_anchors the densified LiDAR blended in by its confidence.
cv::Mat DetailBaseD0(const Level& L, const RefinementOptions& o) {
  if (!o.unsolved_d0_from_anchors || !L.has_d0) return L.init.d0;
  cv::Mat base = L.init.d0.clone();
  for (int r = 0; r < L.h; ++r) {
    float* b = base.ptr<float>(r);
    const float* a = L.d0dense.ptr<float>(r);
    const float* c = L.d0conf.ptr<float>(r);
    for (int col = 0; col < L.w; ++col) {
      const float w = std::clamp(c[col], 0.0f, 1.0f);
      if (w > 0 && std::isfinite(a[col]) && std::isfinite(b[col])) b[col] += w * (a[col] - b[col]);
    }
  }
  return base;
}

// With anchor_d0_tolerance_px > 0: d0 at the finest level stays within tolerance / confidence
// of the densified LiDAR (the measurement of d0), where the confidence is at least
// kMinClampConfidence.
// Returns the number of pixels moved.
int ClampD0ToAnchors(const Level& L, const RefinementOptions& o, std::vector<double>* x) {
  if (!(o.anchor_d0_tolerance_px > 0) || !L.has_d0) return 0;
  int moved = 0;
  for (int r = 0; r < L.h; ++r) {
    const float* a = L.d0dense.ptr<float>(r);
    const float* c = L.d0conf.ptr<float>(r);
    for (int col = 0; col < L.w; ++col) {
      const float w = std::min(1.0f, c[col]);
      if (!(w >= internal::kMinClampConfidence) || !std::isfinite(a[col])) continue;
      const double tol = o.anchor_d0_tolerance_px / w;
      double& d0 = (*x)[4 * (static_cast<size_t>(r) * L.w + col) + 2];
      const double clamped = std::clamp(d0, a[col] - tol, a[col] + tol);
      if (clamped != d0) {
        d0 = std::max(clamped, 1e-3);
        ++moved;
      }
    }
  }
  return moved;
}

}  // namespace

Result<SceneFlow> Refine(const RefinementInput& in, const RefinementOptions& o, Summary* summary) {
  const auto t_start = Clock::now();
  DLF_RETURN_IF_ERROR(CheckInput(in, o));
  DLF_ASSIGN_OR_RETURN(auto prepared, PrepareInput(in));
  SceneFlow& init = prepared.init;
  Summary sum;
  StageSeconds& stage = sum.stage_seconds;
  stage.prepare = Seconds(t_start);
  auto t_stage = Clock::now();
  sum.filled_invalid_init_pixels = prepared.filled;
  EgoPull ego = EstimateEgoPull(in, init, o, &sum);
  // Distance to the nearest frame-t LiDAR point, for the border band and the motion-stereo gate.
  const cv::Mat lidar_distance = LidarDistanceMap(in.lidar0, in.image0.cols, in.image0.rows);
  sum.border_rigid_pixels = RigidInitNearBorder(ego, lidar_distance, o, &init);
  std::optional<EgoMotion>& ego_motion = ego.motion;
  const SceneFlow& rigid_full = ego.rigid_full;
  const cv::Mat& static_full = ego.static_full;
  stage.ego_motion = Seconds(t_stage);
  t_stage = Clock::now();
  std::vector<Level> lv = BuildPyramid(in, prepared, o);
  lv[0].lidar_distance = lidar_distance;
  const int nlev = static_cast<int>(lv.size());
  stage.pyramid = Seconds(t_stage);
  t_stage = Clock::now();
  std::optional<SceneModel> scene = MaybeBuildSceneModel(in, o, ego, &init, &lv, &sum);
  stage.scene_model = Seconds(t_stage);

  // Coarse to fine: each level starts from its initial estimate plus the correction of the
  // level below, upsampled.
  std::vector<double> x;
  SceneFlow correction;
  // One Ceres thread pool per calling thread, kept across levels and calls (Ceres otherwise
  // starts and stops one per solve; new threads per frame also spread the heap over new malloc
  // arenas). Each calling thread has its own, so concurrent calls share nothing.
  thread_local const std::unique_ptr<ceres::Context> thread_context(ceres::Context::Create());
  ceres::Context* const context = thread_context.get();
  auto unsolved = [&](int l) { return l >= 0 && l < std::min(o.finest_level, nlev - 1); };
  for (int l = nlev - 1; l >= 0; --l) {
    const Level& L = lv[l];
    SceneFlow start = L.init.Clone();
    if (unsolved(l)) start.d0 = DetailBaseD0(L, o);
    if (!correction.empty()) {
      const SceneFlow up = ResizeFlow(correction, L.w, L.h, cv::INTER_LINEAR);
      start.u += up.u;
      start.v += up.v;
      start.d0 += up.d0;
      start.d1 += up.d1;
    }
    FlowToVector(start, &x);
    std::optional<RigidLevel> rl;
    if (scene) {
      rl = RigidLevel{LabelsAtLevel(scene->labels, L.w, L.h), &scene->poses,
                      LevelCamera(in.camera, L.sx, L.sy), o.solve_motions};
      InduceRigidFlow(rl->labels, scene->poses, rl->camera, &x);
    }
    SceneFlow rigid_l;
    cv::Mat static_l;
    if (sum.ego_motion_used && !scene) {
      rigid_l = ResizeFlow(rigid_full, L.w, L.h, cv::INTER_NEAREST);
      static_l = ResizeTo(static_full, L.w, L.h, cv::INTER_NEAREST);
    }
    const int idx = nlev - 1 - l;
    const int iters = l < std::min(o.finest_level, nlev - 1)
                          ? 0
                          : o.iterations[std::min<size_t>(idx, o.iterations.size() - 1)];
    double limit = 0;
    if (o.time_budget_seconds > 0) {
      limit = o.time_budget_seconds - Seconds(t_start);
      if (limit <= 0.01) limit = 0.01;
    }
    LevelSummary ls;
    if (iters > 0) {
      const bool pull = sum.ego_motion_used && !scene;
      ls = SolveLevel(L, o, pull ? &rigid_l : nullptr, pull ? &static_l : nullptr,
                      rl ? &*rl : nullptr, iters, limit, context, x);
      if (rl) InduceRigidFlow(rl->labels, scene->poses, rl->camera, &x);
    } else {
      ls.width = L.w;
      ls.height = L.h;
      ls.termination = l < std::min(o.finest_level, nlev - 1)
                           ? "not solved (finer than finest_level): upsampled correction applied"
                           : "skipped (0 iterations)";
    }
    if (l == 0) {
      t_stage = Clock::now();
      sum.anchor_clamped_pixels = ClampD0ToAnchors(L, o, &x);
      if (sum.anchor_clamped_pixels > 0 && rl)
        InduceRigidFlow(rl->labels, scene->poses, rl->camera, &x);
    }
    ls.level = l;
    sum.levels.push_back(ls);
    SceneFlow solved = VectorToFlow(x, L.w, L.h);
    // Relative to the d0 that the next (finer) level starts from.
    const cv::Mat base_d0 = unsolved(l - 1) ? DetailBaseD0(L, o) : L.init.d0;
    correction = SceneFlow{solved.u - L.init.u, solved.v - L.init.v, solved.d0 - base_d0,
                           solved.d1 - L.init.d1};
    if (l == 0) {
      FinishFinestLevel(L, in, o, scene, ego_motion, &solved, &sum);
      stage.finish = Seconds(t_stage);
      sum.total_seconds = Seconds(t_start);
      if (summary) *summary = sum;
      return solved;
    }
  }
  return Status::Error("Refine: internal error (no level solved)");
}

}  // namespace dlf::refinement
