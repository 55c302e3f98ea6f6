/// @file
/// The measurement updates of `fusion::eskf` on a filter state already at the measurement's
/// time: the 3-DoF zero-velocity / zero-rate update, and the steps of the visual (pose) update
/// that `eskf::update_pose` strings together with the anchoring rules (the residual and its
/// noise, the factorised innovation covariance, the correction). The pose steps are always
/// inlined, so the update compiles to the code of one function: GCC contracts multiply-adds
/// across what it inlines, and only the same code gives the same bits. No allocation.
#pragma once

#include <Eigen/Cholesky>
#include <Eigen/Core>
#include <Eigen/Geometry>
#include <type_traits>

#include "quadnav/core/status.hpp"
#include "quadnav/filter/detail/joseph.hpp"
#include "quadnav/fusion/detail/eskf_kernels.hpp"
#include "quadnav/fusion/eskf_params.hpp"
#include "quadnav/fusion/eskf_state.hpp"
#include "quadnav/fusion/rigid.hpp"
#include "quadnav/fusion/so3.hpp"

namespace quadnav::fusion::detail {

/// The 3-DoF update y = 0 on the velocity (`velocity`) or y = w_m - b_g = 0 on the gyro
/// bias, H = [0 .. I3 .. 0] selecting the error block k (3 or 12); gated at `gate3` (the
/// chi-square(3) quantile). On `s` (already at the event's time); transactional like the
/// pose update.
template <class S, class Policy>
inline status zero_update(const eskf_params<S>& p, S gate3, eskf_state<S>& s, bool velocity,
                          S sigma, pose_outcome& outcome) noexcept {
  constexpr int N = 15;
  using vec3 = Eigen::Matrix<S, 3, 1>;
  using mat3 = Eigen::Matrix<S, 3, 3>;
  const int k = velocity ? 3 : 12;
  const vec3 r = velocity ? vec3(-s.x.v) : vec3(s.held_gyro - s.x.bg);
  const S var = sigma * sigma;
  Eigen::Matrix<S, N, 3> PHt;
  mat3 Sm;
  Eigen::Matrix<S, 3, N> H;
  if constexpr (std::is_same_v<Policy, dense_covariance>) {
    H.setZero();
    H.template middleCols<3>(k).setIdentity();
  }
  Eigen::LDLT<mat3> ldlt;
  // P H^T and the innovation covariance H P H^T + var I (symmetrised) from the current s.P,
  // and its factorisation; false when it is not positive definite.
  auto factor_innovation = [&]() -> bool {
    if constexpr (std::is_same_v<Policy, dense_covariance>) {
      PHt.noalias() = s.P * H.transpose();
      Sm.noalias() = H * PHt;
    } else {
      PHt = s.P.template middleCols<3>(k);
      Sm = s.P.template block<3, 3>(k, k);
    }
    Sm.diagonal().array() += var;
    Sm = S(0.5) * (Sm + Sm.transpose()).eval();
    ldlt.compute(Sm);
    return filter::detail::ldlt_positive_definite<S, 3>(ldlt);
  };
  if (!factor_innovation())
    return status(errc::not_positive_definite, "eskf: zero-update innovation covariance not PD");
  const S nis = r.dot(ldlt.solve(r));
  s.last_nis = nis;
  bool recovered = false;
  if (!(nis <= gate3)) {
    const int after = p.zero_velocity_recover_after;
    if (!velocity || after == 0 || s.zero_velocity_rejections_in_row < after) {
      ++(velocity ? s.stats.zero_velocity_rejected : s.stats.zero_rate_rejected);
      if (velocity) ++s.zero_velocity_rejections_in_row;
      outcome = pose_outcome::rejected;
      return status(errc::rejected_by_gate, "eskf: zero-motion update outside the gate");
    }
    // Recovery (the robot is known to stand): the velocity error is the filter's own. Widen
    // the velocity variances by the innovation, so the update pulls the estimate to rest.
    for (int i = 0; i < 3; ++i) s.P(3 + i, 3 + i) += r(i) * r(i);
    if (!factor_innovation())
      return status(errc::not_positive_definite, "eskf: zero-update innovation covariance not PD");
    recovered = true;
  }
  const Eigen::Matrix<S, N, 3> K = filter::detail::gain_small<S, N, 3>(PHt, ldlt);
  const Eigen::Matrix<S, N, 1> dx = K * r;
  if (!finite<S>(dx)) return status(errc::not_finite, "eskf: zero-update correction not finite");
  if constexpr (std::is_same_v<Policy, dense_covariance>) {
    Eigen::Matrix<S, N, N> Pn;
    filter::detail::joseph_dense<S, N, 3>(s.P, K, H, var * K, Pn);
    s.P = Pn;
  } else {
    // Joseph form, expanded, written in place as the pose update does.
    filter::detail::joseph_expanded<S, N, 3>(s.P, PHt, K, Sm, s.P);
  }
  // A non-finite P+ leaves `s` unusable, which the callers discard (see `eskf::advance`).
  if (!finite<S>(s.P)) return status(errc::not_finite, "eskf: zero-update correction not finite");
  inject<S>(s.x, dx);
  ++(velocity ? s.stats.zero_velocity_accepted : s.stats.zero_rate_accepted);
  if (recovered) ++s.stats.zero_velocity_recovered;
  if (velocity) s.zero_velocity_rejections_in_row = 0;
  outcome = pose_outcome::accepted;  // as a pose's recovery: counted, and applied
  return status::success();
}

// The steps of the visual update. They work on the update's own variables, declared in
// `eskf::update_pose` in the order the arithmetic needs them (grouping them into structs moves
// them on the stack, and Eigen's choice between its scalar and vector paths for an object of
// unaligned size depends on the object's address: the results would change in the last bits).

/// The residual of the camera pose `map_T_cam` mapped through the anchor into the world,
/// `world_T_cam`, against the estimated camera pose `world_T_cam_hat`:
/// r = [p_meas - p_cam_hat, Log(R_cam_hat^T R_meas)].
template <class S>
EIGEN_ALWAYS_INLINE void pose_residual(const rigid<S>& world_T_cam, const rigid<S>& world_T_cam_hat,
                                       Eigen::Matrix<S, 6, 1>& r) noexcept {
  r.template head<3>() = world_T_cam.p - world_T_cam_hat.p;
  r.template tail<3>() = so3_log<S>(world_T_cam_hat.q.conjugate() * world_T_cam.q);
}

/// The pose's measurement covariance `Rm` (world frame, zero on entry) and its mean position
/// and rotation variances: the pose's own covariance `map_cov` (map frame; position rows
/// rotated into the world by the anchor), or the configured / adaptive sigmas.
template <class S>
EIGEN_ALWAYS_INLINE void pose_noise(const eskf_params<S>& p, const eskf_state<S>& s,
                                    const Eigen::Matrix<S, 6, 6>* map_cov,
                                    Eigen::Matrix<S, 6, 6>& Rm, S& vp, S& vr) noexcept {
  using mat6 = Eigen::Matrix<S, 6, 6>;
  if (map_cov != nullptr) {
    // The pose's own covariance: position rows from the map into the world frame.
    mat6 B = mat6::Identity();
    B.template topLeftCorner<3, 3>() = s.world_T_map.q.toRotationMatrix();
    Rm.noalias() = B * (*map_cov) * B.transpose();
    Rm = S(0.5) * (Rm + Rm.transpose()).eval();
    vp = Rm.template topLeftCorner<3, 3>().trace() / S(3);
    vr = Rm.template bottomRightCorner<3, 3>().trace() / S(3);
  } else {
    vp = p.adaptive_noise ? s.adaptive_var_p : p.pose_position_sigma * p.pose_position_sigma;
    vr = p.adaptive_noise ? s.adaptive_var_r : p.pose_rotation_sigma * p.pose_rotation_sigma;
    Rm.diagonal() << vp, vp, vp, vr, vr, vr;
  }
}

/// P H^T, the innovation covariance S = H P H^T + Rm (symmetrised) from the prior `P`, and
/// S's factorisation; false when S is not positive definite. H's blocks: `Hpt` = d p_cam /
/// d dtheta, `Htt` = d theta_cam / d dtheta (`H` itself only for the dense policy).
template <class S, class Policy>
EIGEN_ALWAYS_INLINE bool factor_pose_innovation(
    const Eigen::Matrix<S, 15, 15>& P, const Eigen::Matrix<S, 3, 3>& Hpt,
    const Eigen::Matrix<S, 3, 3>& Htt, const Eigen::Matrix<S, 6, 6>& Rm,
    Eigen::Matrix<S, 15, 6>& PHt, Eigen::Matrix<S, 6, 15>& H, Eigen::Matrix<S, 6, 6>& Sm,
    Eigen::LDLT<Eigen::Matrix<S, 6, 6>>& ldlt) noexcept {
  compute_PHt<S>(P, Hpt, Htt, PHt, H, Policy{});
  compute_S<S>(PHt, Hpt, Htt, H, Sm, Policy{});
  Sm += Rm;
  Sm = S(0.5) * (Sm + Sm.transpose()).eval();
  ldlt.compute(Sm);
  return filter::detail::ldlt_positive_definite<S, 6>(ldlt);
}

/// The correction of `s` from the prior `P` (s.P, or a recovery's widened copy): the gain, the
/// error state dx (injected by the caller) and the Joseph form into s.P. False when dx or P+ is
/// not finite (`s` is then unusable, which the callers discard).
template <class S, class Policy>
EIGEN_ALWAYS_INLINE bool correct_pose(
    eskf_state<S>& s, const Eigen::Matrix<S, 15, 15>& P, const Eigen::Matrix<S, 15, 6>& PHt,
    const Eigen::Matrix<S, 6, 15>& H, const Eigen::Matrix<S, 6, 6>& Sm,
    const Eigen::LDLT<Eigen::Matrix<S, 6, 6>>& ldlt, const Eigen::Matrix<S, 6, 1>& r,
    const Eigen::Matrix<S, 6, 6>& Rm, Eigen::Matrix<S, 15, 1>& dx) noexcept {
  constexpr int N = 15;
  const Eigen::Matrix<S, N, 6> K = filter::detail::gain_small<S, N, 6>(PHt, ldlt);
  dx = K * r;
  if (!finite<S>(dx)) return false;
  if constexpr (std::is_same_v<Policy, dense_covariance>) {
    // The textbook dense Joseph form (the baseline).
    Eigen::Matrix<S, N, N> Pn;
    filter::detail::joseph_dense<S, N, 6>(P, K, H, Eigen::Matrix<S, N, 6>(K * Rm), Pn);
    s.P = Pn;
  } else {
    // The same Joseph form expanded at O(n^2 m) (see filter::detail::joseph_expanded),
    // written in place (it may alias its input; no 15x15 temporary and copy).
    filter::detail::joseph_expanded<S, N, 6>(P, PHt, K, Sm, s.P);
  }
  return finite<S>(s.P);
}

}  // namespace quadnav::fusion::detail
