/// @file
/// Visual-inertial alignment: the filter's starting state from a short window of visual poses
/// (metric scale, in the VO's map frame) and the IMU samples between them, from any start:
/// static, carried by hand, walking or flying.
///
/// The unknowns are the gravity direction in the map frame, the velocity, the gyro bias and a
/// correction of the window's first attitude; the accelerometer bias is not observable in a
/// window this short and is left at zero with a prior (Qin et al., "VINS-Mono", IEEE T-RO 2018,
/// sec. V; Geneva et al., "OpenVINS", ICRA 2020, make the same choice in their dynamic
/// initialisers). Three linear steps, each solved in closed form:
///
///  1. Rotation: with the gyro integrated from the first pose, dR_k(b_g), the poses' rotations
///     R_k satisfy R_k = R_0 Exp(d0) dR_k(b_g). Gauss-Newton on (d0, b_g) over all window poses
///     averages the first attitude's noise away and estimates b_g (a weak prior keeps b_g
///     bounded when the window is short or the platform does not turn).
///  2. Translation: with the specific force integrated twice in the first IMU frame,
///     alpha_k(b_g), every pose gives p_k - R_0 alpha_k = p_0 + v_0 dt_k + g_m dt_k^2 / 2 per
///     map axis: a quadratic fit per axis whose second coefficient is gravity in the map frame
///     (a static start has alpha = f dt^2 / 2 and the same fit). Poses whose residual is far
///     from the rest (a robust scale from the median) are dropped and the fit repeated.
///  3. Gravity norm: the fitted |g_m| must agree with the known g within its own uncertainty;
///     the direction is kept, the norm fixed, and p_0, v_0 refitted.
///
/// The world frame of the result has z up (gravity (0, 0, -g)); its yaw and origin are free and
/// follow `yaw_reference` when one is given (a re-initialisation keeps the old world frame). The
/// result is the filter's nominal state at the last pose of the window, world_T_map, and a
/// 15 x 15 covariance in the filter's error state [dp, dv, dtheta (body), dba, dbg] built from
/// each fit's residual: it says how well each part is known.
///
/// Conventions are the filter's (`fusion/eskf.hpp`): an IMU reading is held from its sample
/// time to the next sample; the specific force is rotated by the interval's midpoint attitude.
/// No allocation: the window is bounded by the template capacity.
#pragma once

#include <Eigen/Cholesky>
#include <Eigen/Core>
#include <Eigen/Geometry>
#include <algorithm>
#include <cmath>
#include <cstddef>
#include <cstdint>

#include "quadnav/core/span.hpp"
#include "quadnav/core/status.hpp"
#include "quadnav/fusion/eskf.hpp"
#include "quadnav/fusion/so3.hpp"
#include "quadnav/imu/imu_model.hpp"

namespace quadnav::fusion {

/// Settings of the alignment. The defaults hold for a stereo VO at 10-30 Hz and a MEMS IMU;
/// docs/fusion.md gives how they were chosen.
struct alignment_params {
  double min_window = 0.9;  ///< s between the first and last pose used, at least
  int min_poses = 8;        ///< poses in the window, at least (after outliers)
  double gravity = 9.81;    ///< m/s^2
  /// Largest |fitted |g_m| - g|, in units of the fit's own standard deviation, plus an absolute
  /// allowance for the accelerometer bias and unmodelled motion [m/s^2].
  double gravity_sigmas = 4.0;
  double gravity_allowance = 0.6;  ///< m/s^2
  /// Largest RMS position residual of the fit after outliers [m]: poses that do not agree with
  /// the IMU (and with each other) by more than this are not a start.
  double max_residual = 0.04;
  /// A pose is an outlier when its residual exceeds this many robust sigmas (1.4826 x the
  /// median residual) and `outlier_floor`.
  double outlier_sigmas = 4.0;
  double outlier_floor = 0.03;           ///< m
  double rotation_outlier_floor = 0.03;  ///< rad: the same for a pose's rotation
  double max_outlier_share = 0.25;       ///< of the window's poses, at most
  double gyro_bias_prior = 0.05;         ///< rad/s, 1 sigma of the prior on b_g (about zero)
  double accel_bias_prior = 0.15;        ///< m/s^2, 1 sigma of the starting b_a (not estimated)
  double rotation_sigma = 0.005;         ///< rad, the poses' rotation noise (weights, P floor)
  double position_sigma = 0.005;         ///< m, the poses' position noise (P floor)
  double max_imu_gap = 0.05;             ///< s, a larger gap between IMU samples fails the window

