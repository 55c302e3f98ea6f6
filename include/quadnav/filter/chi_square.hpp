/// @file
/// Chi-square distribution helpers for Mahalanobis gates and consistency bounds (NEES/NIS).
///
/// The CDF is the regularised lower incomplete gamma function P(k/2, x/2), evaluated by its
/// power series below the mode and by a Lentz continued fraction above it (the classic split,
/// e.g. Press et al., Numerical Recipes, ch. 6.2). The quantile inverts the CDF by safeguarded
/// Newton steps from the Wilson-Hilferty start. Everything is `double`, allocation-free and
/// noexcept; none of it sits on a per-sample path (gates cache their threshold).
#pragma once

#include <cmath>

namespace quadnav::filter {

namespace detail {

/// Regularised lower incomplete gamma P(a, x) for a > 0, x >= 0.
inline double gamma_p(double a, double x) noexcept {
  if (!(x > 0.0)) return 0.0;
  const double log_prefix = a * std::log(x) - x - std::lgamma(a);
  if (x < a + 1.0) {
    // Series: P = e^{-x} x^a / Gamma(a+1) * sum x^n / ((a+1)...(a+n)).
    double term = 1.0 / a;
    double sum = term;
    double ap = a;
    for (int n = 0; n < 500; ++n) {
      ap += 1.0;
      term *= x / ap;
      sum += term;
      if (std::fabs(term) < std::fabs(sum) * 1e-16) break;
    }
    return sum * std::exp(log_prefix);
  }
  // Continued fraction for Q = 1 - P (modified Lentz).
  const double tiny = 1e-300;
  double b = x + 1.0 - a;
  double c = 1.0 / tiny;
  double d = 1.0 / b;
  double h = d;
  for (int i = 1; i < 500; ++i) {
    const double an = -static_cast<double>(i) * (static_cast<double>(i) - a);
    b += 2.0;
    d = an * d + b;
    if (std::fabs(d) < tiny) d = tiny;
    c = b + an / c;
    if (std::fabs(c) < tiny) c = tiny;
    d = 1.0 / d;
    const double delta = d * c;
    h *= delta;
    if (std::fabs(delta - 1.0) < 1e-16) break;
  }
  return 1.0 - std::exp(log_prefix) * h;
}

/// Standard normal quantile (Acklam's rational approximation, |error| < 1.2e-9).
inline double normal_quantile(double p) noexcept {
  static constexpr double a[] = {-3.969683028665376e+01, 2.209460984245205e+02,
                                 -2.759285104469687e+02, 1.383577518672690e+02,
                                 -3.066479806614716e+01, 2.506628277459239e+00};
  static constexpr double b[] = {-5.447609879822406e+01, 1.615858368580409e+02,
                                 -1.556989798598866e+02, 6.680131188771972e+01,
                                 -1.328068155288572e+01};
  static constexpr double c[] = {-7.784894002430293e-03, -3.223964580411365e-01,
                                 -2.400758277161838e+00, -2.549732539343734e+00,
                                 4.374664141464968e+00,  2.938163982698783e+00};
  static constexpr double d[] = {7.784695709041462e-03, 3.224671290700398e-01,
                                 2.445134137142996e+00, 3.754408661907416e+00};
  const double lo = 0.02425;
  if (p < lo) {
    const double q = std::sqrt(-2.0 * std::log(p));
    return (((((c[0] * q + c[1]) * q + c[2]) * q + c[3]) * q + c[4]) * q + c[5]) /
           ((((d[0] * q + d[1]) * q + d[2]) * q + d[3]) * q + 1.0);
  }
  if (p > 1.0 - lo) return -normal_quantile(1.0 - p);
  const double q = p - 0.5;
  const double r = q * q;
  return (((((a[0] * r + a[1]) * r + a[2]) * r + a[3]) * r + a[4]) * r + a[5]) * q /
         (((((b[0] * r + b[1]) * r + b[2]) * r + b[3]) * r + b[4]) * r + 1.0);
}

}  // namespace detail

/// P(X <= x) for X ~ chi-square with `dof` degrees of freedom. Precondition: dof > 0.
inline double chi_square_cdf(double x, double dof) noexcept {
  return detail::gamma_p(0.5 * dof, 0.5 * x);
}

/// The `p`-quantile of chi-square(`dof`): the x with P(X <= x) = p. Preconditions: dof > 0 and
/// 0 < p < 1 (returns NaN otherwise). Accurate to ~1e-10 relative.
inline double chi_square_quantile(double p, double dof) noexcept {
  if (!(p > 0.0 && p < 1.0) || !(dof > 0.0)) return std::nan("");
  // Wilson-Hilferty start.
  const double z = detail::normal_quantile(p);
  const double h = 2.0 / (9.0 * dof);
  double x = dof * std::pow(std::fmax(1.0 - h + z * std::sqrt(h), 1e-3), 3.0);
  double lo = 0.0, hi = std::fmax(10.0 * dof, x * 4.0) + 100.0;
  const double a = 0.5 * dof;
  for (int it = 0; it < 200; ++it) {
    const double f = chi_square_cdf(x, dof) - p;
    if (f > 0.0)
      hi = x;
    else
      lo = x;
    // Density of chi-square(dof) at x.
    const double log_pdf = (a - 1.0) * std::log(x) - 0.5 * x - a * std::log(2.0) - std::lgamma(a);
    const double pdf = std::exp(log_pdf);
    double next = pdf > 0.0 ? x - f / pdf : 0.5 * (lo + hi);
    if (!(next > lo && next < hi)) next = 0.5 * (lo + hi);
    if (std::fabs(next - x) <= 1e-13 * std::fmax(1.0, x)) return next;
    x = next;
  }
  return x;
}

/// Two-sided bounds [lo, hi] that the average of `n` independent chi-square(`dof`) draws lies in
/// with probability `p` (the sum is chi-square(n*dof); Bar-Shalom et al., Estimation with
/// Applications to Tracking and Navigation, 2001, sec. 5.4, the NEES/NIS test).
struct chi_square_interval {
  double lo, hi;
};
inline chi_square_interval average_chi_square_bounds(double p, double dof, double n) noexcept {
  const double tail = 0.5 * (1.0 - p);
  return {chi_square_quantile(tail, n * dof) / n, chi_square_quantile(1.0 - tail, n * dof) / n};
}

}  // namespace quadnav::filter
