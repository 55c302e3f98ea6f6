/// @file
/// Static initialisation of the visual-inertial filter: tilt and gyro bias from a still IMU
/// interval (`initialize_static`). No allocation.
#pragma once

#include <Eigen/Core>
#include <Eigen/Geometry>
#include <cmath>

#include "quadnav/core/span.hpp"
#include "quadnav/core/status.hpp"
#include "quadnav/imu/imu_model.hpp"

namespace quadnav::fusion {

/// The result of a static initialisation.
template <class S>
struct static_init {
  Eigen::Quaternion<S> q = Eigen::Quaternion<S>::Identity();  ///< world_q_imu, yaw 0
  Eigen::Matrix<S, 3, 1> gyro_bias = Eigen::Matrix<S, 3, 1>::Zero();
  S accel_norm_std = S(0);  ///< spread of |a| over the interval [m/s^2]
  S gyro_std = S(0);        ///< spread of the gyro over the interval [rad/s]
};

/// Static initialisation from a still interval: the mean accelerometer gives the gravity
/// direction (roll and pitch; yaw is set to 0), the mean gyro the gyro bias. Fails with
/// `empty_input` (fewer than 20 samples) or `not_converged` (not still: the spread of |a|
/// exceeds `max_accel_std` or of the gyro `max_gyro_std`). No allocation.
template <class S>
inline expected<static_init<S>> initialize_static(span<const imu::imu_sample<S>> samples,
                                                  S max_accel_std = S(0.3),
                                                  S max_gyro_std = S(0.05)) noexcept {
  using vec3 = Eigen::Matrix<S, 3, 1>;
  if (samples.size() < 20) return status(errc::empty_input, "initialize_static: too few samples");
  vec3 ma = vec3::Zero(), mg = vec3::Zero();
  double mn = 0;
  for (const auto& s : samples) {
    if (!s.finite()) return status(errc::not_finite, "initialize_static: a sample is not finite");
    ma += s.accel;
    mg += s.gyro;
    mn += static_cast<double>(s.accel.norm());
  }
  const S n = static_cast<S>(samples.size());
  ma /= n;
  mg /= n;
  mn /= static_cast<double>(samples.size());
  double va = 0, vg = 0;
  for (const auto& s : samples) {
    const double d = static_cast<double>(s.accel.norm()) - mn;
    va += d * d;
    vg += static_cast<double>((s.gyro - mg).squaredNorm());
  }
  static_init<S> out;
  out.accel_norm_std = static_cast<S>(std::sqrt(va / static_cast<double>(samples.size())));
  out.gyro_std = static_cast<S>(std::sqrt(vg / (3.0 * static_cast<double>(samples.size()))));
  if (out.accel_norm_std > max_accel_std || out.gyro_std > max_gyro_std)
    return status(errc::not_converged, "initialize_static: the interval is not still");
  // world_R_imu maps the measured "up" (mean specific force) to world +z.
  out.q = Eigen::Quaternion<S>::FromTwoVectors(ma.normalized(), vec3::UnitZ());
  // Remove yaw: keep only the tilt (rotate about world z so that the imu x axis has no y part).
  const vec3 x_w = out.q * vec3::UnitX();
  const S yaw = std::atan2(x_w.y(), x_w.x());
  out.q = (Eigen::Quaternion<S>(Eigen::AngleAxis<S>(-yaw, vec3::UnitZ())) * out.q).normalized();
  out.gyro_bias = mg;
  return out;
}

}  // namespace quadnav::fusion
