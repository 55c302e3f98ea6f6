/// @file
/// Minimal SO(3) helpers for the error-state filter: hat, exp and log on quaternions, with
/// small-angle series that are exact to rounding in float and double. No allocation.
#pragma once

#include <Eigen/Core>
#include <Eigen/Geometry>
#include <cmath>

namespace quadnav::fusion {

/// The skew-symmetric matrix [w]x with [w]x v = w x v.
template <class S>
inline Eigen::Matrix<S, 3, 3> hat(const Eigen::Matrix<S, 3, 1>& w) noexcept {
  Eigen::Matrix<S, 3, 3> m;
  m << S(0), -w.z(), w.y(), w.z(), S(0), -w.x(), -w.y(), w.x(), S(0);
  return m;
}

/// Exp: rotation vector -> unit quaternion.
///
/// Below `so3_exp_series_max` (0.125 rad: an IMU step of 5 ms up to 50 rad/s) the half-angle
/// cosine and sin(t/2)/t come from their Taylor series in t^2 to the t^8 term; the first term
/// left out is below 1e-19 relative, under half an ulp in double, so the series is as accurate
/// as std::sin / std::cos there and costs a few multiply-adds instead of two library calls
/// (the propagation calls this once per IMU sample).
template <class S>
inline constexpr S so3_exp_series_max = S(0.125);

template <class S>
inline Eigen::Quaternion<S> so3_exp(const Eigen::Matrix<S, 3, 1>& w) noexcept {
  const S x = w.squaredNorm();  // theta^2
  S real, k;
  if (x < so3_exp_series_max<S> * so3_exp_series_max<S>) {
    // cos(t/2) = sum (-1)^n t^2n / (4^n (2n)!), sin(t/2)/t = sum (-1)^n t^2n / (2 4^n (2n+1)!).
    real = S(1) +
           x * (S(-1.0 / 8) + x * (S(1.0 / 384) + x * (S(-1.0 / 46080) + x * S(1.0 / 10321920))));
    k = S(0.5) +
        x * (S(-1.0 / 48) + x * (S(1.0 / 3840) + x * (S(-1.0 / 645120) + x * S(1.0 / 185794560))));
  } else {
    const S theta = std::sqrt(x);
    real = std::cos(S(0.5) * theta);
    k = std::sin(S(0.5) * theta) / theta;
  }
  Eigen::Quaternion<S> q(real, k * w.x(), k * w.y(), k * w.z());
  q.normalize();
  return q;
}

/// Log: unit quaternion -> rotation vector in [-pi, pi].
template <class S>
inline Eigen::Matrix<S, 3, 1> so3_log(const Eigen::Quaternion<S>& q_in) noexcept {
  Eigen::Quaternion<S> q = q_in;
  if (q.w() < S(0)) q.coeffs() = -q.coeffs();
  const Eigen::Matrix<S, 3, 1> v = q.vec();
  const S n = v.norm();
  if (n < S(1e-6)) return (S(2) / q.w()) * v;  // theta ~ 2 n / w
  const S theta = S(2) * std::atan2(n, q.w());
  return (theta / n) * v;
}

}  // namespace quadnav::fusion
