/// @file
/// A fixed-size extended Kalman filter over compile-time models (paper eqs. 14-16).
///
/// The state, input and measurement dimensions are template parameters and every matrix type is
/// derived from them, so a model whose Jacobian has the wrong size does not compile (see
/// tests/compile_fail). Models are plain classes deriving from the CRTP bases below; nothing is
/// virtual. Numerics: the innovation covariance is factorised with LDLT (never inverted), the
/// covariance update is the Joseph form (evaluated at O(n^2 m) cost), P is symmetrised after
/// every step, and each update can be gated on its Mahalanobis distance. Every operation returns
/// a `[[nodiscard]] quadnav::status` and leaves the filter untouched when it fails.
///
/// Naming: the paper's eq. 16 calls the process noise R_bar and the measurement noise Q_bar; here
/// they are Q (process) and R (measurement), the common convention.
///
/// Allocation: none, ever (fixed-size Eigen types only). Not thread-safe per object.
#pragma once

#include <Eigen/Cholesky>
#include <Eigen/Core>
#include <limits>
#include <type_traits>

#include "quadnav/core/status.hpp"
#include "quadnav/filter/chi_square.hpp"
#include "quadnav/filter/detail/joseph.hpp"

namespace quadnav::filter {

/// Fixed-size vector and matrix aliases.
template <class Scalar, int N>
using vec_t = Eigen::Matrix<Scalar, N, 1>;
template <class Scalar, int R, int C>
using mat_t = Eigen::Matrix<Scalar, R, C>;

/// CRTP base of a motion model x_k = g(x_{k-1}, u_k, dt) (eq. 14). `Derived` provides
///
///     state_t g(const state_t& x, const input_t& u, scalar dt, jacobian_t& G) const;
///     void noise(const state_t& x, const input_t& u, scalar dt, noise_t& Q) const;
///
/// where G = dg/dx at (x, u) and Q is the discrete process noise covariance over dt. Both must
/// not allocate. `jacobian_t` is NX x NX: a `g` taking any other size does not compile.
template <class Derived, class Scalar, int NX, int NU>
struct process_model {
  static_assert(NX > 0 && NU >= 0, "process_model: dimensions must be positive");
  using scalar = Scalar;
  static constexpr int state_dim = NX;
  static constexpr int input_dim = NU;
  using state_t = vec_t<Scalar, NX>;
  using input_t = vec_t<Scalar, (NU > 0 ? NU : 1)>;
  using jacobian_t = mat_t<Scalar, NX, NX>;
  using noise_t = mat_t<Scalar, NX, NX>;
};

/// CRTP base of an observation model z = h(x) (eq. 14). `Derived` provides
///
///     meas_t h(const state_t& x, jacobian_t& H) const;
///
/// with H = dh/dx (NZ x NX) and may hide `residual` (default z - h) for angles or manifolds.
template <class Derived, class Scalar, int NX, int NZ>
struct measurement_model {
  static_assert(NX > 0 && NZ > 0, "measurement_model: dimensions must be positive");
  using scalar = Scalar;
  static constexpr int state_dim = NX;
  static constexpr int meas_dim = NZ;
  using state_t = vec_t<Scalar, NX>;
  using meas_t = vec_t<Scalar, NZ>;
  using jacobian_t = mat_t<Scalar, NZ, NX>;
  using noise_t = mat_t<Scalar, NZ, NZ>;
  /// The innovation z - zhat.
  meas_t residual(const meas_t& z, const meas_t& zhat) const noexcept { return z - zhat; }
};

/// What an update saw, for diagnostics and consistency tests (NIS).
template <class Scalar, int NZ>
struct update_report {
  vec_t<Scalar, NZ> innovation = vec_t<Scalar, NZ>::Zero();
  mat_t<Scalar, NZ, NZ> innovation_cov = mat_t<Scalar, NZ, NZ>::Zero();
  /// Normalised innovation squared r^T S^-1 r (chi-square(NZ) when the filter is consistent).
  Scalar nis = Scalar(0);
  bool accepted = false;
};

/// A Mahalanobis gate with the chi-square(NZ) quantile `probability` as its threshold; an
/// infinite threshold disables gating.
template <int NZ>
inline double chi_square_gate(double probability) noexcept {
  return chi_square_quantile(probability, static_cast<double>(NZ));
}

/// The EKF of eqs. 14-16 on an NX-dimensional state.
/// @tparam Scalar float or double.
/// @tparam NX state dimension.
template <class Scalar, int NX>
class ekf {
  static_assert(std::is_floating_point_v<Scalar>, "ekf: Scalar must be float or double");
  static_assert(NX > 0, "ekf: the state dimension must be positive");

 public:
  using scalar = Scalar;
  static constexpr int state_dim = NX;
  using state_t = vec_t<Scalar, NX>;
  using cov_t = mat_t<Scalar, NX, NX>;

  ekf() noexcept : x_(state_t::Zero()), P_(cov_t::Identity()) {}

