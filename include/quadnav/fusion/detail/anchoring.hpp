/// @file
/// The anchoring rules of `fusion::eskf` as functions of the parameters and the filter state:
/// the vote for the first anchor, taking an anchor, the bookkeeping of a gated-out pose (the
/// divergence reset, a re-anchor after a self-consistent jump, or a recovery), the recovery's
/// widening of P, the adaptive R and the bookkeeping of an accepted pose. docs/fusion.md says
/// why each rule is what it is. No allocation.
#pragma once

#include <Eigen/Core>
#include <Eigen/Geometry>
#include <algorithm>
#include <cstdint>

#include "quadnav/fusion/eskf_params.hpp"
#include "quadnav/fusion/eskf_state.hpp"
#include "quadnav/fusion/rigid.hpp"
#include "quadnav/fusion/so3.hpp"

namespace quadnav::fusion::detail {

/// Seconds from `from_ns` to `to_ns`.
template <class S>
inline S seconds_between(std::int64_t from_ns, std::int64_t to_ns) noexcept {
  return static_cast<S>(static_cast<double>(to_ns - from_ns) * 1e-9);
}

/// True when the camera pose `map_T_cam`, mapped into the world through an earlier pose's
/// implied `anchor`, lands on the estimated camera pose `world_T_cam_hat` within the re-anchor
/// tolerances: two poses agree on the anchor, judged at the camera (free of the map origin's
/// lever arm). Used by the first anchor's vote and by the re-anchor rule.
template <class S>
inline bool agrees_at_camera(const eskf_params<S>& p, const rigid<S>& anchor,
                             const rigid<S>& map_T_cam, const rigid<S>& world_T_cam_hat) noexcept {
  const rigid<S> via = anchor * map_T_cam;
  return (via.p - world_T_cam_hat.p).norm() < p.reanchor_position_tolerance &&
         so3_log<S>(via.q.conjugate() * world_T_cam_hat.q).norm() < p.reanchor_rotation_tolerance;
}

/// The vote for the first anchor (eskf_params::anchor_votes): true when the pose is spent on
/// it (counted, not applied); false when the pose anchors: the vote agreed, or it has lasted
/// `anchor_vote_timeout` since its first pose (counted in `vote_timeouts`), or it is over.
template <class S>
EIGEN_ALWAYS_INLINE bool vote_for_first_anchor(const eskf_params<S>& p, eskf_state<S>& s,
                                               const rigid<S>& map_T_cam,
                                               const rigid<S>& world_T_cam_hat,
                                               const rigid<S>& candidate) noexcept {
  if (s.anchored || p.anchor_votes <= 1) return false;
  const bool agrees =
      s.votes > 0 && agrees_at_camera(p, s.vote_candidate, map_T_cam, world_T_cam_hat);
  const int votes = agrees ? s.votes + 1 : 1;
  if (votes >= p.anchor_votes) return false;
  if (s.votes > 0 && p.anchor_vote_timeout > S(0) &&
      seconds_between<S>(s.vote_started_ns, s.t_ns) >= p.anchor_vote_timeout) {
    ++s.stats.vote_timeouts;  // poses that never agree (a start in motion, a wrong velocity)
    return false;
  }
  if (s.votes == 0) s.vote_started_ns = s.t_ns;
  s.votes = votes;
  s.vote_candidate = candidate;
  ++s.stats.poses_voting;
  return true;
}

/// The first anchor, or the re-anchor that `reset_map` asked for: takes `candidate` as
/// world_T_map and returns true (`outcome` anchored / reanchored); false when neither is due.
template <class S>
EIGEN_ALWAYS_INLINE bool take_anchor_if_due(eskf_state<S>& s, const rigid<S>& candidate,
                                            pose_outcome& outcome) noexcept {
  if (s.anchored && !s.reset_requested) return false;
  const bool re = s.anchored;
  s.world_T_map = candidate;
  s.anchored = true;
  s.reset_requested = false;
  s.rejections_in_row = 0;
  s.accepted_since_anchor = 0;
  s.votes = 0;
  s.poses_since_good = 0;
  s.last_good_ns = s.t_ns;
  if (re) s.have_confirmed_anchor = false;  // a new map: the old anchor is not its
  s.last_accepted_ns = s.t_ns;
  if (re) ++s.stats.reanchors;
  outcome = re ? pose_outcome::reanchored : pose_outcome::anchored;
  return true;
}

/// Records a gated-out pose for the divergence watch.
template <class S>
EIGEN_ALWAYS_INLINE void watch_rejection(eskf_state<S>& s,
                                         const Eigen::Matrix<S, 3, 1>& map_p) noexcept {
  ++s.poses_since_good;
  s.rejected_map_p[0] = s.rejected_map_p[1];
  s.rejected_ns[0] = s.rejected_ns[1];
  s.rejected_map_p[1] = map_p;
  s.rejected_ns[1] = s.t_ns;
}

/// True if the pose at `map_p` (now being gated out) ends a run-away stretch: see
/// eskf_params::reset_after.
template <class S>
EIGEN_ALWAYS_INLINE bool diverged(const eskf_params<S>& p, const eskf_state<S>& s,
                                  const Eigen::Matrix<S, 3, 1>& map_p) noexcept {
  using vec3 = Eigen::Matrix<S, 3, 1>;
  if (!(p.reset_after > S(0)) || s.poses_since_good + 1 < p.reset_min_poses) return false;
  if (static_cast<double>(s.t_ns - s.last_good_ns) * 1e-9 < static_cast<double>(p.reset_after))
    return false;
  const S dt1 = seconds_between<S>(s.rejected_ns[0], s.rejected_ns[1]);
  const S dt2 = seconds_between<S>(s.rejected_ns[1], s.t_ns);
  if (!(dt1 > S(0)) || !(dt2 > S(0)) || dt1 > S(0.5) || dt2 > S(0.5)) return false;
  const vec3 v1 = (s.rejected_map_p[1] - s.rejected_map_p[0]) / dt1;
  const vec3 v2 = (map_p - s.rejected_map_p[1]) / dt2;
  return (v2 - v1).norm() / (S(0.5) * (dt1 + dt2)) < p.reset_max_accel;
}

/// Re-initialises `s` from the pose (position, attitude) and the previous gated-out pose
/// (velocity), under the last confirmed anchor; keeps the biases and their covariance. `vp`,
/// `vr`: the pose's position and rotation variances.
template <class S>
inline void reset_from_pose(const eskf_params<S>& p, eskf_state<S>& s, const rigid<S>& map_T_cam,
                            S vp, S vr) noexcept {
  using vec3 = Eigen::Matrix<S, 3, 1>;
  // Re-anchoring on a run-away estimate moves the anchor with it: back to the last confirmed.
  s.world_T_map = s.confirmed_anchor;
  s.accepted_since_anchor = p.reanchor_after;
  const rigid<S> world_T_imu = s.world_T_map * map_T_cam * p.imu_T_cam.inverse();
  const S dt = seconds_between<S>(s.rejected_ns[1], s.t_ns);
  // The IMU's velocity from the camera positions (the lever arm's rotation rate is ignored:
  // the velocity's variance below is far larger).
  const vec3 v = s.world_T_map.q * ((map_T_cam.p - s.rejected_map_p[1]) / dt);
  s.x.p = world_T_imu.p;
  s.x.q = world_T_imu.q.normalized();
  s.x.v = v;
  const Eigen::Matrix<S, 6, 6> Pb = s.P.template block<6, 6>(9, 9);
  s.P.setZero();
  const S var_v = S(2) * vp / (dt * dt) + S(0.01);  // difference of two poses, plus 0.1 m/s
  for (int i = 0; i < 3; ++i) {
    s.P(i, i) = S(4) * vp;
    s.P(3 + i, 3 + i) = var_v;
    s.P(6 + i, 6 + i) = S(4) * vr;
  }
  s.P.template block<6, 6>(9, 9) = Pb;
  s.adaptive_var_p = p.pose_position_sigma * p.pose_position_sigma;
  s.adaptive_var_r = p.pose_rotation_sigma * p.pose_rotation_sigma;
  s.rejections_in_row = 0;
  s.poses_since_good = 0;
  s.last_good_ns = s.t_ns;
  s.last_accepted_ns = s.t_ns;
}

/// The recovery's covariance: `P` widened in position, velocity and attitude by the
/// disagreement `r` (velocity by it per 0.5 s: a coasted error builds up over the dropout).
/// The attitude is widened about the world vertical (yaw, which the IMU cannot see) by the
/// rotation disagreement's vertical part, and in tilt only by `recover_tilt` times its
/// horizontal part (gravity keeps the IMU's tilt honest). `R` = world_R_imu, `Ric` = imu_R_cam.
template <class S>
EIGEN_ALWAYS_INLINE void recovery_widening(const eskf_params<S>& p,
                                           const Eigen::Matrix<S, 15, 15>& P,
                                           const Eigen::Matrix<S, 3, 3>& R,
                                           const Eigen::Matrix<S, 3, 3>& Ric,
                                           const Eigen::Matrix<S, 6, 1>& r, S jump_p, S vp, S vr,
                                           Eigen::Matrix<S, 15, 15>& P_wide) noexcept {
  using vec3 = Eigen::Matrix<S, 3, 1>;
  using mat3 = Eigen::Matrix<S, 3, 3>;
  const S add_p = jump_p * jump_p / S(3) + vp;
  const vec3 u = R.transpose() * vec3::UnitZ();    // the world vertical in dtheta's (body) frame
  const vec3 r_body = Ric * r.template tail<3>();  // the rotation disagreement, body frame
  const S r_yaw = u.dot(r_body);
  const S r_tilt2 = (r_body - r_yaw * u).squaredNorm();
  const mat3 Pu = u * u.transpose();
  const mat3 widen =
      (r_yaw * r_yaw + vr) * Pu + p.recover_tilt * (r_tilt2 / S(2) + vr) * (mat3::Identity() - Pu);
  P_wide = P;
  for (int i = 0; i < 3; ++i) {
    P_wide(i, i) += add_p;
    P_wide(3 + i, 3 + i) += S(4) * add_p;
  }
  P_wide.template block<3, 3>(6, 6) += widen;
}

/// What a gated-out pose does.
enum class gate_action : std::uint8_t {
  rejected,    ///< only the bookkeeping moved
  reset,       ///< the divergence reset re-initialised the state (reset_from_pose)
  reanchored,  ///< a large self-consistent jump: new world_T_map, state kept
  recover      ///< P widened into `P_wide` (recovery_widening): apply the pose with it
};

/// The rules for a pose outside the gate. Consecutive rejections that agree with each other
/// are not noise: either the filter's own estimate is off (after coasting through a dropout,
/// or an overconfident P), or the VO's frame changed (map reset, a relocalisation into another
/// map). `r` is the pose's residual, `vp` / `vr` its variances, `coasted` the seconds since the
/// last accepted pose, `R` = world_R_imu, `Ric` = imu_R_cam. Moves the bookkeeping of `s` (and,
/// for `reset`, the state) and counts into `stats`; a `recover` leaves `s` as it was and writes
/// the widened covariance into `P_wide`.
template <class S>
EIGEN_ALWAYS_INLINE gate_action on_gated_out(
    const eskf_params<S>& p, eskf_state<S>& s, const rigid<S>& map_T_cam,
    const rigid<S>& world_T_cam_hat, const rigid<S>& candidate, const Eigen::Matrix<S, 6, 1>& r,
    S vp, S vr, S coasted, const Eigen::Matrix<S, 3, 3>& R, const Eigen::Matrix<S, 3, 3>& Ric,
    bool rotation_agrees, eskf_stats& stats, Eigen::Matrix<S, 15, 15>& P_wide) noexcept {
  // Agreement is judged at the camera: the pose mapped through the previous rejected pose's
  // anchor must land on the current estimate (free of the map origin's lever arm).
  const bool consistent =
      s.rejections_in_row > 0 && agrees_at_camera(p, s.last_candidate, map_T_cam, world_T_cam_hat);
  // Until `reanchor_after` poses have confirmed the anchor, the anchoring pose itself is the
  // suspect: rejections count whether or not they agree (an anchor tilted by an outlier makes
  // the estimate run away while coasting, so agreement through it is never reached), and
  // enough of them re-anchor.
  const bool confirmed = s.accepted_since_anchor >= p.reanchor_after;
  const int in_row = (consistent || !confirmed) ? s.rejections_in_row + 1 : 1;
  // A dropout's return (see eskf_params::recover_after_coast): while coasting, a pose whose
  // rotation passes its own 3-DoF gate against the gyro-held attitude (`rotation_agrees`) is
  // taken with the widened covariance. A coasted position can be decimetres off, a coasted
  // attitude is not, and an outlier's rotation usually gives it away.
  const bool returning =
      rotation_agrees && p.recover_after_coast > S(0) && coasted >= p.recover_after_coast;
  ++stats.poses_rejected;
  if (!returning && s.have_confirmed_anchor && r.template head<3>().norm() > p.reset_min_error &&
      diverged(p, s, map_T_cam.p)) {
    // (before the re-anchor rule: re-anchoring on a run-away estimate is what it breaks)
    reset_from_pose(p, s, map_T_cam, vp, vr);
    ++stats.divergence_resets;
    return gate_action::reset;
  }
  watch_rejection(s, map_T_cam.p);
  if (in_row < p.reanchor_after && !returning) {
    s.rejections_in_row = in_row;
    s.last_candidate = candidate;
    return gate_action::rejected;
  }
  const S jump_p = r.template head<3>().norm(), jump_r = r.template tail<3>().norm();
  const S limit_p =
      p.reanchor_min_jump_position + S(0.5) * p.reanchor_coast_accel * coasted * coasted;
  if (in_row >= p.reanchor_after &&
      (!confirmed || jump_p > limit_p || jump_r > p.reanchor_min_jump_rotation)) {
    // A large, self-consistent jump: a new map. Keep the state, take the new anchor.
    s.world_T_map = candidate;
    if (consistent) {
      // A real change of the VO's frame (the rejections agreed with each other): the old
      // confirmed anchor is not this map's, and the divergence watch starts again.
      s.have_confirmed_anchor = false;
      s.poses_since_good = 0;
      s.last_good_ns = s.t_ns;
    }
    s.rejections_in_row = 0;
    s.accepted_since_anchor = 0;
    s.last_candidate = candidate;
    ++stats.reanchors;
    return gate_action::reanchored;
  }
  // A smaller one: recover, with P widened by the disagreement.
  recovery_widening(p, s.P, R, Ric, r, jump_p, vp, vr, P_wide);
  ++stats.recoveries;
  return gate_action::recover;
}

/// The innovation-based estimate of R (Mehra 1972; Sage-Husa form: E[r r^T] = H P H^T + R)
/// from the residual `r` and `HPHt` = H P H^T, on `s`'s adaptive variances. Fed only where P
/// is the filter's own settled prediction (`adapts_here`).
template <class S>
EIGEN_ALWAYS_INLINE void adapt_noise(const eskf_params<S>& p, eskf_state<S>& s,
                                     const Eigen::Matrix<S, 6, 1>& r,
                                     const Eigen::Matrix<S, 6, 6>& HPHt) noexcept {
  const S a = p.adaptive_forgetting;
  const S ep =
      (r.template head<3>().squaredNorm() - HPHt.template topLeftCorner<3, 3>().trace()) / S(3);
  const S er =
      (r.template tail<3>().squaredNorm() - HPHt.template bottomRightCorner<3, 3>().trace()) / S(3);
  const S lo = p.adaptive_min_sigma * p.adaptive_min_sigma;
  const S hi = p.adaptive_max_sigma * p.adaptive_max_sigma;
  s.adaptive_var_p = std::min(hi, std::max(lo, (S(1) - a) * s.adaptive_var_p + a * ep));
  s.adaptive_var_r = std::min(hi, std::max(lo, (S(1) - a) * s.adaptive_var_r + a * er));
}

/// True where the adaptive estimate may take an update: not on a recovery (P widened by the
/// disagreement), not under an anchor that accepted poses have yet to confirm (the first
/// updates after anchoring, a re-anchor, a reset) and not on the first pose after coasting for
/// `recover_after_coast` (P grown by the dark stretch). There H P H^T dwarfs r r^T and one
/// update would drive R to its floor.
template <class S>
EIGEN_ALWAYS_INLINE bool adapts_here(const eskf_params<S>& p, const eskf_state<S>& s,
                                     bool recovered, S coasted) noexcept {
  return p.adaptive_noise && !recovered && s.accepted_since_anchor >= p.reanchor_after &&
         !(p.recover_after_coast > S(0) && coasted >= p.recover_after_coast);
}

/// The bookkeeping of an accepted pose (after its correction): a good pose (confirmed anchor,
/// no recovery) confirms the anchor and restarts the divergence watch.
template <class S>
EIGEN_ALWAYS_INLINE void book_acceptance(const eskf_params<S>& p, eskf_state<S>& s,
                                         const rigid<S>& candidate, bool recovered) noexcept {
  if (recovered) s.last_candidate = candidate;
  s.rejections_in_row = 0;
  if (s.accepted_since_anchor >= p.reanchor_after && !recovered) {
    s.have_confirmed_anchor = true;
    s.confirmed_anchor = s.world_T_map;
    s.poses_since_good = 0;
    s.last_good_ns = s.t_ns;
  } else {
    ++s.poses_since_good;
  }
  if (s.accepted_since_anchor < p.reanchor_after) ++s.accepted_since_anchor;
  s.last_accepted_ns = s.t_ns;
}

}  // namespace quadnav::fusion::detail
