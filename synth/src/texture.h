// Internal: the generator's procedural textures (TexKind), evaluated at a texture point with a
// known pixel footprint (texture.cc); used by the shader (shading.cc). Texture points are in
// metres: object coordinates for objects, world (x, 0, z) on the ground, world (x, y, 0) on
// the wall. Every function is a pure function of its arguments.
#pragma once

#include "synth_geometry.h"
#include "synth_scene.h"

#include <cstdint>

namespace dlf::synth::internal {

/// v clamped to [0, 1], as a float.
inline float Clamp01(double v) { return static_cast<float>(v < 0 ? 0 : (v > 1 ? 1 : v)); }

/// Trilinear (smoothstep-weighted) value noise in [0, 1) on the integer lattice; at a lattice
/// point it equals HashToUnit(Hash3(x, y, z, seed)).
float ValueNoise(V3 p, uint32_t seed);
/// Fractal noise in [0, 1], mean ~0.5: `octaves` octaves of ValueNoise from `freq` cycles/m
/// (doubling, amplitude halving), each faded to 0.5 as its cycle shrinks from 4 to 2 pixels of
/// footprint `fp` (m / pixel); stops at the first invisible octave, 0.5 when none is visible.
float Fbm(V3 p, double freq, int octaves, double fp, uint32_t seed);
/// Coverage in [0, 1] of a line of half width hw (m) at signed distance `dist` (m) from its
/// centre line, box-filtered over one footprint fp (m): 1 inside, 0.5 at the edge, 0 beyond.
float LineCoverage(double dist, double hw, double fp);
/// Linear colour of material m at texture point p (m) with footprint fp (m / pixel), written
/// to rgb[0..2]: the pattern's mix of c0 and c1 (colours in [0, 1]) times 1 + a fine noise
/// layer of amplitude <= 1.5 * m.detail (so in [0, 1.5] for m.detail <= 0.33).
void EvalTexture(const Material& m, V3 p, double fp, float rgb[3]);

}  // namespace dlf::synth::internal
