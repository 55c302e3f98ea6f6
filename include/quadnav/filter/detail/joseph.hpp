/// @file
/// Internals of the Kalman update shared by `filter::ekf` and the fusion filter: the gated,
/// LDLT-solved, Joseph-form covariance update at O(n^2 m) cost. Not API.
#pragma once

#include <Eigen/Cholesky>
#include <Eigen/Core>

#include "quadnav/core/status.hpp"

namespace quadnav::filter::detail {

/// True when every coefficient is finite.
template <class Derived>
inline bool all_finite(const Eigen::MatrixBase<Derived>& m) noexcept {
  return m.allFinite();
}

/// Factorises the innovation covariance `S` (symmetric, NZ x NZ) with LDLT and checks that it is
/// positive definite: every pivot finite and above `rel_floor` times the largest.
template <class Scalar, int NZ>
inline bool ldlt_positive_definite(
    const Eigen::LDLT<Eigen::Matrix<Scalar, NZ, NZ>>& ldlt) noexcept {
  if (ldlt.info() != Eigen::Success || !ldlt.isPositive()) return false;
  const auto d = ldlt.vectorD();
  if (!all_finite(d)) return false;
  const Scalar dmax = d.maxCoeff();
  const Scalar floor = dmax * Eigen::NumTraits<Scalar>::epsilon() * Scalar(NZ);
  return dmax > Scalar(0) && d.minCoeff() > floor;
}

/// Computes the gain from `PHt` = P H^T and the factorised `S`: K = PHt S^-1 (via S^-1 PHt^T,
/// never an explicit inverse).
template <class Scalar, int NX, int NZ>
inline Eigen::Matrix<Scalar, NX, NZ> gain(
    const Eigen::Matrix<Scalar, NX, NZ>& PHt,
    const Eigen::LDLT<Eigen::Matrix<Scalar, NZ, NZ>>& ldlt) noexcept {
  return ldlt.solve(PHt.transpose()).transpose();
}

/// The same gain K = PHt S^-1 by hand-written substitutions on the LDLT factors
/// (S = P^T L D L^T P, Eigen's convention): for the small fixed sizes of the fusion filter
/// Eigen's solve with a matrix right-hand side takes its blocked TRSM path, whose overhead
/// dominates (perf, 2026-12-14). Works on X = PHt^T stored row-major, so every row operation is
/// one contiguous vector of NX. Precondition: `ldlt_positive_definite(ldlt)` (no zero pivot).
template <class Scalar, int NX, int NZ>
inline Eigen::Matrix<Scalar, NX, NZ> gain_small(
    const Eigen::Matrix<Scalar, NX, NZ>& PHt,
    const Eigen::LDLT<Eigen::Matrix<Scalar, NZ, NZ>>& ldlt) noexcept {
  Eigen::Matrix<Scalar, NZ, NX, Eigen::RowMajor> X = PHt.transpose();
  X = ldlt.transpositionsP() * X;
  const auto& A = ldlt.matrixLDLT();  // strictly lower: L (unit diagonal implied); diagonal: D
  for (int i = 1; i < NZ; ++i)
    for (int j = 0; j < i; ++j) X.row(i) -= A(i, j) * X.row(j);
  for (int i = 0; i < NZ; ++i) X.row(i) /= A(i, i);
  for (int i = NZ - 2; i >= 0; --i)
    for (int j = i + 1; j < NZ; ++j) X.row(i) -= A(j, i) * X.row(j);
  X = ldlt.transpositionsP().transpose() * X;
  return X.transpose();
}

/// Joseph-form covariance update P+ = (I - K H) P (I - K H)^T + K R K^T, evaluated without
/// forming I - K H: with A = I - K H, A P = P - K (P H^T)^T and (A P) A^T = A P - (A P H^T) K^T.
/// `AP_Ht` must be (A P) H^T, supplied by the caller so that structured H can be exploited.
/// Returns the symmetrised result in `P`.
template <class Scalar, int NX, int NZ>
inline void joseph_finish(Eigen::Matrix<Scalar, NX, NX>& AP,
                          const Eigen::Matrix<Scalar, NX, NZ>& AP_Ht,
                          const Eigen::Matrix<Scalar, NX, NZ>& K,
                          const Eigen::Matrix<Scalar, NZ, NZ>& R,
                          Eigen::Matrix<Scalar, NX, NX>& P) noexcept {
  const Eigen::Matrix<Scalar, NX, NZ> KR = K * R;
  AP.noalias() -= AP_Ht * K.transpose();
  AP.noalias() += KR * K.transpose();
  P = Scalar(0.5) * (AP + AP.transpose());
}

/// Joseph-form covariance update P+ = (I - K H) P (I - K H)^T + K R K^T in its expanded form,
/// for a gain K computed from the same P: with S = H P H^T + R,
///   (I - K H) P (I - K H)^T + K R K^T = P - K (P H^T)^T - (P H^T) K^T + K S K^T
///                                     = P + K G^T + G K^T,  G = K S / 2 - P H^T,
/// exactly, for any gain K (not only the optimal one: a gain off by rounding keeps the Joseph
/// form's guarantee that P+ stays symmetric positive semi-definite up to rounding). The cost is
/// one NX x NZ x NX product; the textbook form needs three (with H dense, A = I - K H).
/// `PHt` = P H^T and `S` = H P H^T + R are the caller's own (already exploiting a structured
/// H), so H itself is never formed. Evaluated by hand (with Eigen's lazy product the 15 x 6 x 15
/// product took 23 % of a double pose update under perf): X = K G^T column by column as NZ
/// broadcast multiply-adds of K's columns, in a column length padded to a multiple of 4 (15 ->
/// 16: two AVX-512 / four AVX2 / eight NEON double vectors, no scalar tail), then only the upper
/// triangle of P + X + X^T is summed and written to both halves. 180 ns at 15 x 6, double,
/// AVX-512 (2026-12-23); Eigen's own choices (its blocked GEMM, its coefficient-based lazy
/// product over 15 rows) take 455-460 ns. `P_out` is exactly symmetric (each pair is one sum)
/// and may alias `P` (every output pair is read from P before it is written). No allocation.
/// Used by the pose and zero-motion updates of `fusion::eskf`. Always inlined: GCC contracts
/// a * b + c into FMAs (-ffp-contract=fast, its default) after inlining, so a helper it may or
/// may not inline can round differently from the code written out in place; a plain `inline`
/// version changes the float ZUPT's P in the last bits (measured 2026-12-14).
template <class Scalar, int NX, int NZ>
EIGEN_ALWAYS_INLINE void joseph_expanded(const Eigen::Matrix<Scalar, NX, NX>& P,
                                         const Eigen::Matrix<Scalar, NX, NZ>& PHt,
                                         const Eigen::Matrix<Scalar, NX, NZ>& K,
                                         const Eigen::Matrix<Scalar, NZ, NZ>& S,
                                         Eigen::Matrix<Scalar, NX, NX>& P_out) noexcept {
  Eigen::Matrix<Scalar, NX, NZ> G = -PHt;
  G.noalias() += (Scalar(0.5) * K).lazyProduct(S);
  constexpr int NP = (NX + 3) / 4 * 4;  // padded column length
  Eigen::Matrix<Scalar, NP, NZ> Kp;
  Kp.template topRows<NX>() = K;
  if constexpr (NP > NX) Kp.template bottomRows<NP - NX>().setZero();
  Eigen::Matrix<Scalar, NP, NX> X;  // X = K G^T (rows NX.. are zero)
  for (int j = 0; j < NX; ++j) {
    Eigen::Matrix<Scalar, NP, 1> c = Kp.col(0) * G(j, 0);
    for (int k = 1; k < NZ; ++k) c += Kp.col(k) * G(j, k);
    X.col(j) = c;
  }
  for (int j = 0; j < NX; ++j)
    for (int i = 0; i <= j; ++i) {
      const Scalar v = P(i, j) + X(i, j) + X(j, i);
      P_out(i, j) = v;
      P_out(j, i) = v;
    }
}

/// The textbook Joseph form P+ = A P A^T + (K R) K^T with A = I - K H, symmetrised: three dense
/// products, O(n^3). The reference and benchmark baseline of the fusion filter's dense policy
/// (`joseph_expanded` is the same update at O(n^2 m)). `KR` is K R, a matrix or an expression
/// (`r * K` for R = r I: Eigen then folds r into its product kernel). `P_out` must not alias
/// `P`. No allocation.
template <class Scalar, int NX, int NZ, class KRDerived>
inline void joseph_dense(const Eigen::Matrix<Scalar, NX, NX>& P,
                         const Eigen::Matrix<Scalar, NX, NZ>& K,
                         const Eigen::Matrix<Scalar, NZ, NX>& H,
                         const Eigen::MatrixBase<KRDerived>& KR,
                         Eigen::Matrix<Scalar, NX, NX>& P_out) noexcept {
  using mat = Eigen::Matrix<Scalar, NX, NX>;
  const mat A = mat::Identity() - K * H;
  P_out.noalias() = A * P * A.transpose();
  P_out.noalias() += KR.derived() * K.transpose();
  P_out = Scalar(0.5) * (P_out + P_out.transpose()).eval();
}

}  // namespace quadnav::filter::detail
