/// @file
/// The trot's periodic body oscillation: a sum of harmonics of the stride frequency in height,
/// roll, pitch and lateral sway, with the defaults MEASURED on the real Go1 IMU log (see
/// docs/simulator.md, "Measuring the Go1 gait", and tests/sim/test_go1_gait.cpp), and the
/// measurement itself (`measure_gait`), which the tests also run on the simulator's own IMU.
///
/// Model: with the stride phase phi(t) = 2 pi f_s t and an envelope e(t) in [0, 1] (0 standing,
/// 1 walking; smooth, so the motion stays C2),
///     q_c(t) = e(t) sum_k A_{c,k} sin(k phi(t) + psi_{c,k})   for c in {height, roll, pitch, lateral}
/// A trot moves one diagonal leg pair per half stride, so the body bobs at 2 f_s (k = 2); k = 1
/// carries the left/right asymmetry (sway, roll), k = 4 the sharpness of the foot strikes.
/// No allocation.
#pragma once

#include <cmath>
#include <complex>
#include <cstddef>
#include <cstdint>

#include "quadnav/core/static_vector.hpp"
#include "quadnav/sim/spectrum.hpp"

namespace quadnav::sim {

enum class gait_channel : std::uint8_t { height, roll, pitch, lateral };

/// One harmonic of one channel: A sin(k phi + psi). Units: m (height, lateral), rad (roll, pitch).
struct gait_component {
  gait_channel channel = gait_channel::height;
  int harmonic = 2;
  double amplitude = 0.0;
  double phase = 0.0;  ///< rad
};

/// The gait's frequency and harmonics.
struct gait_params {
  double stride_frequency = 2.0075;  ///< Hz (the body bobs at twice this)
  static_vector<gait_component, 16> components;

