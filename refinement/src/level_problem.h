// One pyramid level's Ceres problem (internal): the parameter blocks and every energy term of
// refinement.h, built pixel by pixel in a fixed order, and the solver options of a level.
#pragma once

#include "cost_functions.h"
#include "level.h"
#include "rigid_costs.h"
#include "scene_model.h"

#include <dlf/refinement/refinement.h>

#include <ceres/autodiff_cost_function.h>
#include <ceres/context.h>
#include <ceres/loss_function.h>
#include <ceres/problem.h>
#include <ceres/solver.h>

#include <opencv2/core.hpp>

#include <deque>
#include <vector>

namespace dlf::refinement::internal {

/// The rigid parameterisation of one level (RefinementOptions::scene_model).
struct RigidLevel {
  cv::Mat labels;            ///< CV_32SC1 at the level: 0 static, k >= 1 object k, -1 free
  std::vector<Pose>* poses;  ///< poses[label], refined in place
  RigidCamera camera;        ///< of the level
  bool solve_motions = true;
};

/// Owns everything the level's ceres::Problem points to (interpolators, cost functors,
/// losses); the problem owns nothing. Not copyable: the functors hold pointers into it.
class LevelProblem {
 public:
  /// `x`: the level's unknowns (u, v, d0, d1 per pixel, row-major), solved in place. `rigid`
  /// and `static_mask`: the free model's ego-motion pull (without a scene model); `rl`: the
  /// rigid parameterisation of static and object pixels (nullptr: every pixel is free).
  /// `context`: Ceres' thread pool, shared by the levels of one Refine call (may be nullptr).
  LevelProblem(const Level& L, const RefinementOptions& o, const SceneFlow* rigid,
               const cv::Mat* static_mask, const RigidLevel* rl, std::vector<double>& x,
               ceres::Context* context = nullptr);
  LevelProblem(const LevelProblem&) = delete;
  LevelProblem& operator=(const LevelProblem&) = delete;

  /// Adds the parameter blocks, then per pixel (row-major) its terms (rigid or free), then the
  /// LiDAR point anchors, and holds the poses constant unless the motions are solved.
  void Build();
  ceres::Problem& problem() { return problem_; }

 private:
  void AddParameterBlocks();
  /// A rigid pixel: the unknown is d0; flow and d1 follow from its label's pose.
  void AddRigidPixelTerms(int r, int c, int label, const cv::Vec3f* rgb, const cv::Vec3f* rgb_down);
  /// A free pixel: photometric, LiDAR anchors, smoothness, prior and the ego-motion pull.
  void AddFreePixelTerms(int r, int c, const cv::Vec3f* rgb, const cv::Vec3f* rgb_down);
  void AddLidarPointAnchors();
  void HoldPosesConstant();

  int Label(int r, int c) const { return rl_ ? rl_->labels.at<int>(r, c) : -1; }
  double* Block(int r, int c) { return &x_[4 * (static_cast<size_t>(r) * w_ + c)]; }
  /// Each weighted robust term is lambda * rho_a(e): the residual e is unweighted and the
  /// weight enters through a ScaledLoss around the shared Cauchy loss of that term.
  ceres::LossFunction* Weighted(ceres::LossFunction* rho, double weight);

  const Level& L_;
  const RefinementOptions& o_;
  const SceneFlow* rigid_;
  const cv::Mat* static_mask_;
  const RigidLevel* rl_;
  std::vector<double>& x_;
  const int w_, h_;
  const double zeta2_;
  const cv::Mat occ_;
  FloatGrid g1_, g1x_, g1y_;
  Interpolator i1_, i1x_, i1y_;
  FloatGrid gd1_;
  Interpolator id1_;
  ceres::Problem problem_;
  ceres::CauchyLoss photo_loss_, a0_loss_, a1_loss_, sf_loss_, sd_loss_, ego_loss_;
  std::deque<PhotometricCost> photo_;
  std::deque<AnchorD0Cost> a0_;
  std::deque<AnchorD1Cost> a1_;
  std::deque<SmoothFlowCost> sflow_;
  std::deque<SmoothDispCost> sdisp_;
  std::deque<PriorCost> prior_;
  std::deque<ceres::ScaledLoss> scaled_;
  std::deque<ceres::AutoDiffCostFunction<RigidPhotometricResidual, 3, 1, 6>> rphoto_;
  std::deque<ceres::AutoDiffCostFunction<RigidD1Residual, 1, 1, 6>> rd1_;
  std::deque<DisparityAnchorCost> ranchor_;
  DisparitySmoothCost rsmooth_;
  std::vector<char> pose_used_;
};

/// Levenberg-Marquardt with CGNR + Jacobi (or sparse Cholesky), `iterations` steps at most,
/// the options' tolerances and threads, and `time_limit` seconds when > 0.
ceres::Solver::Options LevelSolverOptions(const RefinementOptions& o, int iterations,
                                          double time_limit);

}  // namespace dlf::refinement::internal
