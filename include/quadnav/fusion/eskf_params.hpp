/// @file
/// The settings of the visual-inertial filter `fusion::eskf` and their check. What each field
/// means and why its default is what it is: docs/fusion.md, "Parameters".
#pragma once

#include <cmath>

#include "quadnav/core/status.hpp"
#include "quadnav/fusion/rigid.hpp"
#include "quadnav/imu/imu_model.hpp"

namespace quadnav::fusion {

namespace detail {
template <class S>
inline bool finite_positive(S v) noexcept {
  return std::isfinite(v) && v > S(0);
}
template <class S>
inline bool finite_non_negative(S v) noexcept {
  return std::isfinite(v) && v >= S(0);
}
}  // namespace detail

/// Filter settings. The IMU densities default to the EuRoC datasheet (Kalibr) values; a real
/// platform needs them inflated (docs/fusion.md measured x12 white, x4 walk on EuRoC).
template <class S>
struct eskf_params {
  /// IMU continuous-time noise densities of the process noise (Kalibr units), as the platform
  /// sees them (inflated over the datasheet). White densities > 0, random walks >= 0.
  imu::noise_densities<S> imu{};
  S gravity = S(9.81);               ///< magnitude of gravity [m/s^2], > 0
  rigid<S> imu_T_cam{};              ///< camera to IMU (Kalibr T_imu_cam); unit quaternion
  S pose_position_sigma = S(0.005);  ///< visual position noise, 1 sigma per axis [m], > 0
  S pose_rotation_sigma = S(0.005);  ///< visual rotation noise, 1 sigma per axis [rad], > 0
  bool adaptive_noise = false;       ///< estimate R from the innovations instead
  S adaptive_forgetting = S(0.05);   ///< weight of a new innovation in that estimate, (0, 1]
  S adaptive_min_sigma = S(0.001);   ///< floor of the adaptive sigmas [m or rad], > 0
  S adaptive_max_sigma = S(0.10);    ///< ceiling [m or rad], >= adaptive_min_sigma
  S gate_probability = S(0.999);     ///< chi-square gate of every update, (0, 1]; 1 = no gate
  S vibration_accel_psd = S(0);      ///< extra white acceleration (gait) [m^2/s^3], >= 0
  S max_imu_gap = S(0.05);           ///< largest IMU period push_imu takes [s], > 0
  /// Consecutive agreeing gated-out poses before the filter recovers or re-anchors, >= 1.
  int reanchor_after = 3;
  /// A gated-out pose after this long without an accepted one (a dropout's return) recovers at
  /// once [s], >= 0; 0 = off.
  S recover_after_coast = S(0.5);
  /// A dropout's return is on probation until the next pose is accepted: a pose gated out
  /// meanwhile vetoes it (the history is replayed without it, and the gated-out pose meets the
  /// coasted estimate in its place). At most this many vetoes per return, >= 0; 0 = off.
  int return_vetoes = 2;
  S reanchor_position_tolerance = S(0.05);  ///< agreement of two poses' anchors [m], > 0
  S reanchor_rotation_tolerance = S(0.03);  ///< ... [rad], > 0
  /// A consistent disagreement above these re-anchors; below, it recovers [m], > 0.
  S reanchor_min_jump_position = S(0.25);
  S reanchor_min_jump_rotation = S(0.10);  ///< ... [rad], > 0
  /// Growth of the position limit after coasting c seconds, a c^2 / 2 [m/s^2], >= 0.
  S reanchor_coast_accel = S(0.25);
  /// Agreeing poses that vote for the first anchor before it is taken, >= 1; 1 = the first
  /// pose anchors.
  int anchor_votes = 3;
  /// The vote's longest duration [s], >= 0: the first pose this long after the vote's first
  /// one anchors though the vote did not agree; 0 = unbounded.
  S anchor_vote_timeout = S(1.0);
  /// Divergence reset: least position disagreement of the resetting pose [m], >= 0.
  S reset_min_error = S(1.0);
  S reset_after = S(1.0);       ///< ... least time since the last good pose [s], >= 0; 0 = off
  int reset_min_poses = 5;      ///< ... least poses since the last good pose, >= 3
  S reset_max_accel = S(20.0);  ///< ... smoothness of the gated-out poses [m/s^2], > 0
  /// Gated-out zero-velocity updates in a row before the next one widens P and is applied,
  /// >= 0; 0 = off.
  int zero_velocity_recover_after = 0;
  /// Share of a recovery's tilt disagreement added to the tilt covariance, [0, 1].
  S recover_tilt = S(0);

