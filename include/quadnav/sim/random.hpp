/// @file
/// A seeded, bit-reproducible random source for the simulators.
///
/// `std::normal_distribution` is implementation-defined (libstdc++ and libc++ give different
/// numbers for one seed), so the simulators use their own: xoshiro256** (Blackman and Vigna,
/// 2018) seeded through splitmix64, uniform doubles from the top 53 bits, and normals by
/// Marsaglia's polar method (only `std::log` and `std::sqrt`). On one platform and libm the
/// stream is bit-identical for a seed; across libms `std::log` may differ in the last bit.
/// No allocation; the state is 40 bytes.
#pragma once

#include <cmath>
#include <cstdint>

namespace quadnav::sim {

/// splitmix64 step (Steele, Lea and Flood 2014): spreads a seed over 64 bits.
constexpr std::uint64_t splitmix64(std::uint64_t& state) noexcept {
  state += 0x9E3779B97F4A7C15ULL;
  std::uint64_t z = state;
  z = (z ^ (z >> 30)) * 0xBF58476D1CE4E5B9ULL;
  z = (z ^ (z >> 27)) * 0x94D049BB133111EBULL;
  return z ^ (z >> 31);
}

/// xoshiro256** with Gaussian draws. `stream` selects an independent sequence for one seed (each
/// error term of a model uses its own stream, so switching one term off leaves the others'
/// realisations unchanged).
class rng {
 public:
  explicit rng(std::uint64_t seed = 1, std::uint64_t stream = 0) noexcept { reseed(seed, stream); }

  void reseed(std::uint64_t seed, std::uint64_t stream = 0) noexcept {
    std::uint64_t sm = seed ^ (0xD1B54A32D192ED03ULL * (stream + 1));
    for (auto& w : s_) w = splitmix64(sm);
    has_spare_ = false;
    spare_ = 0.0;
  }

  /// 64 random bits.
  std::uint64_t next() noexcept {
    const std::uint64_t result = rotl(s_[1] * 5, 7) * 9;
    const std::uint64_t t = s_[1] << 17;
    s_[2] ^= s_[0];
    s_[3] ^= s_[1];
    s_[1] ^= s_[2];
    s_[0] ^= s_[3];
    s_[2] ^= t;
    s_[3] = rotl(s_[3], 45);
    return result;
  }

  /// Uniform in [0, 1).
  double uniform() noexcept { return static_cast<double>(next() >> 11) * 0x1.0p-53; }

  /// Standard normal (Marsaglia polar method).
  double normal() noexcept {
    if (has_spare_) {
      has_spare_ = false;
      return spare_;
    }
    double u = 0.0, v = 0.0, s = 0.0;
    do {
      u = 2.0 * uniform() - 1.0;
      v = 2.0 * uniform() - 1.0;
      s = u * u + v * v;
    } while (s >= 1.0 || s == 0.0);
    const double m = std::sqrt(-2.0 * std::log(s) / s);
    spare_ = v * m;
    has_spare_ = true;
    return u * m;
  }

  /// Normal with standard deviation `sigma`.
  double normal(double sigma) noexcept { return sigma * normal(); }

 private:
  static constexpr std::uint64_t rotl(std::uint64_t x, int k) noexcept {
    return (x << k) | (x >> (64 - k));
  }
  std::uint64_t s_[4] = {};
  double spare_ = 0.0;
  bool has_spare_ = false;
};

}  // namespace quadnav::sim
