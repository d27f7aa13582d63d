// Counter-based randomness for the simulator (internal to sim/).
//
// Every random quantity is a pure function of (seed, stream, index...), never
// of call order, so frames render identically on any thread and in any order.
#pragma once

#include <cmath>
#include <cstdint>

namespace combwatch::sim::detail {

// SplitMix64 finaliser: a bijective 64-bit mix.
inline uint64_t Mix64(uint64_t z) {
  z += 0x9E3779B97F4A7C15ull;
  z = (z ^ (z >> 30)) * 0xBF58476D1CE4E5B9ull;
  z = (z ^ (z >> 27)) * 0x94D049BB133111EBull;
  return z ^ (z >> 31);
}

inline uint64_t Hash(uint64_t a, uint64_t b) { return Mix64(a ^ Mix64(b + 0x632BE59BD9B4E019ull)); }
inline uint64_t Hash(uint64_t a, uint64_t b, uint64_t c) { return Hash(Hash(a, b), c); }
inline uint64_t Hash(uint64_t a, uint64_t b, uint64_t c, uint64_t d) { return Hash(Hash(a, b, c), d); }

// [0, 1) from the top 53 bits.
inline double ToUnit(uint64_t h) { return static_cast<double>(h >> 11) * 0x1.0p-53; }

// Standard normal from one hash (Box-Muller on its two halves).
inline double ToGaussian(uint64_t h) {
  const double u1 = (static_cast<double>(h >> 32) + 0.5) * 0x1.0p-32;
  const double u2 = static_cast<double>(h & 0xFFFFFFFFull) * 0x1.0p-32;
  return std::sqrt(-2.0 * std::log(u1)) * std::cos(6.283185307179586 * u2);
}

// Approximately standard normal, cheap enough for every pixel: the sum of four
// 16-bit uniforms (Irwin-Hall), centred and scaled.
inline float ToGaussianFast(uint64_t h) {
  const uint32_t s = static_cast<uint32_t>(h & 0xFFFF) + static_cast<uint32_t>((h >> 16) & 0xFFFF) +
                     static_cast<uint32_t>((h >> 32) & 0xFFFF) + static_cast<uint32_t>(h >> 48);
  return (static_cast<float>(s) - 131070.0f) * (1.0f / 37837.23f);
}

// Streams keep the random quantities of different purposes independent.
enum Stream : uint64_t {
  kStreamTexture = 1,
  kStreamCell,
  kStreamLattice,
  kStreamBee,
  kStreamBeeKnot,
  kStreamCluster,
  kStreamRowLight,
  kStreamFrameGain,
  kStreamSensorNoise,
  kStreamAffine,
  kStreamReportNoise,
  kStreamRowDrift,
  kStreamJump,
};

// A sequential generator for construction-time draws that are naturally a list
// (bee population, clusters). Seeded from (seed, stream), so still deterministic.
class Rng {
 public:
  Rng(uint64_t seed, uint64_t stream) : state_(Hash(seed, stream)) {}
  uint64_t Next() { return Mix64(state_++); }
  double Uniform() { return ToUnit(Next()); }
  double Uniform(double lo, double hi) { return lo + (hi - lo) * Uniform(); }
  double Gaussian() { return ToGaussian(Next()); }

 private:
  uint64_t state_;
};

inline float Smoothstep(float e0, float e1, float x) {
  float t = (x - e0) / (e1 - e0);
  t = t < 0.f ? 0.f : (t > 1.f ? 1.f : t);
  return t * t * (3.f - 2.f * t);
}

inline float Clamp01(float x) { return x < 0.f ? 0.f : (x > 1.f ? 1.f : x); }

inline float Mix(float a, float b, float t) { return a + (b - a) * t; }

}  // namespace combwatch::sim::detail
