#include "level_problem.h"

#include "constants.h"

#include <algorithm>
#include <cmath>

namespace dlf::refinement::internal {
namespace {

ceres::Problem::Options ProblemOptions(ceres::Context* context) {
  ceres::Problem::Options popts;
  popts.context = context;
  popts.cost_function_ownership = ceres::DO_NOT_TAKE_OWNERSHIP;
  popts.loss_function_ownership = ceres::DO_NOT_TAKE_OWNERSHIP;
  popts.enable_fast_removal = false;
  // Why the checks are off: only LevelProblem adds blocks, all of them slices of its own x_
  // with sizes fixed by its cost functors, so Ceres' per-AddResidualBlock checks (parameter
  // sizes, aliasing, repeated blocks) cannot fail and would run 0.6 M times per level. Debug
  // and sanitizer builds keep them (the CI's sanitizer pass runs every level problem of the
  // tests with them on).
#if defined(NDEBUG) && !defined(DLF_CHECKED_BUILD)
  popts.disable_all_safety_checks = true;
#endif
  return popts;
}

// The smoothness weight exp(-alpha * |dI|^beta) of two neighbouring pixels, |dI| their largest
// colour channel difference (in [0, 1]).
double EdgeWeight(const cv::Vec3f& p, const cv::Vec3f& q, const RefinementOptions& o) {
  const float diff =
      std::max({std::abs(p[0] - q[0]), std::abs(p[1] - q[1]), std::abs(p[2] - q[2])});
  return std::exp(-o.smooth_alpha * std::pow(static_cast<double>(diff), o.smooth_beta));
}

}  // namespace

LevelProblem::LevelProblem(const Level& L, const RefinementOptions& o, const SceneFlow* rigid,
                           const cv::Mat* static_mask, const RigidLevel* rl, std::vector<double>& x,
                           ceres::Context* context)
    : L_(L),
      o_(o),
      rigid_(rigid),
      static_mask_(static_mask),
      rl_(rl),
      x_(x),
      w_(L.w),
      h_(L.h),
      zeta2_(o.photometric_zeta * o.photometric_zeta),
      occ_(OcclusionWeights(x, L.w, L.h, o.occlusion_disparity_margin * L.sx)),
      g1_(reinterpret_cast<const float*>(L.grey1.data), 0, L.h, 0, L.w),
      g1x_(reinterpret_cast<const float*>(L.gx1.data), 0, L.h, 0, L.w),
      g1y_(reinterpret_cast<const float*>(L.gy1.data), 0, L.h, 0, L.w),
      i1_(g1_),
      i1x_(g1x_),
      i1y_(g1y_),
      gd1_(L.has_d1 ? reinterpret_cast<const float*>(L.d1dense.data) : nullptr, 0, L.h, 0, L.w),
      id1_(gd1_),
      problem_(ProblemOptions(context)),
      photo_loss_(o.photometric_loss_scale),
      a0_loss_(o.anchor_d0_loss_scale * L.sx),
      a1_loss_(o.anchor_d1_loss_scale * L.sx),
      sf_loss_(o.smooth_flow_loss_scale * L.sx),
      sd_loss_(o.smooth_disp_loss_scale * L.sx),
      ego_loss_(o.ego_motion_inlier_px * L.sx),
      pose_used_(rl ? rl->poses->size() : 0, 0) {}

ceres::LossFunction* LevelProblem::Weighted(ceres::LossFunction* rho, double weight) {
  scaled_.emplace_back(rho, weight, ceres::DO_NOT_TAKE_OWNERSHIP);
  return &scaled_.back();
}

void LevelProblem::Build() {
  AddParameterBlocks();
  for (int r = 0; r < h_; ++r) {
    const cv::Vec3f* rgb = L_.rgb0.ptr<cv::Vec3f>(r);
    const cv::Vec3f* rgb_down = r + 1 < h_ ? L_.rgb0.ptr<cv::Vec3f>(r + 1) : nullptr;
    for (int c = 0; c < w_; ++c) {
      const int lab = Label(r, c);
      if (lab >= 0)
        AddRigidPixelTerms(r, c, lab, rgb, rgb_down);
      else
        AddFreePixelTerms(r, c, rgb, rgb_down);
    }
  }
  AddLidarPointAnchors();
  HoldPosesConstant();
}

void LevelProblem::AddParameterBlocks() {
  for (int r = 0; r < h_; ++r)
    for (int c = 0; c < w_; ++c) {
      const size_t i = static_cast<size_t>(r) * w_ + c;
      if (Label(r, c) < 0)
        problem_.AddParameterBlock(&x_[4 * i], 4);
      else
        problem_.AddParameterBlock(&x_[4 * i + 2], 1);  // rigid: d0 only
    }
}

void LevelProblem::AddRigidPixelTerms(int r, int c, int lab, const cv::Vec3f* rgb,
                                      const cv::Vec3f* rgb_down) {
  double* xp = Block(r, c);
  double* d0p = xp + 2;
  double* pose = (*rl_->poses)[lab].data();
  // Keep d0 within a factor of 2 of its start per level: far from its data the
  // photometric term alone can run a disparity off towards the camera.
  problem_.SetParameterLowerBound(d0p, 0, 0.5 * std::max(*d0p, 0.1));
  problem_.SetParameterUpperBound(d0p, 0, 2.0 * std::max(*d0p, 0.1) + L_.sx);
  if (o_.photometric_weight > 0 && occ_.at<float>(r, c) > 0) {
    const double gx = L_.gx0.at<float>(r, c), gy = L_.gy0.at<float>(r, c);
    const double n = 1.0 / std::sqrt(gx * gx + gy * gy + zeta2_);
    rphoto_.emplace_back(new RigidPhotometricResidual{&i1_, &i1x_, &i1y_, rl_->camera, double(c),
                                                      double(r), L_.grey0.at<float>(r, c), gx, gy,
                                                      n, o_.gradient_weight});
    problem_.AddResidualBlock(&rphoto_.back(), Weighted(&photo_loss_, o_.photometric_weight), d0p,
                              pose);
    pose_used_[lab] = 1;  // the pose is in the problem only once a residual uses it
  }
  if (L_.has_d0 && o_.anchor_d0_dense_weight > 0) {
    const float conf = L_.d0conf.at<float>(r, c);
    if (conf > kMinAnchorConfidence) {
      ranchor_.emplace_back(L_.d0dense.at<float>(r, c));
      problem_.AddResidualBlock(&ranchor_.back(),
                                Weighted(&a0_loss_, o_.anchor_d0_dense_weight * conf), d0p);
    }
  }
  if (L_.has_d1 && o_.anchor_d1_weight > 0) {
    const double tc = c + xp[0], tr = r + xp[1];  // induced before the solve
    if (tc >= 0 && tr >= 0 && tc <= w_ - 1 && tr <= h_ - 1) {
      const float conf =
          L_.d1conf.at<float>(static_cast<int>(std::lround(tr)), static_cast<int>(std::lround(tc)));
      if (conf > kMinAnchorConfidence) {
        rd1_.emplace_back(new RigidD1Residual{&id1_, rl_->camera, double(c), double(r)});
        problem_.AddResidualBlock(&rd1_.back(), Weighted(&a1_loss_, o_.anchor_d1_weight * conf),
                                  d0p, pose);
        pose_used_[lab] = 1;
      }
    }
  }
  if (o_.prior_weight > 0) {
    const double pc = L_.prior_conf.at<float>(r, c);
    if (pc > 0) {
      ranchor_.emplace_back(L_.init.d0.at<float>(r, c), std::sqrt(o_.prior_weight * pc));
      problem_.AddResidualBlock(&ranchor_.back(), nullptr, d0p);
    }
  }
  // d0 smoothness with the right and lower neighbours of the same label.
  if (o_.smooth_weight > 0)
    for (int k = 0; k < 2; ++k) {
      const int rr = r + k, cc = c + 1 - k;
      if (rr >= h_ || cc >= w_ || Label(rr, cc) != lab) continue;
      const cv::Vec3f& q = k == 0 ? rgb[c + 1] : rgb_down[c];
      const double g = EdgeWeight(rgb[c], q, o_);
      problem_.AddResidualBlock(&rsmooth_, Weighted(&sd_loss_, o_.smooth_weight * g), xp + 2,
                                Block(rr, cc) + 2);
    }
}

void LevelProblem::AddFreePixelTerms(int r, int c, const cv::Vec3f* rgb,
                                     const cv::Vec3f* rgb_down) {
  double* xp = Block(r, c);
  // Photometric.
  if (o_.photometric_weight > 0 && occ_.at<float>(r, c) > 0) {
    const double gx = L_.gx0.at<float>(r, c), gy = L_.gy0.at<float>(r, c);
    const double n = 1.0 / std::sqrt(gx * gx + gy * gy + zeta2_);
    photo_.emplace_back(&i1_, &i1x_, &i1y_, c, r, L_.grey0.at<float>(r, c), gx, gy, n,
                        o_.gradient_weight);
    problem_.AddResidualBlock(&photo_.back(), Weighted(&photo_loss_, o_.photometric_weight), xp);
  }
  // Densified frame-t LiDAR.
  if (L_.has_d0 && o_.anchor_d0_dense_weight > 0) {
    const float conf = L_.d0conf.at<float>(r, c);
    if (conf > kMinAnchorConfidence) {
      a0_.emplace_back(L_.d0dense.at<float>(r, c));
      problem_.AddResidualBlock(&a0_.back(), Weighted(&a0_loss_, o_.anchor_d0_dense_weight * conf),
                                xp);
    }
  }
  // d1 anchor through the flow, weighted by the densification confidence at the target.
  if (L_.has_d1 && o_.anchor_d1_weight > 0) {
    const double tc = c + xp[0], tr = r + xp[1];
    if (tc >= 0 && tr >= 0 && tc <= w_ - 1 && tr <= h_ - 1) {
      const float conf =
          L_.d1conf.at<float>(static_cast<int>(std::lround(tr)), static_cast<int>(std::lround(tc)));
      if (conf > kMinAnchorConfidence) {
        a1_.emplace_back(&id1_, c, r, o_.anchor_d1_moves_flow);
        problem_.AddResidualBlock(&a1_.back(), Weighted(&a1_loss_, o_.anchor_d1_weight * conf), xp);
      }
    }
  }
  // Edge-aware smoothness with the right and lower neighbours.
  if (o_.smooth_weight > 0 || o_.smooth_flow_weight > 0) {
    for (int k = 0; k < 2; ++k) {
      const int rr = r + k, cc = c + 1 - k;
      if (rr >= h_ || cc >= w_ || Label(rr, cc) >= 0)
        continue;  // free-rigid pairs: a motion boundary
      const cv::Vec3f& q = k == 0 ? rgb[c + 1] : rgb_down[c];
      const double g = EdgeWeight(rgb[c], q, o_);
      if (o_.smooth_flow_weight > 0) {
        sflow_.emplace_back();
        problem_.AddResidualBlock(&sflow_.back(), Weighted(&sf_loss_, o_.smooth_flow_weight * g),
                                  xp, Block(rr, cc));
      }
      if (o_.smooth_weight > 0) {
        sdisp_.emplace_back(o_.smooth_scene_flow_scale);
        problem_.AddResidualBlock(&sdisp_.back(), Weighted(&sd_loss_, o_.smooth_weight * g), xp,
                                  Block(rr, cc));
      }
    }
  }
  // Weak prior towards the initial estimate.
  if (o_.prior_weight > 0) {
    const double pc = L_.prior_conf.at<float>(r, c);
    if (pc > 0) {
      const double t[4] = {L_.init.u.at<float>(r, c), L_.init.v.at<float>(r, c),
                           L_.init.d0.at<float>(r, c), L_.init.d1.at<float>(r, c)};
      const double s = std::sqrt(o_.prior_weight * pc);
      const double sc[4] = {s, s, s, s};
      prior_.emplace_back(t, sc);
      problem_.AddResidualBlock(&prior_.back(), nullptr, xp);
    }
  }
  // Ego-motion pull of static pixels towards the rigid flow and d1.
  if (rigid_ && static_mask_->at<uchar>(r, c)) {
    const double t[4] = {rigid_->u.at<float>(r, c), rigid_->v.at<float>(r, c), 0.0,
                         rigid_->d1.at<float>(r, c)};
    const double sc[4] = {1.0, 1.0, 0.0, 1.0};
    prior_.emplace_back(t, sc);
    problem_.AddResidualBlock(&prior_.back(), Weighted(&ego_loss_, o_.ego_motion_weight), xp);
  }
}

void LevelProblem::AddLidarPointAnchors() {
  if (o_.anchor_d0_weight > 0) {
    for (const auto& p : L_.lidar0) {
      const int c = static_cast<int>(std::lround(p.x)), r = static_cast<int>(std::lround(p.y));
      if (r < 0 || c < 0 || r >= h_ || c >= w_ || !(p.d > 0)) continue;
      if (Label(r, c) >= 0) {
        ranchor_.emplace_back(p.d);
        problem_.AddResidualBlock(&ranchor_.back(), Weighted(&a0_loss_, o_.anchor_d0_weight),
                                  Block(r, c) + 2);
        continue;
      }
      a0_.emplace_back(p.d);
      problem_.AddResidualBlock(&a0_.back(), Weighted(&a0_loss_, o_.anchor_d0_weight), Block(r, c));
    }
  }
}

void LevelProblem::HoldPosesConstant() {
  for (size_t k = 0; k < pose_used_.size(); ++k)
    if (pose_used_[k] && !rl_->solve_motions)
      problem_.SetParameterBlockConstant((*rl_->poses)[k].data());
}

ceres::Solver::Options LevelSolverOptions(const RefinementOptions& o, int iterations,
                                          double time_limit) {
  ceres::Solver::Options so;
  so.minimizer_type = ceres::TRUST_REGION;
  so.trust_region_strategy_type = ceres::LEVENBERG_MARQUARDT;
  if (o.linear_solver == LinearSolver::kCgnrJacobi) {
    so.linear_solver_type = ceres::CGNR;
    so.preconditioner_type = ceres::JACOBI;
    so.max_linear_solver_iterations = o.max_linear_iterations;
    so.min_linear_solver_iterations = 1;
  } else {
    so.linear_solver_type = ceres::SPARSE_NORMAL_CHOLESKY;
    so.sparse_linear_algebra_library_type = ceres::SUITE_SPARSE;
  }
  so.max_num_iterations = iterations;
  // The d0 bounds of rigid pixels make the problem constrained, and Ceres then follows every
  // step with a projected Armijo line search that evaluates the full Jacobian once more per
  // iteration. Plus() projects each step onto the bounds without it; the line search cost
  // about 0.3 s per real frame, and it almost always accepted the full step (docs/defaults.md,
  // "Refinement time").
  so.max_num_line_search_step_size_iterations = 0;
  so.num_threads = o.num_threads;
  so.function_tolerance = o.function_tolerance;
  so.gradient_tolerance = 1e-10;
  so.parameter_tolerance = 1e-6;
  if (time_limit > 0) so.max_solver_time_in_seconds = time_limit;
  so.minimizer_progress_to_stdout = o.verbose;
  so.logging_type = o.verbose ? ceres::PER_MINIMIZER_ITERATION : ceres::SILENT;
  return so;
}

}  // namespace dlf::refinement::internal
