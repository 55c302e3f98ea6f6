/// @file
/// Spectral measurement of a sampled signal at chosen frequencies: a Hann-windowed discrete-time
/// Fourier transform evaluated at any frequency (not only the FFT bins), the amplitude and phase
/// of a sinusoid at that frequency, and a peak search. Used to measure the trot oscillation of
/// the real Go1 log and to check the simulator's spectrum.
///
/// For x(t) = A sin(2 pi f t + phi) + ..., `sinusoid_at(t, x, f)` returns approximately
/// A e^{i phi} with t measured from `t[0]` (the Hann window's coherent gain is divided out:
/// X = 2 sum w_i (x_i - mean) e^{-i 2 pi f (t_i - t_0)} / sum w_i, and a sine has X = A e^{i(phi -
/// pi/2)}; the function adds the pi/2 back). Samples may be unevenly spaced (real logs jitter).
/// No allocation; O(n) per frequency.
#pragma once

#include <cmath>
#include <complex>
#include <cstddef>

namespace quadnav::sim {

/// The complex amplitude A e^{i phi} of the component A sin(2 pi f (t - t0) + phi) of x, over
/// the samples [0, n). Preconditions: n >= 2, t increasing.
inline std::complex<double> sinusoid_at(const double* t, const double* x, std::size_t n,
                                        double f) noexcept {
  constexpr double k_two_pi = 6.283185307179586476925;
  double mean = 0.0;
  for (std::size_t i = 0; i < n; ++i) mean += x[i];
  mean /= static_cast<double>(n);
  const double t0 = t[0], span = t[n - 1] - t[0];
  double re = 0.0, im = 0.0, wsum = 0.0;
  for (std::size_t i = 0; i < n; ++i) {
    const double u = span > 0.0 ? (t[i] - t0) / span : 0.0;
    const double w = 0.5 - 0.5 * std::cos(k_two_pi * u);
    const double ph = k_two_pi * f * (t[i] - t0);
    re += w * (x[i] - mean) * std::cos(ph);
    im -= w * (x[i] - mean) * std::sin(ph);
    wsum += w;
  }
  if (!(wsum > 0.0)) return {0.0, 0.0};
  // X = A e^{i(phi - pi/2)}; multiply by i to get A e^{i phi}
  const std::complex<double> x_f(2.0 * re / wsum, 2.0 * im / wsum);
  return x_f * std::complex<double>(0.0, 1.0);
}

/// The frequency in [f_lo, f_hi] (scanned in steps of `df`, then refined by a golden-section
/// search to 1e-4 Hz) where the windowed amplitude of x is largest.
inline double peak_frequency(const double* t, const double* x, std::size_t n, double f_lo,
                             double f_hi, double df = 0.01) noexcept {
  double best_f = f_lo, best_a = -1.0;
  for (double f = f_lo; f <= f_hi + 1e-12; f += df) {
    const double a = std::abs(sinusoid_at(t, x, n, f));
    if (a > best_a) {
      best_a = a;
      best_f = f;
    }
  }
  double a = best_f - df, b = best_f + df;
  const double g = 0.6180339887498949;
  double c = b - g * (b - a), d = a + g * (b - a);
  double fc = std::abs(sinusoid_at(t, x, n, c)), fd = std::abs(sinusoid_at(t, x, n, d));
  while (b - a > 1e-4) {
    if (fc > fd) {
      b = d;
      d = c;
      fd = fc;
      c = b - g * (b - a);
      fc = std::abs(sinusoid_at(t, x, n, c));
    } else {
      a = c;
      c = d;
      fc = fd;
      d = a + g * (b - a);
      fd = std::abs(sinusoid_at(t, x, n, d));
    }
  }
  return 0.5 * (a + b);
}

}  // namespace quadnav::sim