  /// The Unitree Go1's trot as measured on the real log `go1/go1_walk_400hz.csv` (SEROW project)
  /// by `measure_gait` (numbers and method in docs/simulator.md): all 16 measured components,
  /// rounded to 3 significant digits and 0.01 rad. Harmonic 2 = 4.015 Hz.
  static gait_params go1() noexcept {
    gait_params g;
    g.stride_frequency = 2.0075;
    using ch = gait_channel;
    const gait_component c[] = {
        {ch::height, 1, 0.00312, -0.68}, {ch::roll, 1, 0.00622, -2.57},
        {ch::pitch, 1, 0.00793, -1.21},  {ch::lateral, 1, 0.00053, 0.74},
        {ch::height, 2, 0.00360, 0.00},  {ch::roll, 2, 0.00731, 2.93},
        {ch::pitch, 2, 0.01785, 2.01},   {ch::lateral, 2, 0.00057, -2.44},
        {ch::height, 3, 0.00038, -0.04}, {ch::roll, 3, 0.00222, 1.77},
        {ch::pitch, 3, 0.00288, 0.06},   {ch::lateral, 3, 0.00016, -2.38},
        {ch::height, 4, 0.00033, 2.21},  {ch::roll, 4, 0.00309, -1.82},
        {ch::pitch, 4, 0.00614, -2.25},  {ch::lateral, 4, 0.00012, -0.74},
    };
    for (const auto& x : c) static_cast<void>(g.components.push_back(x));
    return g;
  }
};

/// A channel's value and its first two time derivatives.
struct gait_value {
  double q = 0.0, dq = 0.0, ddq = 0.0;
};

/// The oscillation at one instant.
struct gait_offsets {
  gait_value height, roll, pitch, lateral;
};

/// Evaluates the model for stride phase `phase` (rad), phase rate `phase_rate` (rad/s, constant
/// in time), and envelope e with derivatives `de`, `dde`. No allocation.
inline gait_offsets evaluate_gait(const gait_params& g, double phase, double phase_rate, double e,
                                  double de, double dde) noexcept {
  gait_offsets out;
  for (const auto& c : g.components) {
    const double k = static_cast<double>(c.harmonic);
    const double arg = k * phase + c.phase;
    const double s = c.amplitude * std::sin(arg);
    const double ds = c.amplitude * k * phase_rate * std::cos(arg);
    const double dds = -c.amplitude * k * k * phase_rate * phase_rate * std::sin(arg);
    gait_value* v = &out.height;
    switch (c.channel) {
      case gait_channel::height:
        v = &out.height;
        break;
      case gait_channel::roll:
        v = &out.roll;
        break;
      case gait_channel::pitch:
        v = &out.pitch;
        break;
      case gait_channel::lateral:
        v = &out.lateral;
        break;
    }
    v->q += e * s;
    v->dq += de * s + e * ds;
    v->ddq += dde * s + 2.0 * de * ds + e * dds;
  }
  return out;
}

/// Measures the gait from IMU samples of a walking segment (body frame x forward, y left, z up;
/// accelerometer = specific force [m/s^2], gyro [rad/s]; arrays of n samples, t increasing):
/// 1. the bob frequency is the peak of the vertical specific force in [2.5, 6] Hz, and the stride
///    frequency half of it;
/// 2. at each harmonic k f_s (k = 1..4) the complex amplitudes C of az, ay, wx, wy give
///    height = -C_az / w^2, roll = C_wx / (i w), pitch = C_wy / (i w), and lateral =
///    -(C_ay - g roll) / w^2 (a rolled body's y accelerometer also sees g sin(roll));
/// 3. phases are referred to the height's k = 2 term (set to 0 by a time shift).
/// Returns every channel and harmonic (16 components). No allocation.
inline gait_params measure_gait(const double* t, const double* ax_unused, const double* ay,
                                const double* az, const double* wx, const double* wy, std::size_t n,
                                double gravity = 9.81) noexcept {
  static_cast<void>(ax_unused);
  constexpr double k_two_pi = 6.283185307179586476925;
  gait_params g;
  const double f_bob = peak_frequency(t, az, n, 2.5, 6.0);
  g.stride_frequency = 0.5 * f_bob;
  std::complex<double> h[5], r[5], p[5], l[5];
  const std::complex<double> i_unit(0.0, 1.0);
  for (int k = 1; k <= 4; ++k) {
    const double f = k * g.stride_frequency;
    const double w = k_two_pi * f;
    const std::complex<double> c_az = sinusoid_at(t, az, n, f);
    const std::complex<double> c_ay = sinusoid_at(t, ay, n, f);
    const std::complex<double> c_wx = sinusoid_at(t, wx, n, f);
    const std::complex<double> c_wy = sinusoid_at(t, wy, n, f);
    h[k] = -c_az / (w * w);
    r[k] = c_wx / (i_unit * w);
    p[k] = c_wy / (i_unit * w);
    l[k] = -(c_ay - gravity * r[k]) / (w * w);
  }
  // time shift making the height's k = 2 phase zero: psi_k -> psi_k - k psi_h2 / 2
  const double ref = std::arg(h[2]) / 2.0;
  auto push = [&](gait_channel ch, int k, std::complex<double> z) {
    double ph = std::arg(z) - k * ref;
    ph = std::remainder(ph, k_two_pi);
    static_cast<void>(g.components.push_back(gait_component{ch, k, std::abs(z), ph}));
  };
  for (int k = 1; k <= 4; ++k) {
    push(gait_channel::height, k, h[k]);
    push(gait_channel::roll, k, r[k]);
    push(gait_channel::pitch, k, p[k]);
    push(gait_channel::lateral, k, l[k]);
  }
  return g;
}

/// The measured component of a channel and harmonic (amplitude 0 when absent).
inline gait_component find_component(const gait_params& g, gait_channel ch, int k) noexcept {
  for (const auto& c : g.components)
    if (c.channel == ch && c.harmonic == k) return c;
  return gait_component{ch, k, 0.0, 0.0};
}

}  // namespace quadnav::sim
