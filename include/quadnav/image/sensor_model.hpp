/// @file
/// A physical night-sensor model: turns a well-exposed 8-bit frame into the frame a linear
/// camera would record with much less light.
///
/// Per pixel: linear irradiance E = (v / 255)^display_gamma (undoes the display encoding of the
/// source image); expected electrons mu = E * exposure * full_well; recorded electrons
/// e = Poisson(mu) + Normal(0, read_noise) (shot and read noise); output DN = round(e / full_well
/// * 255)^(1 / output_gamma) clamped to [0, 255] (8-bit quantisation; output_gamma = 1 is a linear
/// machine-vision sensor such as the EuRoC MT9V034).
///
/// The random numbers come from `std::mt19937` (portable by the standard) through this file's own
/// Poisson and normal samplers (the standard distributions are implementation-defined), so a
/// seed gives the same frame on every platform up to last-ulp differences of `exp`/`log`.
/// A renderer may reuse the model: `render` takes any view and allocates nothing.
#pragma once

#include <cmath>
#include <cstdint>
#include <random>

#include "quadnav/core/status.hpp"
#include "quadnav/image/view.hpp"

namespace quadnav::image {

/// Parameters of the night sensor model.
struct night_sensor_params {
  double exposure = 0.15;      ///< irradiance scale (1 = the source exposure), in (0, 1]
  double display_gamma = 2.2;  ///< gamma that encoded the source image (sRGB-like: 2.2)
  double full_well = 1000.0;   ///< electrons at 255 DN (sets the shot noise), > 0
  double read_noise = 3.0;     ///< read noise in electrons (standard deviation), >= 0
  double output_gamma = 1.0;   ///< 1 = linear output; 2.2 re-encodes for display
  std::uint32_t seed = 1;      ///< random seed

  status validate() const noexcept {
    auto in = [](double v, double lo, double hi) { return std::isfinite(v) && v >= lo && v <= hi; };
    if (!in(exposure, 1e-6, 1.0))
      return status(errc::invalid_argument, "exposure must be in (0, 1]");
    if (!in(display_gamma, 0.1, 10.0) || !in(output_gamma, 0.1, 10.0))
      return status(errc::invalid_argument, "gammas must be in [0.1, 10]");
    if (!in(full_well, 1.0, 1e7))
      return status(errc::invalid_argument, "full_well must be in [1, 1e7]");
    if (!in(read_noise, 0.0, 1e5)) return status(errc::invalid_argument, "read_noise must be >= 0");
    return status::success();
  }
};

/// The seeded night sensor. Each `render` call draws fresh noise from the generator; `reseed`
/// restarts the sequence. About 5 KiB of state (the Mersenne twister), no heap.
class night_sensor {
 public:
  night_sensor() noexcept : night_sensor(night_sensor_params{}) {}
  /// Invalid parameters are kept and make render() fail with invalid_argument.
  explicit night_sensor(const night_sensor_params& p) noexcept : p_(p), rng_(p.seed) {
    for (int v = 0; v < 256; ++v)
      linear_[v] = std::pow(static_cast<double>(v) / 255.0, p_.display_gamma);
  }

  const night_sensor_params& params() const noexcept { return p_; }
  /// Restarts the random sequence (the same seed then gives the same frames again).
  void reseed(std::uint32_t seed) noexcept {
    rng_.seed(seed);
    has_spare_ = false;
  }

  /// Renders the night frame of `clean` into `out` (same size; in place allowed).
  /// Errors (nothing written): invalid views, different sizes, overlapping distinct views,
  /// invalid parameters.
  status render(const_gray8_view clean, gray8_view out) noexcept {
    QUADNAV_TRY(p_.validate());
    QUADNAV_TRY(clean.validate());
    QUADNAV_TRY(const_gray8_view(out).validate());
    if (clean.width() != out.width() || clean.height() != out.height())
      return status(errc::bad_size, "sensor model input and output differ in size");
    if (!same_pixels(clean, out) && overlaps(clean, out))
      return status(errc::invalid_argument, "sensor model input and output overlap but differ");
    const double scale = p_.exposure * p_.full_well;
    const double inv_gamma = 1.0 / p_.output_gamma;
    for (int y = 0; y < clean.height(); ++y) {
      const std::uint8_t* src = clean.row(y);
      std::uint8_t* dst = out.row(y);
      for (int x = 0; x < clean.width(); ++x) {
        const double mu = linear_[src[x]] * scale;
        double e = poisson(mu) + p_.read_noise * normal();
        double dn = e / p_.full_well;
        dn = dn <= 0.0 ? 0.0 : (dn >= 1.0 ? 1.0 : dn);
        if (p_.output_gamma != 1.0) dn = std::pow(dn, inv_gamma);
        dst[x] = static_cast<std::uint8_t>(std::floor(dn * 255.0 + 0.5));
      }
    }
    return status::success();
  }

  /// A uniform number in [0, 1) with 53 random bits.
  double uniform() noexcept {
    const std::uint64_t hi = rng_() >> 5;  // 27 bits
    const std::uint64_t lo = rng_() >> 6;  // 26 bits
    return static_cast<double>((hi << 26) | lo) * (1.0 / 9007199254740992.0);
  }
  /// A standard normal number (Box-Muller, one of the pair kept).
  double normal() noexcept {
    if (has_spare_) {
      has_spare_ = false;
      return spare_;
    }
    double u1 = uniform();
    while (u1 <= 0.0) u1 = uniform();
    const double u2 = uniform();
    const double r = std::sqrt(-2.0 * std::log(u1));
    const double t = 6.283185307179586 * u2;
    spare_ = r * std::sin(t);
    has_spare_ = true;
    return r * std::cos(t);
  }
  /// A Poisson number of mean `mu` >= 0: exact (Knuth) below 30, rounded normal above
  /// (the relative error of that approximation is below the read noise there).
  double poisson(double mu) noexcept {
    if (mu <= 0.0) return 0.0;
    if (mu < 30.0) {
      const double limit = std::exp(-mu);
      double prod = uniform();
      int k = 0;
      while (prod > limit) {
        ++k;
        prod *= uniform();
      }
      return static_cast<double>(k);
    }
    const double v = std::floor(mu + std::sqrt(mu) * normal() + 0.5);
    return v < 0.0 ? 0.0 : v;
  }

 private:
  night_sensor_params p_;
  std::mt19937 rng_;
  double linear_[256];
  double spare_ = 0.0;
  bool has_spare_ = false;
};

}  // namespace quadnav::image
