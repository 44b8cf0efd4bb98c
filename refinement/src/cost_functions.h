// Internal: the residuals of the refinement energy, with analytic Jacobians.
// Every cost takes the per-pixel parameter block x = (u, v, d0, d1) (doubles).
// Images are sampled with ceres::BiCubicInterpolator at (row, col) = (y + v, x + u).
#pragma once

#include <ceres/cubic_interpolation.h>
#include <ceres/sized_cost_function.h>

namespace dlf::refinement::internal {

using FloatGrid = ceres::Grid2D<float, 1>;
using Interpolator = ceres::BiCubicInterpolator<FloatGrid>;

/// Brightness and gradient constancy of I1 at p + (u, v) against I0 at p.
/// r = ( normaliser * (I1(q) - i0), gamma * (I1x(q) - i0x), gamma * (I1y(q) - i0y) ); the
/// term's weight is the ceres::ScaledLoss it is added with (as for every cost here).
class PhotometricCost final : public ceres::SizedCostFunction<3, 4> {
 public:
  PhotometricCost(const Interpolator* i1, const Interpolator* i1x, const Interpolator* i1y,
                  double x, double y, double i0, double i0x, double i0y, double normaliser,
                  double gamma)
      : i1_(i1),
        i1x_(i1x),
        i1y_(i1y),
        x_(x),
        y_(y),
        i0_(i0),
        i0x_(i0x),
        i0y_(i0y),
        a_(normaliser),
        g_(gamma) {}

  bool Evaluate(double const* const* p, double* r, double** J) const override {
    const double col = x_ + p[0][0], row = y_ + p[0][1];
    double f, fr, fc, gx, gxr, gxc, gy, gyr, gyc;
    i1_->Evaluate(row, col, &f, &fr, &fc);
    i1x_->Evaluate(row, col, &gx, &gxr, &gxc);
    i1y_->Evaluate(row, col, &gy, &gyr, &gyc);
    r[0] = a_ * (f - i0_);
    r[1] = g_ * (gx - i0x_);
    r[2] = g_ * (gy - i0y_);
    if (J && J[0]) {
      double* j = J[0];
      j[0] = a_ * fc;
      j[1] = a_ * fr;
      j[2] = 0;
      j[3] = 0;
      j[4] = g_ * gxc;
      j[5] = g_ * gxr;
      j[6] = 0;
      j[7] = 0;
      j[8] = g_ * gyc;
      j[9] = g_ * gyr;
      j[10] = 0;
      j[11] = 0;
    }
    return true;
  }

 private:
  const Interpolator *i1_, *i1x_, *i1y_;
  double x_, y_, i0_, i0x_, i0y_, a_, g_;
};

/// d0 anchor at a frame-t LiDAR point: r = d0 - target.
class AnchorD0Cost final : public ceres::SizedCostFunction<1, 4> {
 public:
  explicit AnchorD0Cost(double target) : t_(target) {}
  bool Evaluate(double const* const* p, double* r, double** J) const override {
    r[0] = p[0][2] - t_;
    if (J && J[0]) {
      J[0][0] = 0;
      J[0][1] = 0;
      J[0][2] = 1;
      J[0][3] = 0;
    }
    return true;
  }

 private:
  double t_;
};

/// d1 anchor through the flow: r = d1 - D1(p + (u, v)), D1 the densified t+1 LiDAR.
class AnchorD1Cost final : public ceres::SizedCostFunction<1, 4> {
 public:
  /// `flow_gradient` false: the sample position still follows (u, v) but the term exerts no
  /// force on the flow (zero Jacobian in u, v), so a wrong d1 cannot drag the flow.
  AnchorD1Cost(const Interpolator* d1, double x, double y, bool flow_gradient = true)
      : d1_(d1), x_(x), y_(y), g_(flow_gradient ? 1.0 : 0.0) {}
  bool Evaluate(double const* const* p, double* r, double** J) const override {
    double f, fr, fc;
    d1_->Evaluate(y_ + p[0][1], x_ + p[0][0], &f, &fr, &fc);
    r[0] = p[0][3] - f;
    if (J && J[0]) {
      J[0][0] = -g_ * fc;
      J[0][1] = -g_ * fr;
      J[0][2] = 0;
      J[0][3] = 1;
    }
    return true;
  }

 private:
  const Interpolator* d1_;
  double x_, y_, g_;
};

/// Flow smoothness between neighbours p and q: r = (u, v)(p) - (u, v)(q).
class SmoothFlowCost final : public ceres::SizedCostFunction<2, 4, 4> {
 public:
  bool Evaluate(double const* const* p, double* r, double** J) const override {
    r[0] = p[0][0] - p[1][0];
    r[1] = p[0][1] - p[1][1];
    for (int b = 0; b < 2; ++b) {
      if (!J || !J[b]) continue;
      const double sg = b == 0 ? 1.0 : -1.0;
      double* j = J[b];
      j[0] = sg;
      j[1] = 0;
      j[2] = 0;
      j[3] = 0;
      j[4] = 0;
      j[5] = sg;
      j[6] = 0;
      j[7] = 0;
    }
    return true;
  }
};

/// Disparity smoothness: r = (d0(p) - d0(q), k * ((d1 - d0)(p) - (d1 - d0)(q))).
class SmoothDispCost final : public ceres::SizedCostFunction<2, 4, 4> {
 public:
  explicit SmoothDispCost(double k) : k_(k) {}
  bool Evaluate(double const* const* p, double* r, double** J) const override {
    r[0] = p[0][2] - p[1][2];
    r[1] = k_ * ((p[0][3] - p[0][2]) - (p[1][3] - p[1][2]));
    for (int b = 0; b < 2; ++b) {
      if (!J || !J[b]) continue;
      const double sg = b == 0 ? 1.0 : -1.0;
      double* j = J[b];
      j[0] = 0;
      j[1] = 0;
      j[2] = sg;
      j[3] = 0;
      j[4] = 0;
      j[5] = 0;
      j[6] = -sg * k_;
      j[7] = sg * k_;
    }
    return true;
  }

 private:
  double k_;
};

/// Pull towards a target 4-vector with per-channel scale: r_k = s_k * (x_k - t_k).
/// A scale of 0 switches a channel off.
class PriorCost final : public ceres::SizedCostFunction<4, 4> {
 public:
  PriorCost(const double target[4], const double scale[4]) {
    for (int k = 0; k < 4; ++k) {
      t_[k] = target[k];
      s_[k] = scale[k];
    }
  }
  bool Evaluate(double const* const* p, double* r, double** J) const override {
    for (int k = 0; k < 4; ++k) r[k] = s_[k] * (p[0][k] - t_[k]);
    if (J && J[0])
      for (int a = 0; a < 4; ++a)
        for (int b = 0; b < 4; ++b) J[0][4 * a + b] = a == b ? s_[a] : 0.0;
    return true;
  }

 private:
  double t_[4], s_[4];
};

}  // namespace dlf::refinement::internal
