// Internal: shading and the camera's photometric response (shading.cc): the linear radiance
// of a ray-cast surface point (texture, Lambert + ambient light, light patches, specular
// highlight), and its 8-bit grey level after gain, bias, gamma and sensor noise.
#pragma once

#include "ray_casting.h"
#include "synth_geometry.h"
#include "synth_scene.h"

#include <array>
#include <cstdint>

namespace dlf::synth::internal {

/// Linear radiance in [0, ~1.5] (rgb[0..2]) of the surface point seen by `hit` along `dir`
/// (the ray of CastRay, camera-f frame) in frame f; with local_out set, also its texture point
/// (object frame for objects, world (x, 0, z) / (x, y, 0) on the ground / wall, metres).
void Shade(const Scene& s, int f, const Hit& hit, V3 dir, float rgb[3], V3* local_out = nullptr);

/// log2(x) for finite x > 0 from +, -, *, / and the exact frexp (machine-independent).
double Log2Portable(double x);
/// 2^y for finite y from +, -, *, / and the exact ldexp (machine-independent); exact at
/// integers.
double Exp2Portable(double y);

/// The photometric response of one image.
struct Photometric {
  float gain = 1, bias = 0;  // bias in [0, 1] units
  std::array<float, 1025> gamma_lut{};
  bool use_gamma = false;
  float noise = 0;  // sigma in grey levels
  uint32_t noise_seed = 0;
};

/// Grey level in [0, 255] of linear value v01 (1 = white) at pixel (x, y), channel c, frame
/// `frame`: clamp(v01 * gain + bias) to [0, 1], gamma (gamma_lut[i] = curve at i / 1024,
/// linear between entries) if use_gamma, times 255, plus deterministic noise (zero mean,
/// sigma ph.noise, a hash of x, y, frame * 4 + c, noise_seed), rounded and clamped.
uint8_t ToByte(float v01, const Photometric& ph, int x, int y, int c, int frame);

}  // namespace dlf::synth::internal
