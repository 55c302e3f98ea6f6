/// @file
/// The state of the visual-inertial filter `fusion::eskf`: the nominal navigation state, the
/// counters, the outcome of a pose and the complete mutable filter state that the event history
/// keeps after every event (and a replay restores).
#pragma once

#include <Eigen/Core>
#include <Eigen/Geometry>
#include <cstdint>

#include "quadnav/fusion/rigid.hpp"

namespace quadnav::fusion {

/// The nominal state.
template <class S>
struct nominal_state {
  using vec3 = Eigen::Matrix<S, 3, 1>;
  vec3 p = vec3::Zero();                                      ///< world_p_imu [m]
  vec3 v = vec3::Zero();                                      ///< world_v_imu [m/s]
  Eigen::Quaternion<S> q = Eigen::Quaternion<S>::Identity();  ///< world_q_imu
  vec3 ba = vec3::Zero();                                     ///< accelerometer bias [m/s^2]
  vec3 bg = vec3::Zero();                                     ///< gyro bias [rad/s]
};

/// Counters kept by the filter (part of its state, so a replay recounts consistently).
struct eskf_stats {
  std::uint32_t imu_samples = 0;
  std::uint32_t poses_accepted = 0;
  std::uint32_t poses_rejected = 0;  ///< gated out (includes those that triggered a re-anchor)
  std::uint32_t reanchors = 0;       ///< anchor re-set after a jump or a map reset
  std::uint32_t poses_voting = 0;    ///< not applied: spent agreeing on the first anchor
  std::uint32_t divergence_resets =
      0;                         ///< re-initialised from the poses (eskf_params::reset_after)
  std::uint32_t recoveries = 0;  ///< covariance widened after consistent small rejections
  std::uint32_t zero_velocity_accepted = 0;  ///< `push_zero_velocity` updates applied
  std::uint32_t zero_velocity_rejected = 0;  ///< ... gated out (the robot was moving)
  std::uint32_t zero_velocity_recovered =
      0;  ///< ... applied after widening P (zero_velocity_recover_after)
  std::uint32_t zero_rate_accepted = 0;  ///< `push_zero_rate` updates applied
  std::uint32_t zero_rate_rejected = 0;  ///< ... gated out (the robot was turning)
  std::uint32_t vote_timeouts =
      0;  ///< first anchors taken when the vote ran out of time (anchor_vote_timeout)
  std::uint32_t return_vetoes = 0;  ///< dropout returns taken back (eskf_params::return_vetoes)
};

/// What happened to one pose.
/// `voting`: before the first anchor, a pose that counted towards it (eskf_params::anchor_votes)
/// and was not applied.
/// `reset`: the pose re-initialised a run-away estimate (eskf_params::reset_after).
enum class pose_outcome : std::uint8_t { accepted, anchored, rejected, reanchored, voting, reset };

/// Everything of an `eskf_state` but the covariance: one assignment copies it (the propagation
/// writes P from the previous P and copies the rest).
template <class S>
struct eskf_book {
  using vec3 = Eigen::Matrix<S, 3, 1>;
  std::int64_t t_ns = 0;
  nominal_state<S> x{};
  vec3 held_gyro = vec3::Zero();  ///< the IMU input held over the current interval
  vec3 held_accel = vec3::Zero();
  rigid<S> world_T_map{};
  bool anchored = false;
  bool reset_requested = false;
  std::int64_t last_accepted_ns = 0;  ///< time of the last accepted (or anchoring) pose
  S adaptive_var_p = S(0), adaptive_var_r = S(0);
  int rejections_in_row = 0;
  int accepted_since_anchor = 0;     ///< poses accepted under the current anchor (capped)
  rigid<S> last_candidate{};         ///< the anchor the last rejected pose implied
  rigid<S> vote_candidate{};         ///< the anchor the last voting pose implied
  int votes = 0;                     ///< agreeing poses so far in the vote for the first anchor
  std::int64_t vote_started_ns = 0;  ///< time of the vote's first pose (when votes > 0)
  // The divergence watch (eskf_params::reset_after): poses since the last GOOD one (accepted
  // without a recovery under a confirmed anchor) and its time, the map positions and times of
  // the last two gated-out poses, and the last confirmed anchor.
  int poses_since_good = 0;
  std::int64_t last_good_ns = 0;
  bool have_confirmed_anchor = false;
  rigid<S> confirmed_anchor{};  ///< the last anchor that reanchor_after accepted poses confirmed
  vec3 rejected_map_p[2] = {vec3::Zero(), vec3::Zero()};
  std::int64_t rejected_ns[2] = {0, 0};
  int zero_velocity_rejections_in_row = 0;  ///< see eskf_params::zero_velocity_recover_after
  // The check of a dropout's return (eskf_params::return_vetoes): the poses still to be
  // accepted before the return is confirmed (0: none pending), the vetoes spent on this
  // return, and a veto the filter has still to carry out (the vetoed pose's time; -1: none).
  int return_probation = 0;
  int return_vetoes = 0;
  std::int64_t veto_ns = -1;
  /// The NIS of the newest update attempt (pose or zero-motion) up to this state: after a late
  /// pose's replay, that of the newest update in the history.
  S last_nis = S(0);
  /// The position residual's norm [m] of the newest pose that reached the innovation (the
  /// veto of a dropout's return compares two poses' jumps from the coasted estimate).
  S last_jump = S(0);
  eskf_stats stats{};
};

/// The complete mutable state of an `eskf` (what a replay restores): the bookkeeping `book`
/// (its fields are this struct's: `state.x`, `state.stats`, ...) and the error-state
/// covariance P.
template <class S>
struct eskf_state : eskf_book<S> {
  using book = eskf_book<S>;
  Eigen::Matrix<S, 15, 15> P = Eigen::Matrix<S, 15, 15>::Identity();
};

}  // namespace quadnav::fusion
