// Internal: small scalar 3D geometry for the generator. Written out with plain +, -, *, /
// and sqrt (no SIMD library kernels, no fused multiply-add) so that results are bit-identical
// on every machine (see generator.h, "Determinism").
#pragma once

#include <Eigen/Core>

#include <cmath>

namespace dlf::synth::internal {

struct V3 {
  double x = 0, y = 0, z = 0;
};
inline V3 operator+(V3 a, V3 b) { return {a.x + b.x, a.y + b.y, a.z + b.z}; }
inline V3 operator-(V3 a, V3 b) { return {a.x - b.x, a.y - b.y, a.z - b.z}; }
inline V3 operator-(V3 a) { return {-a.x, -a.y, -a.z}; }
inline V3 operator*(double s, V3 a) { return {s * a.x, s * a.y, s * a.z}; }
inline double Dot(V3 a, V3 b) { return a.x * b.x + a.y * b.y + a.z * b.z; }
inline double Norm(V3 a) { return std::sqrt(Dot(a, a)); }
inline V3 Normalized(V3 a) {
  const double n = Norm(a);
  return n > 0 ? (1.0 / n) * a : V3{0, 0, 1};
}

struct M3 {
  double m[3][3] = {{1, 0, 0}, {0, 1, 0}, {0, 0, 1}};
};
inline V3 operator*(const M3& a, V3 v) {
  return {a.m[0][0] * v.x + a.m[0][1] * v.y + a.m[0][2] * v.z,
          a.m[1][0] * v.x + a.m[1][1] * v.y + a.m[1][2] * v.z,
          a.m[2][0] * v.x + a.m[2][1] * v.y + a.m[2][2] * v.z};
}
inline M3 operator*(const M3& a, const M3& b) {
  M3 r;
  for (int i = 0; i < 3; ++i)
    for (int j = 0; j < 3; ++j)
      r.m[i][j] = a.m[i][0] * b.m[0][j] + a.m[i][1] * b.m[1][j] + a.m[i][2] * b.m[2][j];
  return r;
}
inline M3 Transposed(const M3& a) {
  M3 r;
  for (int i = 0; i < 3; ++i)
    for (int j = 0; j < 3; ++j) r.m[i][j] = a.m[j][i];
  return r;
}
/// Rotation of the unit quaternion (w, x, y, z) (normalised here).
inline M3 FromQuaternion(double w, double x, double y, double z) {
  const double n = std::sqrt(w * w + x * x + y * y + z * z);
  w /= n, x /= n, y /= n, z /= n;
  M3 r;
  r.m[0][0] = 1 - 2 * (y * y + z * z);
  r.m[0][1] = 2 * (x * y - w * z);
  r.m[0][2] = 2 * (x * z + w * y);
  r.m[1][0] = 2 * (x * y + w * z);
  r.m[1][1] = 1 - 2 * (x * x + z * z);
  r.m[1][2] = 2 * (y * z - w * x);
  r.m[2][0] = 2 * (x * z - w * y);
  r.m[2][1] = 2 * (y * z + w * x);
  r.m[2][2] = 1 - 2 * (x * x + y * y);
  return r;
}

/// Rigid transform p -> R p + t.
struct Rigid {
  M3 R;
  V3 t;
  V3 operator*(V3 p) const { return R * p + t; }
  Rigid operator*(const Rigid& b) const { return {R * b.R, R * b.t + t}; }
  Rigid Inverse() const {
    const M3 rt = Transposed(R);
    return {rt, -(rt * t)};
  }
  Eigen::Matrix4d ToEigen() const {
    Eigen::Matrix4d m = Eigen::Matrix4d::Identity();
    for (int i = 0; i < 3; ++i)
      for (int j = 0; j < 3; ++j) m(i, j) = R.m[i][j];
    m(0, 3) = t.x, m(1, 3) = t.y, m(2, 3) = t.z;
    return m;
  }
};

}  // namespace dlf::synth::internal
