/// @file
/// The IMU model of the paper's eq. 13 with Kalibr/EuRoC continuous-time noise densities, its
/// exact discretisation for any sample period, and a seeded sample generator for simulation.
///
/// Eq. 13 (paper, with NOTES.md's reading): the accelerometer measures the specific force in the
/// IMU frame, a_m = imu_R_world (a_world - g_world) + b_a + n_a, and the gyroscope the angular
/// rate, w_m = w + b_w + n_w. quadnav keeps gravity as the physical vector g_world = (0, 0, -9.81)
/// m/s^2 (z up), so the paper's "+ g^w" is our "- g_world": at rest a_m = (0, 0, +9.81) rotated.
/// Biases are random walks: db/dt = n_b.
///
/// Densities are continuous-time, in Kalibr units: white noise sigma_c in [unit / sqrt(Hz)]
/// (accel m/s^2/sqrt(Hz), gyro rad/s/sqrt(Hz)) and bias random walk sigma_b in
/// [unit * sqrt(Hz)] (accel m/s^3/sqrt(Hz), gyro rad/s^2/sqrt(Hz)). For a sample period dt:
///   - one sample's white noise has sigma_d = sigma_c / sqrt(dt);
///   - the bias moves by sigma_bd = sigma_b * sqrt(dt) per sample;
///   - integrated over dt, the white noise adds sigma_c^2 * dt to the velocity (or angle)
///     variance and the bias walk adds sigma_b^2 * dt to the bias variance (Trawny and
///     Roumeliotis, "Indirect Kalman filter for 3D attitude estimation", 2005, sec. 2.1; the
///     Kalibr wiki "IMU Noise Model"). These hold for any dt, not just the nominal rate.
///
/// Nothing here allocates except `read_kalibr_imu_yaml` (file I/O, not a per-sample path).
#pragma once

#include <Eigen/Core>
#include <cmath>
#include <cstdint>
#include <cstdio>
#include <cstdlib>
#include <cstring>
#include <random>
#include <string_view>

#include "quadnav/core/detail/text_input.hpp"
#include "quadnav/core/status.hpp"

namespace quadnav::imu {

/// One IMU sample: time in integer nanoseconds (exact for EuRoC's ns stamps), gyro [rad/s] and
/// accelerometer [m/s^2] in the IMU frame.
template <class Scalar>
struct imu_sample {
  std::int64_t t_ns = 0;
  Eigen::Matrix<Scalar, 3, 1> gyro = Eigen::Matrix<Scalar, 3, 1>::Zero();
  Eigen::Matrix<Scalar, 3, 1> accel = Eigen::Matrix<Scalar, 3, 1>::Zero();
  /// Seconds since the epoch of t_ns.
  double t() const noexcept { return static_cast<double>(t_ns) * 1e-9; }
  bool finite() const noexcept { return gyro.allFinite() && accel.allFinite(); }
};

/// Discrete noise for one sample period (see the file comment for the formulas).
template <class Scalar>
struct discrete_noise {
  Scalar accel_sigma;       ///< one sample's accelerometer white noise [m/s^2]
  Scalar gyro_sigma;        ///< one sample's gyro white noise [rad/s]
  Scalar accel_bias_sigma;  ///< accelerometer bias step per sample [m/s^2]
  Scalar gyro_bias_sigma;   ///< gyro bias step per sample [rad/s]
};

/// Continuous-time IMU noise densities (Kalibr `imu.yaml` keys in comments).
template <class Scalar>
struct noise_densities {
  Scalar accel_noise_density = Scalar(2.0e-3);    ///< accelerometer_noise_density [m/s^2/sqrt(Hz)]
  Scalar accel_random_walk = Scalar(3.0e-3);      ///< accelerometer_random_walk [m/s^3/sqrt(Hz)]
  Scalar gyro_noise_density = Scalar(1.6968e-4);  ///< gyroscope_noise_density [rad/s/sqrt(Hz)]
  Scalar gyro_random_walk = Scalar(1.9393e-5);    ///< gyroscope_random_walk [rad/s^2/sqrt(Hz)]

