// Internal: residuals of the rigid parameterisation (RefinementOptions::scene_model).
// A rigid pixel p = (c, r) of frame t has one unknown, its disparity d0; its label's motion
// is a shared 6-vector pose = (angle-axis, translation) mapping camera-t points of that label
// to camera t+1. Flow and d1 are induced:
//   P = BackProject(c, r, d0),  Q = R(pose) P + t(pose),  target = Project(Q),  d1 = f B / Q_z.
// Costs are automatic-differentiation functors (ceres::AutoDiffCostFunction) over (d0, pose).
#pragma once

#include "cost_functions.h"

#include <ceres/jet.h>
#include <ceres/rotation.h>
#include <ceres/sized_cost_function.h>

namespace dlf::refinement::internal {

inline double ScalarPart(double v) { return v; }
template <typename T, int N>
double ScalarPart(const ceres::Jet<T, N>& j) {
  return j.a;
}

/// Pinhole geometry of one pyramid level (intrinsics in level pixels, fb = fx * baseline).
struct RigidCamera {
  double fx = 1, fy = 1, cx = 0, cy = 0, fb = 1;
};

/// The induced target (col, row) and depth at t+1 of pixel (c, r) with disparity d0 under
/// `pose`. False when the point is behind (or at) the camera at t or t+1.
template <typename T>
bool RigidTarget(const RigidCamera& k, double c, double r, const T& d0, const T* pose, T* col,
                 T* row, T* z1) {
  if (!(ScalarPart(d0) > 1e-6)) return false;
  const T z = T(k.fb) / d0;
  const T p[3] = {T((c - k.cx) / k.fx) * z, T((r - k.cy) / k.fy) * z, z};
  T q[3];
  ceres::AngleAxisRotatePoint(pose, p, q);
  q[0] += pose[3];
  q[1] += pose[4];
  q[2] += pose[5];
  if (!(ScalarPart(q[2]) > 1e-3)) return false;
  *col = T(k.fx) * q[0] / q[2] + T(k.cx);
  *row = T(k.fy) * q[1] / q[2] + T(k.cy);
  *z1 = q[2];
  return true;
}

/// Brightness and gradient constancy of the induced target, as PhotometricCost.
struct RigidPhotometricResidual {
  const Interpolator *i1, *i1x, *i1y;
  RigidCamera cam;
  double c, r, i0, i0x, i0y, a, g;  // a = normaliser, g = gamma
  template <typename T>
  bool operator()(const T* d0, const T* pose, T* res) const {
    T col, row, z1;
    if (!RigidTarget(cam, c, r, d0[0], pose, &col, &row, &z1)) {
      res[0] = res[1] = res[2] = T(0);  // no data: the point left the view volume
      return true;
    }
    T f, gx, gy;
    i1->Evaluate(row, col, &f);
    i1x->Evaluate(row, col, &gx);
    i1y->Evaluate(row, col, &gy);
    res[0] = T(a) * (f - T(i0));
    res[1] = T(g) * (gx - T(i0x));
    res[2] = T(g) * (gy - T(i0y));
    return true;
  }
};

/// The induced d1 against the densified t+1 LiDAR at the induced target: r = fB / Q_z - D1(target).
/// D1 is sampled at the current target without derivative (as AnchorD1Cost with
/// flow_gradient = false): the term constrains depth and motion along the ray, and a wrong
/// LiDAR value at a motion boundary cannot drag the target sideways.
struct RigidD1Residual {
  const Interpolator* d1;
  RigidCamera cam;
  double c, r;
  template <typename T>
  bool operator()(const T* d0, const T* pose, T* res) const {
    T col, row, z1;
    if (!RigidTarget(cam, c, r, d0[0], pose, &col, &row, &z1)) {
      res[0] = T(0);
      return true;
    }
    double f;
    d1->Evaluate(ScalarPart(row), ScalarPart(col), &f);
    res[0] = T(cam.fb) / z1 - T(f);
    return true;
  }
};

/// A 1-parameter pull: r = d0 - target (anchors and the prior of a rigid pixel).
class DisparityAnchorCost final : public ceres::SizedCostFunction<1, 1> {
 public:
  explicit DisparityAnchorCost(double target, double s = 1.0) : t_(target), s_(s) {}
  bool Evaluate(double const* const* p, double* r, double** J) const override {
    r[0] = s_ * (p[0][0] - t_);
    if (J && J[0]) J[0][0] = s_;
    return true;
  }

 private:
  double t_, s_;
};

/// d0 smoothness between two rigid neighbours of the same label: r = d0(p) - d0(q).
class DisparitySmoothCost final : public ceres::SizedCostFunction<1, 1, 1> {
 public:
  bool Evaluate(double const* const* p, double* r, double** J) const override {
    r[0] = p[0][0] - p[1][0];
    if (J && J[0]) J[0][0] = 1.0;
    if (J && J[1]) J[1][0] = -1.0;
    return true;
  }
};

}  // namespace dlf::refinement::internal
