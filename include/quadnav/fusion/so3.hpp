/// @file
/// Minimal SO(3) helpers for the error-state filter: hat, exp and log on quaternions, with
/// small-angle branches that are exact to rounding in float and double. No allocation.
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
template <class S>
inline Eigen::Quaternion<S> so3_exp(const Eigen::Matrix<S, 3, 1>& w) noexcept {
  const S theta2 = w.squaredNorm();
  const S theta = std::sqrt(theta2);
  S real, k;
  if (theta < S(1e-4)) {
    // Taylor: cos(t/2) ~ 1 - t^2/8, sin(t/2)/t ~ 1/2 - t^2/48.
    real = S(1) - theta2 / S(8);
    k = S(0.5) - theta2 / S(48);
  } else {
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
