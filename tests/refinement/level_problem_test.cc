// The level solver's options (level_problem.h) against analytic minima.
#include "../../refinement/src/level_problem.h"

#include <ceres/ceres.h>
#include <gtest/gtest.h>

#include <memory>

namespace dlf::refinement::internal {
namespace {

// r = x - target, one unknown.
class Pull final : public ceres::SizedCostFunction<1, 1> {
 public:
  explicit Pull(double target) : t_(target) {}
  bool Evaluate(double const* const* p, double* r, double** J) const override {
    r[0] = p[0][0] - t_;
    if (J && J[0]) J[0][0] = 1.0;
    return true;
  }

 private:
  double t_;
};

// The level solver runs without Ceres' projected line search; the bounds of rigid pixels'
// d0 must still hold: each step is projected onto them.
TEST(LevelSolverOptionsTest, BoundsHoldWithoutTheLineSearch) {
  const RefinementOptions o;
  const ceres::Solver::Options so = LevelSolverOptions(o, 5, 0);
  EXPECT_EQ(so.max_num_line_search_step_size_iterations, 0);
  double x[2] = {1.0, 1.0};
  ceres::Problem problem;
  problem.AddResidualBlock(new Pull(10.0), nullptr, &x[0]);  // minimum far above the bound
  problem.AddResidualBlock(new Pull(-7.0), nullptr, &x[1]);  // and far below
  problem.SetParameterLowerBound(&x[0], 0, 0.5);
  problem.SetParameterUpperBound(&x[0], 0, 2.0);
  problem.SetParameterLowerBound(&x[1], 0, 0.5);
  problem.SetParameterUpperBound(&x[1], 0, 2.0);
  ceres::Solver::Summary sum;
  ceres::Solve(so, &problem, &sum);
  EXPECT_TRUE(sum.IsSolutionUsable()) << sum.FullReport();
  EXPECT_DOUBLE_EQ(x[0], 2.0);
  EXPECT_DOUBLE_EQ(x[1], 0.5);
  EXPECT_EQ(sum.num_line_search_steps, 0);
}

// A shared context (one thread pool for the levels of a Refine call) gives the same solution
// as Ceres' own per-solve pool.
TEST(LevelSolverOptionsTest, SharedContextGivesTheSameSolution) {
  RefinementOptions o;
  o.num_threads = 2;
  const std::unique_ptr<ceres::Context> context(ceres::Context::Create());
  auto solve = [&](ceres::Context* c) {
    ceres::Problem::Options po;
    po.context = c;
    ceres::Problem problem(po);
    std::vector<double> x(64, 0.0);
    for (size_t i = 0; i < x.size(); ++i)
      problem.AddResidualBlock(new Pull(0.25 * static_cast<double>(i)), new ceres::CauchyLoss(1.0),
                               &x[i]);
    ceres::Solver::Summary sum;
    ceres::Solve(LevelSolverOptions(o, 3, 0), &problem, &sum);
    return x;
  };
  const std::vector<double> own = solve(nullptr);
  EXPECT_EQ(solve(context.get()), own);
  EXPECT_EQ(solve(context.get()), own);  // reused
  EXPECT_NEAR(own[8], 2.0, 0.5);         // moved towards its target (Cauchy: not all the way)
}

}  // namespace
}  // namespace dlf::refinement::internal
