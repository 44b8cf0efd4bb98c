// Shading and the photometric response (shading.h).
#include "shading.h"

#include "synth_random.h"
#include "texture.h"

#include <algorithm>
#include <cmath>
#include <cstdint>

namespace dlf::synth::internal {

// Linear radiance in [0, ~1.5] of the surface point seen by `hit` along `dir` in frame f.
void Shade(const Scene& s, int f, const Hit& hit, V3 dir, float rgb[3], V3* local_out) {
  const V3 p_frame = hit.z * dir;
  V3 p_world, n_world, p_tex;
  const Material* mat;
  if (hit.surface >= 0) {
    const Object& ob = s.objects[hit.surface];
    const Rigid& of = ob.object_from_frame[f];
    p_tex = of.t + hit.z * (of.R * dir);
    n_world = ob.world_R[f] * LocalNormal(ob, p_tex);
    p_world = f == 0 ? p_frame : s.c0_from_c1 * p_frame;
    mat = &ob.mat;
  } else {
    p_world = f == 0 ? p_frame : s.c0_from_c1 * p_frame;
    p_tex = hit.surface == kGround ? V3{p_world.x, 0.0, p_world.z} : V3{p_world.x, p_world.y, 0.0};
    n_world = hit.surface == kGround ? V3{0, -1, 0} : V3{0, 0, -1};
    mat = hit.surface == kGround ? &s.ground_mat : &s.wall_mat;
  }
  if (local_out) *local_out = p_tex;
  const V3 cam_world = f == 0 ? V3{} : s.c0_from_c1.t;
  const V3 view = Normalized(cam_world - p_world);
  // Footprint of one pixel on the surface (m), growing at grazing angles.
  const double ndv = std::max(0.05, std::abs(Dot(n_world, view)));
  const double fp = hit.z * Norm(dir) / (s.cam.fx * ndv);
  EvalTexture(*mat, p_tex, fp, rgb);

  const double ndl = Dot(n_world, s.light);
  float shade = s.ambient + (1.0f - s.ambient) * static_cast<float>(ndl > 0 ? ndl : 0);
  for (const LightPatch& lp : s.patches) {
    const V3 q = p_world - lp.centre[f];
    const double e = q.x * q.x * lp.inv_radii.x * lp.inv_radii.x +
                     q.y * q.y * lp.inv_radii.y * lp.inv_radii.y +
                     q.z * q.z * lp.inv_radii.z * lp.inv_radii.z;
    if (e < 1.0) shade *= 1.0f + (lp.factor - 1.0f) * Clamp01((1.0 - e) * 3.0);
  }
  float spec = 0;
  if (mat->specular > 0 && ndl > 0) {
    const V3 half = Normalized(s.light + view);
    double c = Dot(n_world, half);
    if (c > 0) {
      for (int i = 0; i < mat->shininess_log2; ++i) c *= c;
      spec = mat->specular * static_cast<float>(c);
    }
  }
  for (int k = 0; k < 3; ++k) rgb[k] = rgb[k] * shade + spec;
}

// log2 and exp2 from +, -, *, / only (frexp / ldexp are exact), for the gamma curve.
double Log2Portable(double x) {
  int e = 0;
  const double m = std::frexp(x, &e);  // x = m * 2^e, m in [0.5, 1)
  const double t = (m - 1.0) / (m + 1.0), t2 = t * t;
  double term = t, sum = 0;
  for (int k = 1; k < 40; k += 2) {
    sum += term / k;
    term *= t2;
  }
  return e + 2.0 * sum / 0.69314718055994530942;
}
double Exp2Portable(double y) {
  const double n = std::floor(y), f = (y - n) * 0.69314718055994530942;
  double term = 1, sum = 1;
  for (int k = 1; k < 25; ++k) {
    term *= f / k;
    sum += term;
  }
  return std::ldexp(sum, static_cast<int>(n));
}

uint8_t ToByte(float v01, const Photometric& ph, int x, int y, int c, int frame) {
  float v = v01 * ph.gain + ph.bias;
  v = v < 0 ? 0 : (v > 1 ? 1 : v);
  if (ph.use_gamma) {
    const float pos = v * 1024.0f;
    const int i = std::min(1023, static_cast<int>(pos));
    v = ph.gamma_lut[i] + (ph.gamma_lut[i + 1] - ph.gamma_lut[i]) * (pos - static_cast<float>(i));
  }
  float g = v * 255.0f;
  if (ph.noise > 0) {
    const uint32_t h = Hash3(x, y, frame * 4 + c, ph.noise_seed);
    const uint32_t h2 = Mix32(h ^ 0x68e31da4U);
    const float s = static_cast<float>(h & 0xffffu) + static_cast<float>(h >> 16) +
                    static_cast<float>(h2 & 0xffffu) +
                    static_cast<float>(h2 >> 16);  // 4 uniforms in [0, 65535]
    g += ph.noise * (s * (1.0f / 65536.0f) - 2.0f) * 1.7320508f;
  }
  const long r = std::lround(g);
  return static_cast<uint8_t>(r < 0 ? 0 : (r > 255 ? 255 : r));
}

}  // namespace dlf::synth::internal
