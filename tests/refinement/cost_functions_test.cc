// Every residual of the refinement energy against numeric derivatives (ceres::GradientChecker).
#include "../../refinement/src/cost_functions.h"

#include <ceres/gradient_checker.h>
#include <gtest/gtest.h>

#include <cmath>
#include <vector>

namespace dlf::refinement::internal {
namespace {

// A smooth test image: f(r, c) = sin(0.3 c) + cos(0.2 r) + 0.01 r c.
std::vector<float> SmoothImage(int h, int w, double phase) {
  std::vector<float> img(static_cast<size_t>(h) * w);
  for (int r = 0; r < h; ++r)
    for (int c = 0; c < w; ++c)
      img[r * w + c] =
          static_cast<float>(std::sin(0.3 * c + phase) + std::cos(0.2 * r) + 0.01 * r * c);
  return img;
}

void ExpectJacobianMatchesNumeric(const ceres::CostFunction& cost,
                                  std::vector<std::vector<double>> params) {
  ceres::NumericDiffOptions nd;
  nd.relative_step_size = 1e-6;
  const std::vector<const ceres::Manifold*>* no_manifolds = nullptr;
  ceres::GradientChecker checker(&cost, no_manifolds, nd);
  std::vector<double*> ptrs;
  for (auto& p : params) ptrs.push_back(p.data());
  ceres::GradientChecker::ProbeResults results;
  EXPECT_TRUE(checker.Probe(ptrs.data(), 1e-5, &results)) << results.error_log;
  EXPECT_TRUE(results.return_value);
}

TEST(CostFunctionsTest, PhotometricMatchesNumericDerivatives) {
  const int h = 40, w = 50;
  const auto i1 = SmoothImage(h, w, 0.0), gx = SmoothImage(h, w, 1.0), gy = SmoothImage(h, w, 2.0);
  FloatGrid g1(i1.data(), 0, h, 0, w), g1x(gx.data(), 0, h, 0, w), g1y(gy.data(), 0, h, 0, w);
  Interpolator a(g1), b(g1x), c(g1y);
  PhotometricCost cost(&a, &b, &c, 20.0, 15.0, 0.3, 0.1, -0.2, 12.0, 0.7);
  // Off-grid displacement so that the bicubic derivative is exercised between samples.
  ExpectJacobianMatchesNumeric(cost, {{1.37, -2.61, 30.0, 29.0}});
}

TEST(CostFunctionsTest, PhotometricResidualIsTheNormalisedDifference) {
  const int h = 10, w = 10;
  std::vector<float> flat(h * w, 0.5f), zero(h * w, 0.0f);
  FloatGrid g(flat.data(), 0, h, 0, w), z(zero.data(), 0, h, 0, w);
  Interpolator a(g), b(z), c(z);
  PhotometricCost cost(&a, &b, &c, 4, 4, 0.2, 0.0, 0.0, /*normaliser=*/10.0, /*gamma=*/1.0);
  double x[4] = {0.5, 0.5, 0, 0};
  const double* p[1] = {x};
  double r[3];
  ASSERT_TRUE(cost.Evaluate(p, r, nullptr));
  EXPECT_NEAR(r[0], 10.0 * (0.5 - 0.2), 1e-9);
  EXPECT_NEAR(r[1], 0.0, 1e-12);
}

TEST(CostFunctionsTest, AnchorD1MatchesNumericDerivatives) {
  const int h = 30, w = 30;
  const auto d = SmoothImage(h, w, 0.5);
  FloatGrid g(d.data(), 0, h, 0, w);
  Interpolator interp(g);
  AnchorD1Cost cost(&interp, 10.0, 12.0);
  ExpectJacobianMatchesNumeric(cost, {{0.81, 1.43, 5.0, 2.2}});
}

TEST(CostFunctionsTest, LinearTermsMatchNumericDerivatives) {
  AnchorD0Cost a0(12.5);
  ExpectJacobianMatchesNumeric(a0, {{1, 2, 13.0, 4}});
  SmoothFlowCost sf;
  ExpectJacobianMatchesNumeric(sf, {{1, 2, 3, 4}, {-1, 0.5, 2, 7}});
  SmoothDispCost sd(1.5);
  ExpectJacobianMatchesNumeric(sd, {{1, 2, 3, 4}, {-1, 0.5, 2, 7}});
  const double t[4] = {1, 2, 3, 4}, s[4] = {0.5, 1, 0, 2};
  PriorCost pc(t, s);
  ExpectJacobianMatchesNumeric(pc, {{0.3, -1, 9, 2}});
}

TEST(CostFunctionsTest, SmoothDispPenalisesSceneFlowDifferenceOnly) {
  // Same d0 and same d1 - d0 at both pixels: zero residual even if d1 differs from d0.
  SmoothDispCost sd(1.0);
  double p[4] = {0, 0, 10, 12}, q[4] = {0, 0, 10, 12};
  const double* ps[2] = {p, q};
  double r[2];
  ASSERT_TRUE(sd.Evaluate(ps, r, nullptr));
  EXPECT_EQ(r[0], 0.0);
  EXPECT_EQ(r[1], 0.0);
  q[3] = 13;  // (d1 - d0) differs by 1
  ASSERT_TRUE(sd.Evaluate(ps, r, nullptr));
  EXPECT_DOUBLE_EQ(r[1], -1.0);
}

}  // namespace
}  // namespace dlf::refinement::internal
