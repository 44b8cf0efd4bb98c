// A deterministic random number generator whose outputs are the same on every platform and
// standard library: std::mt19937_64 (its output sequence is fixed by the C++ standard) with
// our own mappings to integers, uniform reals and normal deviates (the std:: distributions are
// implementation-defined and differ between libstdc++, libc++ and MSVC). Next, UniformIndex and
// Uniform01 are bit-identical everywhere; Normal uses std::log / std::cos, which may differ in the
// last bit between C libraries.
#pragma once

#include <cmath>
#include <cstdint>
#include <numbers>
#include <random>

namespace dlf::synth {

class DeterministicRng {
 public:
  explicit DeterministicRng(uint64_t seed) : engine_(seed) {}

  /// The next raw 64-bit output of std::mt19937_64.
  uint64_t Next() { return engine_(); }

  /// Uniform integer in [0, n), n > 0, without bias: Lemire's multiply-and-reject method
  /// (r * n as a 128-bit product, high 64 bits taken; low parts below 2^64 mod n are rejected).
  uint64_t UniformIndex(uint64_t n) {
    unsigned __int128 m = static_cast<unsigned __int128>(Next()) * n;
    uint64_t low = static_cast<uint64_t>(m);
    if (low < n) {
      const uint64_t threshold = (0 - n) % n;  // 2^64 mod n
      while (low < threshold) {
        m = static_cast<unsigned __int128>(Next()) * n;
        low = static_cast<uint64_t>(m);
      }
    }
    return static_cast<uint64_t>(m >> 64);
  }

  /// Uniform double in [0, 1): the top 53 bits of one output times 2^-53.
  double Uniform01() { return static_cast<double>(Next() >> 11) * 0x1.0p-53; }

  /// Standard normal deviate by the Box-Muller transform of two Uniform01() draws
  /// (u1 mapped to (0, 1] so that log is finite); uses exactly two outputs per call.
  double Normal() {
    const double u1 = 1.0 - Uniform01();
    const double u2 = Uniform01();
    return std::sqrt(-2.0 * std::log(u1)) * std::cos(2.0 * std::numbers::pi * u2);
  }

 private:
  std::mt19937_64 engine_;
};

}  // namespace dlf::synth