  /// Per-sample values for the sample period `dt` > 0 [s].
  discrete_noise<Scalar> discretise(Scalar dt) const noexcept {
    const Scalar s = std::sqrt(dt);
    return {accel_noise_density / s, gyro_noise_density / s, accel_random_walk * s,
            gyro_random_walk * s};
  }
  /// Variance added over `dt` by the white noise to velocity (accel) and angle (gyro), and by the
  /// bias walks to the biases: sigma^2 * dt each.
  Scalar velocity_variance(Scalar dt) const noexcept {
    return accel_noise_density * accel_noise_density * dt;
  }
  Scalar angle_variance(Scalar dt) const noexcept {
    return gyro_noise_density * gyro_noise_density * dt;
  }
  Scalar accel_bias_variance(Scalar dt) const noexcept {
    return accel_random_walk * accel_random_walk * dt;
  }
  Scalar gyro_bias_variance(Scalar dt) const noexcept {
    return gyro_random_walk * gyro_random_walk * dt;
  }

  /// The white-noise densities times `white` and the random walks times `walk` (inflation).
  noise_densities scaled(Scalar white, Scalar walk) const noexcept {
    return {accel_noise_density * white, accel_random_walk * walk, gyro_noise_density * white,
            gyro_random_walk * walk};
  }
  bool valid() const noexcept {
    return accel_noise_density > 0 && gyro_noise_density > 0 && accel_random_walk >= 0 &&
           gyro_random_walk >= 0 && std::isfinite(accel_noise_density) &&
           std::isfinite(gyro_noise_density) && std::isfinite(accel_random_walk) &&
           std::isfinite(gyro_random_walk);
  }
  template <class T>
  noise_densities<T> cast() const noexcept {
    return {static_cast<T>(accel_noise_density), static_cast<T>(accel_random_walk),
            static_cast<T>(gyro_noise_density), static_cast<T>(gyro_random_walk)};
  }
};

/// The standard gravity vector in a z-up world frame [m/s^2].
template <class Scalar>
inline Eigen::Matrix<Scalar, 3, 1> gravity_world(Scalar g = Scalar(9.81)) noexcept {
  return Eigen::Matrix<Scalar, 3, 1>(Scalar(0), Scalar(0), -g);
}

/// Eq. 13 without noise: the ideal accelerometer and gyro readings of a body with orientation
/// `world_R_imu`, world acceleration `world_a`, body rate `imu_omega` and biases.
template <class Scalar>
inline void eq13_ideal(
    const Eigen::Matrix<Scalar, 3, 3>& world_R_imu, const Eigen::Matrix<Scalar, 3, 1>& world_a,
    const Eigen::Matrix<Scalar, 3, 1>& imu_omega, const Eigen::Matrix<Scalar, 3, 1>& g_world,
    const Eigen::Matrix<Scalar, 3, 1>& accel_bias, const Eigen::Matrix<Scalar, 3, 1>& gyro_bias,
    Eigen::Matrix<Scalar, 3, 1>& accel_out, Eigen::Matrix<Scalar, 3, 1>& gyro_out) noexcept {
  accel_out = world_R_imu.transpose() * (world_a - g_world) + accel_bias;
  gyro_out = imu_omega + gyro_bias;
}

/// Seeded generator of eq. 13's noise: white noise per sample and bias random walks, for any
/// (varying) sample period. No allocation.
template <class Scalar>
class noise_generator {
 public:
  using vec3 = Eigen::Matrix<Scalar, 3, 1>;
  noise_generator(const noise_densities<Scalar>& d, std::uint64_t seed) noexcept
      : d_(d), rng_(seed) {}

  /// Sets the current biases (e.g. an initial turn-on bias).
  void set_biases(const vec3& accel_bias, const vec3& gyro_bias) noexcept {
    ba_ = accel_bias;
    bg_ = gyro_bias;
  }
  const vec3& accel_bias() const noexcept { return ba_; }
  const vec3& gyro_bias() const noexcept { return bg_; }

