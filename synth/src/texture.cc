// The generator's procedural textures (texture.h).
#include "texture.h"

#include "synth_random.h"

#include <algorithm>
#include <cmath>
#include <cstdint>

namespace dlf::synth::internal {

namespace {

inline float Smooth(float t) { return t * t * (3.0f - 2.0f * t); }
inline float Lerp(float a, float b, float t) { return a + (b - a) * t; }

// Weight of a pattern of `freq` cycles/m at a footprint of `fp` m/pixel: 1 when a cycle spans
// >= 4 pixels, 0 below 2 pixels (crude anti-aliasing, also saves work far away).
inline float Visibility(double freq, double fp) {
  const double c = freq * fp;  // cycles per pixel
  if (c <= 0.25) return 1.0f;
  if (c >= 0.5) return 0.0f;
  return static_cast<float>((0.5 - c) * 4.0);
}

inline double Frac(double v) { return v - std::floor(v); }

// TexKind::kRoad on the ground plane (p = world x, 0, z): asphalt with lane lines, pavement
// slabs outside the asphalt.
void EvalRoad(const Material& m, V3 p, double fp, float rgb[3]) {
  const RoadMarkings& r = m.road;
  const float grain = Fbm(p, m.freq, 5, fp, m.seed);
  if (p.x < r.asphalt_left || p.x > r.asphalt_right) {
    // Pavement: slabs of 0.6 m with darker joints.
    const double q = 1.0 / 0.6;
    const double jx = Frac(p.x * q), jz = Frac(p.z * q);
    const double joint = std::min(std::min(jx, 1 - jx), std::min(jz, 1 - jz)) * 0.6;
    const float j = LineCoverage(joint, 0.02, fp) * Visibility(q, fp);
    const float shade = (1.0f + m.detail * (grain - 0.5f) * 2.0f) * (1.0f - 0.35f * j);
    for (int c = 0; c < 3; ++c) rgb[c] = m.c1[c] * shade;
    return;
  }
  const float shade = 1.0f + m.detail * (grain - 0.5f) * 3.0f;
  // Lane boundaries road_left + k * lane_width, k = 0 .. lanes: solid at the road edges and
  // between the two directions, dashed (3 m line, 9 m gap) between lanes of one direction.
  const double kx = (p.x - r.road_left) / r.lane_width;
  const int k = static_cast<int>(std::floor(kx + 0.5));
  float mark = 0;
  if (k >= 0 && k <= r.lanes) {
    const double dist = (kx - k) * r.lane_width;
    const bool solid = k == 0 || k == r.lanes || k == r.oncoming_lanes;
    const bool on_dash = Frac(p.z / 12.0) < 0.25;
    if (solid || on_dash) mark = LineCoverage(dist, 0.075, fp);
  }
  for (int c = 0; c < 3; ++c) rgb[c] = Lerp(m.c0[c] * shade, 0.85f, mark);
}

// TexKind::kFacade on a box (object coordinates): wall colour c0 with a grid of windows c1 on
// the side faces (horizontal coordinate x + z, vertical y).
void EvalFacade(const Material& m, V3 p, double fp, float rgb[3]) {
  const double px = m.window.x, py = m.window.y;
  const double wx = Frac((p.x + p.z) / px), wy = Frac(p.y / py);
  const float vis = Visibility(1.0 / std::min(px, py), fp);
  const float in_x = std::min(LineCoverage((wx - 0.5) * px, 0.3 * px, fp), 1.0f);
  const float in_y = std::min(LineCoverage((wy - 0.5) * py, 0.25 * py, fp), 1.0f);
  const float window = vis * in_x * in_y + (1 - vis) * 0.15f;
  const float grain = Fbm(p, m.freq, 4, fp, m.seed);
  const float shade = 1.0f + m.detail * (grain - 0.5f) * 2.0f;
  for (int c = 0; c < 3; ++c) rgb[c] = Lerp(m.c0[c] * shade, m.c1[c], window);
}

}  // namespace

// Trilinear value noise in [0, 1) on the integer lattice.
float ValueNoise(V3 p, uint32_t seed) {
  const double fx = std::floor(p.x), fy = std::floor(p.y), fz = std::floor(p.z);
  const int32_t ix = static_cast<int32_t>(static_cast<int64_t>(fx));
  const int32_t iy = static_cast<int32_t>(static_cast<int64_t>(fy));
  const int32_t iz = static_cast<int32_t>(static_cast<int64_t>(fz));
  const float tx = Smooth(static_cast<float>(p.x - fx));
  const float ty = Smooth(static_cast<float>(p.y - fy));
  const float tz = Smooth(static_cast<float>(p.z - fz));
  const float v000 = HashToUnit(Hash3(ix, iy, iz, seed)),
              v100 = HashToUnit(Hash3(ix + 1, iy, iz, seed));
  const float v010 = HashToUnit(Hash3(ix, iy + 1, iz, seed)),
              v110 = HashToUnit(Hash3(ix + 1, iy + 1, iz, seed));
  const float v001 = HashToUnit(Hash3(ix, iy, iz + 1, seed)),
              v101 = HashToUnit(Hash3(ix + 1, iy, iz + 1, seed));
  const float v011 = HashToUnit(Hash3(ix, iy + 1, iz + 1, seed));
  const float v111 = HashToUnit(Hash3(ix + 1, iy + 1, iz + 1, seed));
  const float a = Lerp(Lerp(v000, v100, tx), Lerp(v010, v110, tx), ty);
  const float b = Lerp(Lerp(v001, v101, tx), Lerp(v011, v111, tx), ty);
  return Lerp(a, b, tz);
}

// Fractal noise, `octaves` octaves from `freq`, faded by footprint; mean ~0.5.
float Fbm(V3 p, double freq, int octaves, double fp, uint32_t seed) {
  float sum = 0, norm = 0, amp = 1;
  for (int o = 0; o < octaves; ++o) {
    const float vis = Visibility(freq, fp);
    if (vis <= 0) break;
    sum += amp * vis * ValueNoise(freq * p, seed + 0x632be5abU * static_cast<uint32_t>(o)) +
           amp * (1 - vis) * 0.5f;
    norm += amp;
    amp *= 0.5f;
    freq *= 2.0;
  }
  return norm > 0 ? sum / norm : 0.5f;  // 0.5 when no octave is visible
}

// Anti-aliased coverage of a line of half width hw at signed distance `dist` (m), pixel
// footprint fp (m): a box filter of one footprint.
float LineCoverage(double dist, double hw, double fp) {
  return Clamp01((hw - std::abs(dist)) / std::max(fp, 1e-6) + 0.5);
}

void EvalTexture(const Material& m, V3 p, double fp, float rgb[3]) {
  if (m.kind == TexKind::kRoad) return EvalRoad(m, p, fp, rgb);
  if (m.kind == TexKind::kFacade) return EvalFacade(m, p, fp, rgb);
  float t = 0.5f;  // mix between c0 and c1
  const float* c0 = m.c0;
  const float* c1 = m.c1;
  float cell_rgb[3];
  switch (m.kind) {
    case TexKind::kNoise:
      t = Fbm(p, m.freq, 6, fp, m.seed);
      t = Clamp01((t - 0.5f) * 1.8f + 0.5f);
      break;
    case TexKind::kStripes: {
      const double s = Frac(Dot(p, m.dir) * m.freq);
      const float tri = static_cast<float>(s < 0.5 ? 2 * s : 2 - 2 * s);
      const float sharp = Clamp01((tri - 0.5f) * 5.0f + 0.5f);
      const float vis = Visibility(m.freq, fp);
      t = vis * sharp + (1 - vis) * 0.5f;
      break;
    }
    case TexKind::kCheckers: {
      const double q = m.freq;
      const int64_t s = static_cast<int64_t>(std::floor(p.x * q)) +
                        static_cast<int64_t>(std::floor(p.y * q)) +
                        static_cast<int64_t>(std::floor(p.z * q));
      const float vis = Visibility(q * 0.5, fp);
      t = vis * static_cast<float>(s & 1) + (1 - vis) * 0.5f;
      break;
    }
    case TexKind::kGradient:
      t = Clamp01(0.5 + 0.5 * Dot(p, m.dir) / m.extent);
      break;
    case TexKind::kPatches: {
      const double q = m.freq;
      const uint32_t h = Hash3(static_cast<int32_t>(std::floor(p.x * q)),
                               static_cast<int32_t>(std::floor(p.y * q)),
                               static_cast<int32_t>(std::floor(p.z * q)), m.seed);
      const float vis = Visibility(q, fp);
      for (int c = 0; c < 3; ++c) {
        const float cell = static_cast<float>((h >> (8 * c)) & 255u) * (1.0f / 255.0f);
        cell_rgb[c] = vis * cell + (1 - vis) * 0.5f * (m.c0[c] + m.c1[c]);
      }
      c0 = c1 = cell_rgb;
      break;
    }
    case TexKind::kFlat:
    case TexKind::kRoad:
    case TexKind::kFacade:
      t = 0.5f;
      break;
  }
  float detail = 0;
  if (m.detail > 0) {
    // Fine fractal detail from 4x the pattern frequency, as far as the pixel footprint resolves.
    const double f = m.freq * 4.0 + 1.0;
    if (Visibility(f, fp) > 0)
      detail = m.detail * (Fbm(p, f, 4, fp, m.seed ^ 0xa511e9b3U) - 0.5f) * 2.5f;
  }
  for (int c = 0; c < 3; ++c) rgb[c] = Lerp(c0[c], c1[c], t) * (1.0f + detail);
}

}  // namespace dlf::synth::internal
