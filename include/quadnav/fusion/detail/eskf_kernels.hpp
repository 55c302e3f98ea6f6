/// @file
/// The numeric kernels of `fusion::eskf`: the propagation step's terms, the error-state
/// transition F and process noise Q, the covariance propagation F P F^T + Q by policy
/// (block-structured or dense), P H^T and S of the visual update, the injection of a correction
/// into the nominal state and a branch-free finiteness test. No allocation.
#pragma once

#include <Eigen/Core>
#include <Eigen/Geometry>

#include "quadnav/fusion/eskf_params.hpp"
#include "quadnav/fusion/eskf_state.hpp"
#include "quadnav/fusion/so3.hpp"

namespace quadnav::fusion {

/// Covariance computation policies of `eskf`.
struct structured_covariance {};  ///< block-sparse F and H (default)
struct dense_covariance {};       ///< dense 15x15 F and 6x15 H (baseline, reference)

namespace detail {

/// True when every coefficient is finite: x * 0 is 0 for a finite x and NaN otherwise, so the
/// sum is 0 exactly when all are finite. A reduction without branches (Eigen's allFinite
/// compiles to a compare-and-branch loop).
template <class S, class Derived>
inline bool finite(const Eigen::MatrixBase<Derived>& m) noexcept {
  return (m.array() * S(0)).sum() == S(0);
}

/// The same for a fixed-size plain double matrix, over its storage in eight independent lanes
/// (one 512-bit or two 256-bit vectors). Eigen's sum of the 225 coefficients of a 15x15 double
/// covariance was 16 % of a double push_imu (perf, 2026-12-25); in float, Eigen's reduction
/// measured the faster of the two and is kept (bench/RESULTS.md, "Fusion").
template <class S, int R, int C, int O, int MR, int MC>
inline bool finite(const Eigen::Matrix<S, R, C, O, MR, MC>& m) noexcept {
  if constexpr (R > 0 && C > 0 && sizeof(S) == 8) {
    constexpr int n = R * C;
    const S* d = m.data();
    S acc[8] = {S(0), S(0), S(0), S(0), S(0), S(0), S(0), S(0)};
    int i = 0;
    for (; i + 8 <= n; i += 8)
      for (int j = 0; j < 8; ++j) acc[j] += d[i + j] * S(0);
    for (; i < n; ++i) acc[0] += d[i] * S(0);
    return ((acc[0] + acc[1]) + (acc[2] + acc[3])) + ((acc[4] + acc[5]) + (acc[6] + acc[7])) ==
           S(0);
  } else {
    return (m.array() * S(0)).sum() == S(0);
  }
}

/// Folds an error-state correction dx = [dp, dv, dtheta, dba, dbg] into the nominal state:
/// additive but for the attitude, R <- R Exp(dtheta) (the local error of eskf.hpp's comment).
/// Always inlined (the machine code of the in-place version; see joseph_expanded).
template <class S>
EIGEN_ALWAYS_INLINE void inject(nominal_state<S>& x, const Eigen::Matrix<S, 15, 1>& dx) noexcept {
  using vec3 = Eigen::Matrix<S, 3, 1>;
  x.p += dx.template segment<3>(0);
  x.v += dx.template segment<3>(3);
  x.q = (x.q * so3_exp<S>(vec3(dx.template segment<3>(6)))).normalized();
  x.ba += dx.template segment<3>(9);
  x.bg += dx.template segment<3>(12);
}

/// Adds the process noise of one step over `dt` to P's diagonal.
template <class S>
inline void add_noise(const eskf_params<S>& p, Eigen::Matrix<S, 15, 15>& P, S dt) noexcept {
  const S qv = p.imu.velocity_variance(dt) + p.vibration_accel_psd * dt;
  const S qt = p.imu.angle_variance(dt);
  const S qa = p.imu.accel_bias_variance(dt);
  const S qg = p.imu.gyro_bias_variance(dt);
  for (int i = 0; i < 3; ++i) {
    P(3 + i, 3 + i) += qv;
    P(6 + i, 6 + i) += qt;
    P(9 + i, 9 + i) += qa;
    P(12 + i, 12 + i) += qg;
  }
}

/// What one propagation step needs, computed once per step: the bias-corrected inputs, the
/// midpoint attitude R_mid = R Exp(w dt / 2), the Jacobian blocks W = d(R_mid a)/d(-dtheta)
/// = R_mid [a]x Exp(w dt / 2)^T and C = Exp(w dt)^T, and the end rotation Exp(w dt).
template <class S>
struct step_terms {
  Eigen::Matrix<S, 3, 1> a, w;
  Eigen::Matrix<S, 3, 3> Rmid, W, C;
  Eigen::Quaternion<S> dq;
};

template <class S>
EIGEN_ALWAYS_INLINE step_terms<S> terms_of(const eskf_state<S>& s, S dt) noexcept {
  using vec3 = Eigen::Matrix<S, 3, 1>;
  step_terms<S> t;
  t.a = s.held_accel - s.x.ba;
  t.w = s.held_gyro - s.x.bg;
  const Eigen::Quaternion<S> half = so3_exp<S>(vec3(S(0.5) * dt * t.w));
  t.dq = half * half;  // Exp(w dt) = Exp(w dt / 2)^2: one sin/cos per step instead of two
  t.Rmid = (s.x.q * half).toRotationMatrix();
  t.W.noalias() = t.Rmid * hat<S>(t.a) * half.toRotationMatrix().transpose();
  t.C = t.dq.toRotationMatrix().transpose();
  return t;
}

/// The error-state transition F of one step.
template <class S>
inline void fill_transition(const step_terms<S>& t, S dt, Eigen::Matrix<S, 15, 15>& F) noexcept {
  using mat3 = Eigen::Matrix<S, 3, 3>;
  F.setIdentity();
  F.template block<3, 3>(0, 3) = mat3::Identity() * dt;
  F.template block<3, 3>(0, 6) = -S(0.5) * dt * dt * t.W;
  F.template block<3, 3>(0, 9) = -S(0.5) * dt * dt * t.Rmid;
  F.template block<3, 3>(3, 6) = -dt * t.W;
  F.template block<3, 3>(3, 9) = -dt * t.Rmid;
  F.template block<3, 3>(6, 6) = t.C;
  F.template block<3, 3>(6, 12) = -mat3::Identity() * dt;
}

// Block-wise F P F^T + Q: F differs from I only in the blocks (p,v), (p,th), (p,ba), (v,th),
// (v,ba), (th,th), (th,bg) (see `fill_transition`), and its bias rows are the identity. With
// P = [[A, B], [B^T, D]] (navigation 9, biases 6) and F = [[Fn, Fb], [0, I]]:
// M = [Fn Fb] P (9 x 15), P+ = [[M [Fn Fb]^T, M_b], [M_b^T, D]] + Q with M_b = M's bias
// columns, so the bias block is untouched and only the top 9 rows are computed.
template <class S>
inline void propagate_cov(const eskf_params<S>& prm, const step_terms<S>& t, S dt,
                          const Eigen::Matrix<S, 15, 15>& P, Eigen::Matrix<S, 15, 15>& Po,
                          structured_covariance) noexcept {
  using mat3 = Eigen::Matrix<S, 3, 3>;
  constexpr int N = 15;
  const mat3& W = t.W;
  const mat3& R = t.Rmid;
  const mat3& C = t.C;
  const S h = S(0.5) * dt * dt;
  Eigen::Matrix<S, 9, N> M;
  // Rows: M = (F P) rows 0..8.
  Eigen::Matrix<S, 3, N> T;
  T.noalias() = W * P.template middleRows<3>(6);
  T.noalias() += R * P.template middleRows<3>(9);
  M.template middleRows<3>(0) =
      P.template middleRows<3>(0) + dt * P.template middleRows<3>(3) - h * T;
  M.template middleRows<3>(3) = P.template middleRows<3>(3) - dt * T;
  M.template middleRows<3>(6).noalias() = C * P.template middleRows<3>(6);
  M.template middleRows<3>(6) -= dt * P.template middleRows<3>(12);
  // Columns of M F^T, only the block upper triangle of the 9x9 navigation part:
  // (p, p), (p..v, v), (p..th, th); the lower blocks are their transposes (P+ is symmetric),
  // the diagonal blocks are symmetrised. Columns 9..14 of M F^T are M's own.
  Eigen::Matrix<S, 6, 3> U;
  U.noalias() = M.template block<6, 3>(0, 6) * W.transpose();
  U.noalias() += M.template block<6, 3>(0, 9) * R.transpose();
  Po.template block<3, 3>(0, 0) = M.template block<3, 3>(0, 0) + dt * M.template block<3, 3>(0, 3) -
                                  h * U.template topRows<3>();
  Po.template block<6, 3>(0, 3) = M.template block<6, 3>(0, 3) - dt * U;
  Po.template block<9, 3>(0, 6).noalias() = M.template middleCols<3>(6) * C.transpose();
  Po.template block<9, 3>(0, 6) -= dt * M.template middleCols<3>(12);
  Po.template block<3, 3>(3, 0) = Po.template block<3, 3>(0, 3).transpose();
  Po.template block<3, 6>(6, 0) = Po.template block<6, 3>(0, 6).transpose();
  for (int b = 0; b < 9; b += 3) {
    const mat3 D = Po.template block<3, 3>(b, b);
    Po.template block<3, 3>(b, b) = S(0.5) * (D + D.transpose());
  }
  Po.template block<9, 6>(0, 9) = M.template middleCols<6>(9);
  Po.template block<6, 9>(9, 0) = Po.template block<9, 6>(0, 9).transpose();
  Po.template block<6, 6>(9, 9) = P.template block<6, 6>(9, 9);
  add_noise(prm, Po, dt);
}

/// The dense F P F^T + Q (the baseline and the reference).
template <class S>
inline void propagate_cov(const eskf_params<S>& prm, const step_terms<S>& t, S dt,
                          const Eigen::Matrix<S, 15, 15>& P, Eigen::Matrix<S, 15, 15>& Po,
                          dense_covariance) noexcept {
  Eigen::Matrix<S, 15, 15> F;
  fill_transition(t, dt, F);
  Eigen::Matrix<S, 15, 15> Pn;
  Pn.noalias() = F * P * F.transpose();
  add_noise(prm, Pn, dt);
  Po = S(0.5) * (Pn + Pn.transpose());
}

// P H^T and H P H^T of the visual update, H = [[I, 0, Hpt, 0, 0], [0, 0, Htt, 0, 0]]. The
// structured P H^T is kept out of line (one copy shared by the first pass and a recovery's).
template <class S>
#if defined(__GNUC__)
__attribute__((noinline))
#endif
void compute_PHt(const Eigen::Matrix<S, 15, 15>& P, const Eigen::Matrix<S, 3, 3>& Hpt,
                 const Eigen::Matrix<S, 3, 3>& Htt, Eigen::Matrix<S, 15, 6>& PHt,
                 Eigen::Matrix<S, 6, 15>&, structured_covariance) noexcept {
  PHt.template leftCols<3>() = P.template middleCols<3>(0);
  PHt.template leftCols<3>().noalias() += P.template middleCols<3>(6).lazyProduct(Hpt.transpose());
  PHt.template rightCols<3>().noalias() = P.template middleCols<3>(6).lazyProduct(Htt.transpose());
}
template <class S>
EIGEN_ALWAYS_INLINE void compute_S(const Eigen::Matrix<S, 15, 6>& PHt,
                                   const Eigen::Matrix<S, 3, 3>& Hpt,
                                   const Eigen::Matrix<S, 3, 3>& Htt,
                                   const Eigen::Matrix<S, 6, 15>&, Eigen::Matrix<S, 6, 6>& Sm,
                                   structured_covariance) noexcept {
  Sm.template topRows<3>() = PHt.template middleRows<3>(0);
  Sm.template topRows<3>().noalias() += Hpt.lazyProduct(PHt.template middleRows<3>(6));
  Sm.template bottomRows<3>().noalias() = Htt.lazyProduct(PHt.template middleRows<3>(6));
}
template <class S>
EIGEN_ALWAYS_INLINE void compute_PHt(const Eigen::Matrix<S, 15, 15>& P,
                                     const Eigen::Matrix<S, 3, 3>& Hpt,
                                     const Eigen::Matrix<S, 3, 3>& Htt,
                                     Eigen::Matrix<S, 15, 6>& PHt, Eigen::Matrix<S, 6, 15>& H,
                                     dense_covariance) noexcept {
  H.setZero();
  H.template block<3, 3>(0, 0).setIdentity();
  H.template block<3, 3>(0, 6) = Hpt;
  H.template block<3, 3>(3, 6) = Htt;
  PHt.noalias() = P * H.transpose();
}
template <class S>
EIGEN_ALWAYS_INLINE void compute_S(const Eigen::Matrix<S, 15, 6>& PHt,
                                   const Eigen::Matrix<S, 3, 3>&, const Eigen::Matrix<S, 3, 3>&,
                                   const Eigen::Matrix<S, 6, 15>& H, Eigen::Matrix<S, 6, 6>& Sm,
                                   dense_covariance) noexcept {
  Sm.noalias() = H * PHt;
}

}  // namespace detail
}  // namespace quadnav::fusion