  /// Sets the state and covariance. Fails with `not_finite` (NaN/inf) or
  /// `not_positive_definite` (P not symmetric positive definite) and then changes nothing.
  status reset(const state_t& x, const cov_t& P) noexcept {
    if (!x.allFinite() || !P.allFinite())
      return status(errc::not_finite, "ekf::reset: state or covariance not finite");
    const cov_t Ps = Scalar(0.5) * (P + P.transpose());
    if ((P - Ps).cwiseAbs().maxCoeff() > Scalar(1e-6) * (Scalar(1) + Ps.cwiseAbs().maxCoeff()))
      return status(errc::not_positive_definite, "ekf::reset: covariance not symmetric");
    Eigen::LDLT<cov_t> ldlt(Ps);
    if (!detail::ldlt_positive_definite<Scalar, NX>(ldlt))
      return status(errc::not_positive_definite, "ekf::reset: covariance not positive definite");
    x_ = x;
    P_ = Ps;
    return status::success();
  }

  const state_t& state() const noexcept { return x_; }
  const cov_t& covariance() const noexcept { return P_; }

  /// Eq. 15 (prediction): x = g(x, u, dt), P = G P G^T + Q.
  /// Preconditions: none (bad inputs are statuses). Fails with `invalid_argument` (dt < 0 or
  /// not finite), `not_finite` (input, model output or covariance not finite); on failure the
  /// filter is unchanged. No allocation.
  template <class Model>
  status predict(const Model& model, const typename Model::input_t& u, Scalar dt) noexcept {
    static_assert(Model::state_dim == NX, "ekf::predict: the model's state dimension differs");
    static_assert(std::is_same_v<typename Model::scalar, Scalar>,
                  "ekf::predict: the model's scalar type differs");
    if (!(dt >= Scalar(0)) || !std::isfinite(dt))
      return status(errc::invalid_argument, "ekf::predict: dt must be finite and >= 0");
    if (!u.allFinite()) return status(errc::not_finite, "ekf::predict: input not finite");
    typename Model::jacobian_t G;
    typename Model::noise_t Q;
    const state_t xn = model.g(x_, u, dt, G);
    model.noise(x_, u, dt, Q);
    cov_t Pn;
    Pn.noalias() = G * P_ * G.transpose();
    Pn += Q;
    if (!xn.allFinite() || !Pn.allFinite())
      return status(errc::not_finite, "ekf::predict: prediction not finite");
    x_ = xn;
    P_ = Scalar(0.5) * (Pn + Pn.transpose());
    return status::success();
  }

  /// Eq. 16 (correction) with measurement noise R and a gate: the update is rejected with
  /// `rejected_by_gate` when r^T S^-1 r > `gate_threshold` (pass infinity to disable).
  /// Fails with `not_finite` (z, R or the model output), `not_positive_definite` (S) and leaves
  /// the filter unchanged on any failure. `report` (optional) receives the innovation, S and NIS
  /// whenever they could be computed. No allocation.
  template <class Model>
  status update(const Model& model, const typename Model::meas_t& z,
                const typename Model::noise_t& R,
                Scalar gate_threshold = std::numeric_limits<Scalar>::infinity(),
                update_report<Scalar, Model::meas_dim>* report = nullptr) noexcept {
    static_assert(Model::state_dim == NX, "ekf::update: the model's state dimension differs");
    static_assert(std::is_same_v<typename Model::scalar, Scalar>,
                  "ekf::update: the model's scalar type differs");
    constexpr int NZ = Model::meas_dim;
    if (report != nullptr) report->accepted = false;
    if (!z.allFinite() || !R.allFinite())
      return status(errc::not_finite, "ekf::update: measurement or noise not finite");
    typename Model::jacobian_t H;
    const typename Model::meas_t zhat = model.h(x_, H);
    const typename Model::meas_t r = model.residual(z, zhat);
    if (!r.allFinite() || !H.allFinite())
      return status(errc::not_finite, "ekf::update: model output not finite");
    const mat_t<Scalar, NX, NZ> PHt = P_ * H.transpose();
    mat_t<Scalar, NZ, NZ> S = H * PHt + R;
    S = Scalar(0.5) * (S + S.transpose()).eval();
    const Eigen::LDLT<mat_t<Scalar, NZ, NZ>> ldlt(S);
    if (!detail::ldlt_positive_definite<Scalar, NZ>(ldlt))
      return status(errc::not_positive_definite, "ekf::update: innovation covariance not PD");
    const Scalar nis = r.dot(ldlt.solve(r));
    if (report != nullptr) {
      report->innovation = r;
      report->innovation_cov = S;
      report->nis = nis;
    }
    if (!(nis <= gate_threshold))
      return status(errc::rejected_by_gate, "ekf::update: measurement outside the gate");
    const mat_t<Scalar, NX, NZ> K = detail::gain<Scalar, NX, NZ>(PHt, ldlt);
    cov_t AP = P_;
    AP.noalias() -= K * PHt.transpose();
    const mat_t<Scalar, NX, NZ> AP_Ht = AP * H.transpose();
    cov_t Pn;
    detail::joseph_finish<Scalar, NX, NZ>(AP, AP_Ht, K, R, Pn);
    const state_t xn = x_ + K * r;
    if (!xn.allFinite() || !Pn.allFinite())
      return status(errc::not_finite, "ekf::update: correction not finite");
    x_ = xn;
    P_ = Pn;
    if (report != nullptr) report->accepted = true;
    return status::success();
  }

 private:
  state_t x_;
  cov_t P_;
};

}  // namespace quadnav::filter
