// Internal: portable deterministic random numbers and hashes for the generator.
// Only integer arithmetic and exact conversions (u32 * 2^-32) are used, so every value is
// identical on every machine.
#pragma once

#include <cmath>
#include <cstdint>

namespace dlf::synth::internal {

/// PCG32 (XSH-RR output, 64-bit LCG state), after M. O'Neill's description.
class Pcg32 {
 public:
  explicit Pcg32(uint64_t seed, uint64_t stream = 0x5851f42d4c957f2dULL) {
    inc_ = (stream << 1u) | 1u;
    state_ = 0;
    Next();
    state_ += seed;
    Next();
  }
  uint32_t Next() {
    const uint64_t old = state_;
    state_ = old * 6364136223846793005ULL + inc_;
    const uint32_t xorshifted = static_cast<uint32_t>(((old >> 18u) ^ old) >> 27u);
    const uint32_t rot = static_cast<uint32_t>(old >> 59u);
    return (xorshifted >> rot) | (xorshifted << ((32u - rot) & 31u));
  }
  /// Uniform in [0, 1), 32 random bits (exact in double).
  double Uniform() { return Next() * (1.0 / 4294967296.0); }
  double Uniform(double lo, double hi) { return lo + (hi - lo) * Uniform(); }
  /// Uniform integer in [lo, hi] (inclusive); tiny modulo bias is irrelevant here.
  int UniformInt(int lo, int hi) {
    const uint32_t span = static_cast<uint32_t>(hi - lo) + 1u;
    return lo + static_cast<int>(Next() % span);
  }
  bool Bernoulli(double p) { return Uniform() < p; }
  /// Approximately standard normal: Irwin-Hall sum of 4 uniforms, rescaled to unit variance.
  double Normal() {
    const double s = Uniform() + Uniform() + Uniform() + Uniform();
    return (s - 2.0) * 1.7320508075688772;
  }

 private:
  uint64_t state_ = 0, inc_ = 1;
};

/// 32-bit integer mixing (xorshift-multiply avalanche).
inline uint32_t Mix32(uint32_t x) {
  x ^= x >> 16;
  x *= 0x7feb352dU;
  x ^= x >> 15;
  x *= 0x846ca68bU;
  x ^= x >> 16;
  return x;
}

/// Hash of a 3D lattice point and a seed.
inline uint32_t Hash3(int32_t x, int32_t y, int32_t z, uint32_t seed) {
  uint32_t h = Mix32(seed ^ 0x9e3779b9U);
  h = Mix32(h ^ static_cast<uint32_t>(x));
  h = Mix32(h ^ static_cast<uint32_t>(y) * 0x85ebca6bU);
  h = Mix32(h ^ static_cast<uint32_t>(z) * 0xc2b2ae35U);
  return h;
}

/// Hash -> [0, 1).
inline float HashToUnit(uint32_t h) { return static_cast<float>(h >> 8) * (1.0f / 16777216.0f); }

/// 64-bit seed combination (SplitMix64 finaliser).
inline uint64_t Mix64(uint64_t z) {
  z += 0x9e3779b97f4a7c15ULL;
  z = (z ^ (z >> 30)) * 0xbf58476d1ce4e5b9ULL;
  z = (z ^ (z >> 27)) * 0x94d049bb133111ebULL;
  return z ^ (z >> 31);
}

}  // namespace dlf::synth::internal