  /// Success when every field is finite and in range; otherwise the first bad field's message.
  status validate() const noexcept {
    auto pos = [](double v) { return std::isfinite(v) && v > 0; };
    if (!pos(min_window))
      return status(errc::invalid_argument, "alignment_params::min_window must be > 0 s");
    if (min_poses < 4)
      return status(errc::invalid_argument, "alignment_params::min_poses must be >= 4");
    if (!pos(gravity))
      return status(errc::invalid_argument, "alignment_params::gravity must be > 0");
    if (!pos(gravity_sigmas))
      return status(errc::invalid_argument, "alignment_params::gravity_sigmas must be > 0");
    if (!(std::isfinite(gravity_allowance) && gravity_allowance >= 0))
      return status(errc::invalid_argument, "alignment_params::gravity_allowance must be >= 0");
    if (!pos(max_residual))
      return status(errc::invalid_argument, "alignment_params::max_residual must be > 0 m");
    if (!pos(outlier_sigmas))
      return status(errc::invalid_argument, "alignment_params::outlier_sigmas must be > 0");
    if (!(std::isfinite(outlier_floor) && outlier_floor >= 0))
      return status(errc::invalid_argument, "alignment_params::outlier_floor must be >= 0 m");
    if (!(std::isfinite(rotation_outlier_floor) && rotation_outlier_floor >= 0))
      return status(errc::invalid_argument,
                    "alignment_params::rotation_outlier_floor must be >= 0 rad");
    if (!(max_outlier_share >= 0 && max_outlier_share < 0.5))
      return status(errc::invalid_argument,
                    "alignment_params::max_outlier_share must be in [0, 0.5)");
    if (!pos(gyro_bias_prior))
      return status(errc::invalid_argument, "alignment_params::gyro_bias_prior must be > 0");
    if (!pos(accel_bias_prior))
      return status(errc::invalid_argument, "alignment_params::accel_bias_prior must be > 0");
    if (!pos(rotation_sigma))
      return status(errc::invalid_argument, "alignment_params::rotation_sigma must be > 0");
    if (!pos(position_sigma))
      return status(errc::invalid_argument, "alignment_params::position_sigma must be > 0");
    if (!pos(max_imu_gap))
      return status(errc::invalid_argument, "alignment_params::max_imu_gap must be > 0 s");
    return status::success();
  }
};

/// One pose of the window: map_T_imu (already through the camera extrinsic) at t_ns.
struct aligned_pose {
  std::int64_t t_ns = 0;
  Eigen::Quaterniond q = Eigen::Quaterniond::Identity();
  Eigen::Vector3d p = Eigen::Vector3d::Zero();
};

/// What an alignment found.
struct alignment_result {
  std::int64_t t_ns = 0;        ///< the state's time: the window's last pose
  nominal_state<double> x{};    ///< world_T_imu, velocity, biases at t_ns
  rigid<double> world_T_map{};  ///< the anchor
  Eigen::Matrix<double, 15, 15> P = Eigen::Matrix<double, 15, 15>::Identity();
  Eigen::Vector3d gravity_map = Eigen::Vector3d::Zero();  ///< fitted gravity in the map frame
  double gravity_norm_fit = 0;  ///< |g_m| before the norm was fixed [m/s^2]
  double gravity_sigma = 0;     ///< its standard deviation from the fit [m/s^2]
  double rms_residual = 0;      ///< position residual after outliers [m]
  double rotation_rms = 0;      ///< rotation residual of step 1 [rad]
  /// The poses' noise as the fits see it (per axis, 1 sigma; degrees of freedom accounted):
  /// what is left of the poses once a motion that agrees with the IMU is taken out.
  double position_noise = 0;  ///< [m]
  double rotation_noise = 0;  ///< [rad]
  int poses_used = 0;
  int poses_dropped = 0;  ///< outliers left out
};

namespace detail {

/// Integrates the IMU from `t0_ns` to each of the sorted times `t_ns[k]` (>= t0_ns) with the
/// gyro bias `bg` (accelerometer bias zero), in the IMU frame at t0: dR_k, beta_k (velocity
/// change) and alpha_k (position change), gravity excluded. The reading of a sample is held
/// until the next sample (the filter's convention). False if the IMU does not cover the span or
/// has a gap over `max_gap_ns`.
inline bool preintegrate(span<const imu::imu_sample<double>> imu, std::int64_t t0_ns,
                         const std::int64_t* t_ns, std::size_t n, const Eigen::Vector3d& bg,
                         std::int64_t max_gap_ns, Eigen::Quaterniond* dR, Eigen::Vector3d* beta,
                         Eigen::Vector3d* alpha) noexcept {
  if (imu.empty() || n == 0 || imu[0].t_ns > t0_ns || imu[imu.size() - 1].t_ns < t_ns[n - 1])
    return false;
  // The sample held at t0: the last one at or before it.
  std::size_t i = static_cast<std::size_t>(
      std::upper_bound(
          imu.begin(), imu.end(), t0_ns,
          [](std::int64_t t, const imu::imu_sample<double>& s) { return t < s.t_ns; }) -
      imu.begin());
  i -= 1;
  Eigen::Quaterniond q = Eigen::Quaterniond::Identity();
  Eigen::Vector3d v = Eigen::Vector3d::Zero(), p = Eigen::Vector3d::Zero();
  std::int64_t t = t0_ns;
  std::size_t k = 0;
  while (k < n && t_ns[k] <= t) {
    dR[k] = q;
    beta[k] = v;
    alpha[k] = p;
    ++k;
  }
  while (k < n) {
    const std::int64_t t_next_sample = i + 1 < imu.size() ? imu[i + 1].t_ns : t_ns[n - 1];
    if (t_next_sample - imu[i].t_ns > max_gap_ns && i + 1 < imu.size()) return false;
    const std::int64_t t_end = std::min(t_next_sample, t_ns[k]);
    if (t_end > t) {
      const double dt = static_cast<double>(t_end - t) * 1e-9;
      const Eigen::Vector3d w = imu[i].gyro - bg;
      const Eigen::Quaterniond half = so3_exp<double>(Eigen::Vector3d(0.5 * dt * w));
      const Eigen::Vector3d a = (q * half) * imu[i].accel;
      p += v * dt + 0.5 * dt * dt * a;
      v += a * dt;
      q = (q * half * half).normalized();
      t = t_end;
    }
    while (k < n && t_ns[k] <= t) {
      dR[k] = q;
      beta[k] = v;
      alpha[k] = p;
      ++k;
    }
    if (t >= t_next_sample) {
      if (i + 1 >= imu.size()) break;
      ++i;
    }
  }
  return k == n;
}

}  // namespace detail

/// Aligns the window `poses` (sorted by time, map_T_imu) with the IMU samples `imu` (sorted,
/// covering the window). `yaw_reference` (optional) is a world_T_map whose yaw and origin the
/// result keeps. Fails, changing nothing, with `invalid_argument` (params), `empty_input` (too
/// few poses or too short a window), `time_gap` (the IMU does not cover the window), or
/// `not_converged` (the poses do not agree with the IMU: residual or gravity norm out of
/// bounds, too many outliers). No allocation. @tparam MaxPoses capacity of the window.
template <std::size_t MaxPoses = 64>
inline expected<alignment_result> align_visual_inertial(
    span<const aligned_pose> poses, span<const imu::imu_sample<double>> imu,
    const alignment_params& prm, const rigid<double>* yaw_reference = nullptr) noexcept {
  using vec3 = Eigen::Vector3d;
  using mat3 = Eigen::Matrix3d;
  using quat = Eigen::Quaterniond;
  QUADNAV_TRY(prm.validate());
  if (poses.size() > MaxPoses)
    poses = span<const aligned_pose>(poses.data() + (poses.size() - MaxPoses), MaxPoses);
  const std::size_t n = poses.size();
  if (n < static_cast<std::size_t>(prm.min_poses))
    return status(errc::empty_input, "align_visual_inertial: too few poses");
  const std::int64_t t0 = poses[0].t_ns;
  if (static_cast<double>(poses[n - 1].t_ns - t0) * 1e-9 < prm.min_window)
    return status(errc::empty_input, "align_visual_inertial: the window is too short");
  std::int64_t times[MaxPoses];
  double dt[MaxPoses];
  for (std::size_t k = 0; k < n; ++k) {
    times[k] = poses[k].t_ns;
    dt[k] = static_cast<double>(poses[k].t_ns - t0) * 1e-9;
    if (k > 0 && times[k] < times[k - 1])
      return status(errc::out_of_order, "align_visual_inertial: poses not sorted");
    if (!poses[k].p.allFinite() || !poses[k].q.coeffs().allFinite())
      return status(errc::not_finite, "align_visual_inertial: a pose is not finite");
  }
  const auto max_gap_ns = static_cast<std::int64_t>(prm.max_imu_gap * 1e9);
  quat dR[MaxPoses], dRh[MaxPoses];
  vec3 beta[MaxPoses], alpha[MaxPoses];
  bool used[MaxPoses];
  for (std::size_t k = 0; k < n; ++k) used[k] = true;

  // Step 1: rotation. Unknowns u = [d0 (3), bg (3)]; residual_k = Log((R0 Exp(d0) dR_k)^T R_k).
  // R0 is the first kept pose's rotation carried back to t0 through the gyro; poses whose
  // rotation residual stands out (a robust scale, as for the positions) are left out.
  quat R0 = poses[0].q.normalized();
  vec3 d0 = vec3::Zero(), bg = vec3::Zero();
  const double wr = 1.0 / (prm.rotation_sigma * prm.rotation_sigma);
  // The prior on b_g: about zero, or, when the IMU is still over the window, about the mean gyro
  // reading with its standard error (a static start measures the bias directly).
  vec3 bg_prior = vec3::Zero();
  double wb = 1.0 / (prm.gyro_bias_prior * prm.gyro_bias_prior);
  {
    std::size_t i0 = 0;
    while (i0 < imu.size() && imu[i0].t_ns < t0) ++i0;
    std::size_t i1 = i0;
    while (i1 < imu.size() && imu[i1].t_ns <= times[n - 1]) ++i1;
    if (i1 - i0 >= 20) {
      const auto still =
          initialize_static<double>(span<const imu::imu_sample<double>>(imu.data() + i0, i1 - i0));
      if (still.has_value()) {
        bg_prior = still->gyro_bias;
        const double se = still->gyro_std / std::sqrt(static_cast<double>(i1 - i0)) + 2e-4;
        wb = 1.0 / (se * se);
      }
    }
  }
  bg = bg_prior;
  Eigen::Matrix<double, 6, 6> Hr = Eigen::Matrix<double, 6, 6>::Identity();
  double rot_rms = 0;
  double rres[MaxPoses];
  auto rot_residual = [&](const quat& R0c, const quat& dRk, std::size_t k) {
    return so3_log<double>((R0c * dRk).conjugate() * poses[k].q.normalized());
  };
  auto rotation_fit = [&]() -> status {
    for (int it = 0; it < 5; ++it) {
      if (!detail::preintegrate(imu, t0, times, n, bg, max_gap_ns, dR, beta, alpha))
        return status(errc::time_gap, "align_visual_inertial: the IMU does not cover the window");
      const quat R0c = (R0 * so3_exp<double>(d0)).normalized();
      Eigen::Matrix<double, 6, 6> H = Eigen::Matrix<double, 6, 6>::Zero();
      Eigen::Matrix<double, 6, 1> g = Eigen::Matrix<double, 6, 1>::Zero();
      // The prior on bg.
      H.bottomRightCorner<3, 3>() += wb * mat3::Identity();
      g.tail<3>() += -wb * (bg - bg_prior);
      // Jacobian in bg by forward differences (three more integrations), in d0 analytically to
      // first order: d/d(d0) Log((R0 Exp(d0) dR)^T Rk) = -dR^T (small residuals).
      Eigen::Matrix<double, 3, 1> Jb[MaxPoses][3];
      const double h = 1e-4;
      for (int j = 0; j < 3; ++j) {
        vec3 bgj = bg;
        bgj(j) += h;
        vec3 tmp_b[MaxPoses], tmp_a[MaxPoses];
        if (!detail::preintegrate(imu, t0, times, n, bgj, max_gap_ns, dRh, tmp_b, tmp_a))
          return status(errc::time_gap, "align_visual_inertial: the IMU does not cover the window");
        for (std::size_t k = 0; k < n; ++k)
          Jb[k][j] = (rot_residual(R0c, dRh[k], k) - rot_residual(R0c, dR[k], k)) / h;
      }
      double sum_r2 = 0;
      std::size_t m = 0;
      for (std::size_t k = 0; k < n; ++k) {
        const vec3 r = rot_residual(R0c, dR[k], k);
        rres[k] = r.norm();
        if (!used[k]) continue;
        sum_r2 += r.squaredNorm();
        ++m;
        Eigen::Matrix<double, 3, 6> J;
        J.leftCols<3>() = -dR[k].toRotationMatrix().transpose();
        for (int j = 0; j < 3; ++j) J.col(3 + j) = Jb[k][j];
        H.noalias() += wr * J.transpose() * J;
        g.noalias() -= wr * J.transpose() * r;
      }
      rot_rms = std::sqrt(sum_r2 / (3.0 * static_cast<double>(m)));
      Eigen::LDLT<Eigen::Matrix<double, 6, 6>> ldlt(H);
      if (ldlt.info() != Eigen::Success)
        return status(errc::not_converged, "align_visual_inertial: rotation step singular");
      const Eigen::Matrix<double, 6, 1> du = ldlt.solve(g);
      if (!du.allFinite())
        return status(errc::not_converged, "align_visual_inertial: rotation step not finite");
      d0 += du.head<3>();
      bg += du.tail<3>();
      Hr = H;
      if (du.norm() < 1e-7) break;
    }
    if (!detail::preintegrate(imu, t0, times, n, bg, max_gap_ns, dR, beta, alpha))
      return status(errc::time_gap, "align_visual_inertial: the IMU does not cover the window");
    const quat R0c = (R0 * so3_exp<double>(d0)).normalized();
    for (std::size_t k = 0; k < n; ++k) rres[k] = rot_residual(R0c, dR[k], k).norm();
    return status::success();
  };
  const int max_drop = static_cast<int>(prm.max_outlier_share * static_cast<double>(n));
  int dropped = 0;
  QUADNAV_TRY(rotation_fit());
  for (;;) {
    double sorted[MaxPoses];
    std::size_t m = 0, worst = n;
    for (std::size_t k = 0; k < n; ++k)
      if (used[k]) {
        sorted[m++] = rres[k];
        if (worst == n || rres[k] > rres[worst]) worst = k;
      }
    std::nth_element(sorted, sorted + m / 2, sorted + m);
    const double robust = 1.4826 * sorted[m / 2];
    if (worst == n ||
        rres[worst] <= std::max(prm.outlier_sigmas * robust, prm.rotation_outlier_floor))
      break;
    if (dropped >= max_drop || static_cast<int>(m) - 1 < prm.min_poses)
      return status(errc::not_converged,
                    "align_visual_inertial: too many pose rotations disagree with the gyro");
    used[worst] = false;
    ++dropped;
    // Re-base on the first kept pose, carried back to t0 through the gyro.
    std::size_t j = 0;
    while (!used[j]) ++j;
    R0 = (poses[j].q.normalized() * dR[j].conjugate()).normalized();
    d0.setZero();
    QUADNAV_TRY(rotation_fit());
  }
  const quat R0c = (R0 * so3_exp<double>(d0)).normalized();
  const mat3 R0m = R0c.toRotationMatrix();

  // Step 2: translation, a quadratic per map axis on y_k = p_k - R0 alpha_k.
  vec3 y[MaxPoses];
  for (std::size_t k = 0; k < n; ++k) y[k] = poses[k].p - R0m * alpha[k];
  Eigen::Matrix3d coef;  // rows: axis; cols: p0, v0, g
  Eigen::Matrix3d AtA_inv;
  double res[MaxPoses];
  auto fit = [&](bool fixed_g, const vec3& g_fixed) -> bool {
    Eigen::Matrix3d AtA = Eigen::Matrix3d::Zero();
    Eigen::Matrix3d Atb = Eigen::Matrix3d::Zero();  // column per axis
    for (std::size_t k = 0; k < n; ++k) {
      if (!used[k]) continue;
      const Eigen::Vector3d a(1.0, dt[k], 0.5 * dt[k] * dt[k]);
      const vec3 yk = fixed_g ? vec3(y[k] - 0.5 * dt[k] * dt[k] * g_fixed) : y[k];
      AtA.noalias() += a * a.transpose();
      Atb.noalias() += a * yk.transpose();
    }
    if (fixed_g) {
      AtA(2, 2) = 1.0;
      AtA(0, 2) = AtA(2, 0) = AtA(1, 2) = AtA(2, 1) = 0.0;
      Atb.row(2).setZero();
    }
    Eigen::LDLT<Eigen::Matrix3d> l(AtA);
    if (l.info() != Eigen::Success || !(l.vectorD().minCoeff() > 1e-12)) return false;
    coef = l.solve(Atb).transpose();
    if (fixed_g) coef.col(2) = g_fixed;
    AtA_inv = l.solve(Eigen::Matrix3d::Identity());
    for (std::size_t k = 0; k < n; ++k) {
      const vec3 pred = coef.col(0) + coef.col(1) * dt[k] + 0.5 * coef.col(2) * dt[k] * dt[k];
      res[k] = (y[k] - pred).norm();
    }
    return coef.allFinite();
  };
  if (!fit(false, vec3::Zero()))
    return status(errc::not_converged, "align_visual_inertial: translation fit singular");
  for (;;) {
    double sorted[MaxPoses];
    std::size_t m = 0, worst = n;
    for (std::size_t k = 0; k < n; ++k)
      if (used[k]) {
        sorted[m++] = res[k];
        if (worst == n || res[k] > res[worst]) worst = k;
      }
    std::nth_element(sorted, sorted + m / 2, sorted + m);
    const double robust = 1.4826 * sorted[m / 2];
    if (worst == n || res[worst] <= std::max(prm.outlier_sigmas * robust, prm.outlier_floor)) break;
    if (dropped >= max_drop || static_cast<int>(m) - 1 < prm.min_poses)
      return status(errc::not_converged,
                    "align_visual_inertial: too many poses disagree with the IMU");
    used[worst] = false;
    ++dropped;
    if (!fit(false, vec3::Zero()))
      return status(errc::not_converged, "align_visual_inertial: translation fit singular");
  }
  std::size_t n_used = 0;
  double ss = 0;
  for (std::size_t k = 0; k < n; ++k)
    if (used[k]) {
      ++n_used;
      ss += res[k] * res[k];
    }
  const double rms = std::sqrt(ss / static_cast<double>(n_used));
  if (!(rms <= prm.max_residual))
    return status(errc::not_converged, "align_visual_inertial: poses disagree with the IMU");
  // Per-axis residual variance (3 parameters per axis) and the fitted gravity's spread.
  const double var_axis =
      std::max(ss / (3.0 * std::max<double>(1.0, static_cast<double>(n_used) - 3.0)),
               prm.position_sigma * prm.position_sigma);
  // g = coefficient of dt^2 / 2 directly (the design column is dt^2 / 2).
  const double g_sigma = std::sqrt(var_axis * AtA_inv(2, 2));
  const vec3 g_fit = coef.col(2);
  const double g_norm = g_fit.norm();
  if (!(std::abs(g_norm - prm.gravity) <= prm.gravity_sigmas * g_sigma + prm.gravity_allowance))
    return status(errc::not_converged, "align_visual_inertial: the fitted gravity's norm is off");
  // Step 3: fix the norm, refit position and velocity.
  const vec3 g_map = g_fit * (prm.gravity / g_norm);
  if (!fit(true, g_map))
    return status(errc::not_converged, "align_visual_inertial: translation fit singular");

  // The state at the last pose.
  const std::size_t L = n - 1;
  const double T = dt[L];
  const vec3 p_map = coef.col(0) + coef.col(1) * T + 0.5 * g_map * T * T + R0m * alpha[L];
  const vec3 v_map = coef.col(1) + g_map * T + R0m * beta[L];
  const quat q_map = (R0c * dR[L]).normalized();
  // world_R_map takes the map's up (-g_m) to world +z.
  quat wRm = quat::FromTwoVectors(-g_map.normalized(), vec3::UnitZ());
  vec3 wpm = vec3::Zero();
  if (yaw_reference != nullptr) {
    // Keep the reference's yaw: rotate about world z so that the map x axis projects where the
    // reference puts it, and keep its origin.
    auto yaw_of = [](const quat& q) {
      const vec3 x = q * vec3::UnitX();
      return std::atan2(x.y(), x.x());
    };
    const double dyaw = yaw_of(yaw_reference->q) - yaw_of(wRm);
    wRm = (quat(Eigen::AngleAxisd(dyaw, vec3::UnitZ())) * wRm).normalized();
    wpm = yaw_reference->p;
  }
  alignment_result out;
  out.t_ns = times[L];
  out.world_T_map.q = wRm;
  out.world_T_map.p = wpm;
  out.x.p = wpm + wRm * p_map;
  out.x.v = wRm * v_map;
  out.x.q = (wRm * q_map).normalized();
  out.x.bg = bg;
  out.x.ba.setZero();
  out.gravity_map = g_map;
  out.gravity_norm_fit = g_norm;
  out.gravity_sigma = g_sigma;
  out.rms_residual = rms;
  out.rotation_rms = rot_rms;
  out.position_noise =
      std::sqrt(ss / (3.0 * std::max<double>(1.0, static_cast<double>(n_used) - 3.0)));
  out.rotation_noise = rot_rms * std::sqrt(3.0 * static_cast<double>(n_used) /
                                           std::max(1.0, 3.0 * static_cast<double>(n_used) - 6.0));
  out.poses_used = static_cast<int>(n_used);
  out.poses_dropped = dropped;

  // Covariance: the fits' spreads at the last pose, floored by the poses' own noise.
  const Eigen::Vector3d aT(1.0, T, 0.0);  // gravity is fixed in the last fit
  const double var_p =
      std::max(var_axis * aT.dot(AtA_inv * aT), prm.position_sigma * prm.position_sigma);
  const Eigen::Vector3d aV(0.0, 1.0, 0.0);
  const double var_v =
      var_axis * aV.dot(AtA_inv * aV) + 0.05 * 0.05;  // plus the bias's velocity error
  const double tilt_var = (g_sigma * g_sigma + prm.accel_bias_prior * prm.accel_bias_prior) /
                          (prm.gravity * prm.gravity);
  Eigen::Matrix<double, 6, 6> Crot = Eigen::Matrix<double, 6, 6>::Identity();
  {
    Eigen::LDLT<Eigen::Matrix<double, 6, 6>> l(Hr);
    Crot = l.solve(Eigen::Matrix<double, 6, 6>::Identity());
    const double scale = std::max(1.0, rot_rms * rot_rms * wr);  // residuals larger than assumed
    Crot *= scale;
  }
  const double yaw_var =
      std::max(Crot.topLeftCorner<3, 3>().trace() / 3.0, prm.rotation_sigma * prm.rotation_sigma);
  // Attitude error in the body frame: tilt about the world horizontal axes, yaw about world z.
  const mat3 Rw = out.x.q.toRotationMatrix();
  const mat3 Cw = Eigen::Vector3d(tilt_var, tilt_var, yaw_var).asDiagonal();
  out.P.setZero();
  out.P.topLeftCorner<3, 3>() = var_p * mat3::Identity();
  out.P.block<3, 3>(3, 3) = var_v * mat3::Identity();
  out.P.block<3, 3>(6, 6) = Rw.transpose() * Cw * Rw;
  out.P.block<3, 3>(9, 9) = prm.accel_bias_prior * prm.accel_bias_prior * mat3::Identity();
  const mat3 Cbg = Crot.bottomRightCorner<3, 3>();
  out.P.block<3, 3>(12, 12) = 0.5 * (Cbg + Cbg.transpose()) + 1e-6 * mat3::Identity();
  if (!out.P.allFinite() || !out.x.p.allFinite() || !out.x.v.allFinite())
    return status(errc::not_converged, "align_visual_inertial: result not finite");
  return out;
}

}  // namespace quadnav::fusion