  /// Advances the bias walks by `dt` > 0 and returns noisy readings from the ideal ones (without
  /// bias) `accel_true`, `gyro_true`: m = true + bias + white noise.
  void corrupt(Scalar dt, const vec3& accel_true, const vec3& gyro_true, vec3& accel_out,
               vec3& gyro_out) noexcept {
    const discrete_noise<Scalar> n = d_.discretise(dt);
    for (int i = 0; i < 3; ++i) {
      ba_(i) += n.accel_bias_sigma * normal();
      bg_(i) += n.gyro_bias_sigma * normal();
    }
    for (int i = 0; i < 3; ++i) {
      accel_out(i) = accel_true(i) + ba_(i) + n.accel_sigma * normal();
      gyro_out(i) = gyro_true(i) + bg_(i) + n.gyro_sigma * normal();
    }
  }

 private:
  Scalar normal() noexcept { return static_cast<Scalar>(dist_(rng_)); }
  noise_densities<Scalar> d_;
  std::mt19937_64 rng_;
  std::normal_distribution<double> dist_{0.0, 1.0};
  vec3 ba_ = vec3::Zero();
  vec3 bg_ = vec3::Zero();
};

namespace detail {

/// The reader of `read_kalibr_imu_yaml` over any fgets-style line source.
template <class Lines>
expected<noise_densities<double>> parse_kalibr_imu_yaml_lines(Lines& lines) noexcept {
  static constexpr const char* keys[4] = {"accelerometer_noise_density",
                                          "accelerometer_random_walk", "gyroscope_noise_density",
                                          "gyroscope_random_walk"};
  double values[4] = {0, 0, 0, 0};
  bool found[4] = {false, false, false, false};
  char line[1024];
  while (lines.gets(line, sizeof line)) {
    const char* p = line;
    while (*p == ' ' || *p == '\t') ++p;
    for (int k = 0; k < 4; ++k) {
      const std::size_t n = std::strlen(keys[k]);
      if (!found[k] && std::strncmp(p, keys[k], n) == 0 && p[n] == ':') {
        char* end = nullptr;
        const double v = std::strtod(p + n + 1, &end);
        if (end == p + n + 1 || !(v > 0.0) || !std::isfinite(v)) {
          return status(errc::parse_error,
                        "kalibr imu yaml: a noise value is not a positive number");
        }
        values[k] = v;
        found[k] = true;
      }
    }
  }
  for (bool b : found)
    if (!b) return status(errc::parse_error, "kalibr imu yaml: a noise density key is missing");
  noise_densities<double> d;
  d.accel_noise_density = values[0];
  d.accel_random_walk = values[1];
  d.gyro_noise_density = values[2];
  d.gyro_random_walk = values[3];
  return d;
}

}  // namespace detail

/// The noise densities of a Kalibr `imu.yaml` held in memory (see `read_kalibr_imu_yaml`).
inline expected<noise_densities<double>> parse_kalibr_imu_yaml(std::string_view text) noexcept {
  quadnav::detail::memory_lines lines(text);
  return detail::parse_kalibr_imu_yaml_lines(lines);
}

/// Reads the four noise densities from a Kalibr `imu.yaml` (e.g. EuRoC's
/// `kalibr_imu_chain.yaml`): keys `accelerometer_noise_density`, `accelerometer_random_walk`,
/// `gyroscope_noise_density`, `gyroscope_random_walk` (the first occurrence of each, so the first
/// IMU of a chain). Fails with `io_error` (cannot open), `parse_error` (a key is missing or its
/// value is not a positive number). Reads the file with stdio; allocates nothing else.
inline expected<noise_densities<double>> read_kalibr_imu_yaml(const char* path) noexcept {
  std::FILE* f = std::fopen(path, "r");
  if (f == nullptr) return status(errc::io_error, "kalibr imu yaml: cannot open the file");
  quadnav::detail::file_lines lines(f);
  auto r = detail::parse_kalibr_imu_yaml_lines(lines);
  std::fclose(f);
  return r;
}

}  // namespace quadnav::imu