  /// Success when every field is finite and in its range; otherwise `invalid_argument` with a
  /// message naming the first bad field ("eskf_params::<field> must ...").
  status validate() const noexcept {
    using detail::finite_non_negative;
    using detail::finite_positive;
    const auto bad = [](const char* m) noexcept { return status(errc::invalid_argument, m); };
    if (!finite_positive(imu.accel_noise_density))
      return bad("eskf_params::imu.accel_noise_density must be finite and > 0");
    if (!finite_non_negative(imu.accel_random_walk))
      return bad("eskf_params::imu.accel_random_walk must be finite and >= 0");
    if (!finite_positive(imu.gyro_noise_density))
      return bad("eskf_params::imu.gyro_noise_density must be finite and > 0");
    if (!finite_non_negative(imu.gyro_random_walk))
      return bad("eskf_params::imu.gyro_random_walk must be finite and >= 0");
    if (!finite_positive(gravity)) return bad("eskf_params::gravity must be finite and > 0");
    if (!imu_T_cam.q.coeffs().allFinite() || !(std::abs(imu_T_cam.q.norm() - S(1)) <= S(1e-3)))
      return bad("eskf_params::imu_T_cam.q must be a finite unit quaternion (norm within 1e-3)");
    if (!imu_T_cam.p.allFinite()) return bad("eskf_params::imu_T_cam.p must be finite");
    if (!finite_positive(pose_position_sigma))
      return bad("eskf_params::pose_position_sigma must be finite and > 0");
    if (!finite_positive(pose_rotation_sigma))
      return bad("eskf_params::pose_rotation_sigma must be finite and > 0");
    if (!(std::isfinite(adaptive_forgetting) && adaptive_forgetting > S(0) &&
          adaptive_forgetting <= S(1)))
      return bad("eskf_params::adaptive_forgetting must be in (0, 1]");
    if (!finite_positive(adaptive_min_sigma))
      return bad("eskf_params::adaptive_min_sigma must be finite and > 0");
    if (!(std::isfinite(adaptive_max_sigma) && adaptive_max_sigma >= adaptive_min_sigma))
      return bad("eskf_params::adaptive_max_sigma must be finite and >= adaptive_min_sigma");
    if (!(std::isfinite(gate_probability) && gate_probability > S(0) && gate_probability <= S(1)))
      return bad("eskf_params::gate_probability must be in (0, 1]");
    if (!finite_non_negative(vibration_accel_psd))
      return bad("eskf_params::vibration_accel_psd must be finite and >= 0");
    if (!finite_positive(max_imu_gap))
      return bad("eskf_params::max_imu_gap must be finite and > 0");
    if (reanchor_after < 1) return bad("eskf_params::reanchor_after must be >= 1");
    if (!finite_non_negative(recover_after_coast))
      return bad("eskf_params::recover_after_coast must be finite and >= 0");
    if (return_vetoes < 0) return bad("eskf_params::return_vetoes must be >= 0");
    if (!finite_positive(reanchor_position_tolerance))
      return bad("eskf_params::reanchor_position_tolerance must be finite and > 0");
    if (!finite_positive(reanchor_rotation_tolerance))
      return bad("eskf_params::reanchor_rotation_tolerance must be finite and > 0");
    if (!finite_positive(reanchor_min_jump_position))
      return bad("eskf_params::reanchor_min_jump_position must be finite and > 0");
    if (!finite_positive(reanchor_min_jump_rotation))
      return bad("eskf_params::reanchor_min_jump_rotation must be finite and > 0");
    if (!finite_non_negative(reanchor_coast_accel))
      return bad("eskf_params::reanchor_coast_accel must be finite and >= 0");
    if (anchor_votes < 1) return bad("eskf_params::anchor_votes must be >= 1");
    if (!finite_non_negative(anchor_vote_timeout))
      return bad("eskf_params::anchor_vote_timeout must be finite and >= 0");
    if (!finite_non_negative(reset_min_error))
      return bad("eskf_params::reset_min_error must be finite and >= 0");
    if (!finite_non_negative(reset_after))
      return bad("eskf_params::reset_after must be finite and >= 0");
    if (reset_min_poses < 3) return bad("eskf_params::reset_min_poses must be >= 3");
    if (!finite_positive(reset_max_accel))
      return bad("eskf_params::reset_max_accel must be finite and > 0");
    if (zero_velocity_recover_after < 0)
      return bad("eskf_params::zero_velocity_recover_after must be >= 0");
    if (!(std::isfinite(recover_tilt) && recover_tilt >= S(0) && recover_tilt <= S(1)))
      return bad("eskf_params::recover_tilt must be in [0, 1]");
    return status::success();
  }
};

}  // namespace quadnav::fusion
