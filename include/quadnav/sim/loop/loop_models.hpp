/// @file
/// Small self-contained models for closed-loop tracking tests and tools: a planar walking robot
/// (the plant) and a planar fusion filter (a localiser). They let sim/loop/closed_loop.hpp run
/// without the full simulator and the 15-state visual-inertial filter, and serve as a
/// reference for them.
///
/// - `planar_walker`: an omnidirectional body that follows velocity commands through a
///   first-order lag (a legged robot's locomotion controller does not track steps in velocity
///   instantly), with the trot's periodic sway on top: lateral and yaw sway at the step
///   frequency and a vertical bob at twice it (about 1 cm, as fig. 3 of the paper shows for the
///   camera height). It produces odometry samples at `sample_hz`: body velocity (as leg
///   odometry gives it, with noise and a scale error) and yaw rate (a gyro, with bias and noise).
/// - `planar_fusion`: an EKF on (x, y, yaw) propagated by those samples and corrected by the
///   visual poses at their exposure time (a bounded history is re-propagated, so latency costs
///   nothing), with a chi-square gate and re-anchoring after repeated rejections (a
///   relocalisation jump of the visual map).
///
/// Both are fixed-size, allocation-free and never throw.
#pragma once

#include <cmath>
#include <cstddef>
#include <cstdint>
#include <limits>

#include <Eigen/Core>
#include <Eigen/Geometry>

#include "quadnav/sim/loop/closed_loop.hpp"
#include "quadnav/control/pure_pursuit.hpp"
#include "quadnav/control/route.hpp"
#include "quadnav/core/status.hpp"
#include "quadnav/metrics/trajectory_io.hpp"
#include "quadnav/sim/random.hpp"
#include "quadnav/sim/visual_pose_model.hpp"

namespace quadnav::sim::loop {

/// One odometry sample: body-frame velocity (leg odometry) and yaw rate (gyro).
struct odometry_sample {
  double t = 0.0;             ///< s
  double vx = 0.0, vy = 0.0;  ///< m/s, body frame
  double yaw_rate = 0.0;      ///< rad/s
};

/// Parameters of `planar_walker`.
struct planar_walker_params {
  double velocity_time_constant = 0.15;  ///< s, first-order lag from command to body velocity
  double step_frequency = 2.0;           ///< Hz, trot steps (one diagonal pair each)
  double sway_lateral = 0.006;           ///< m, amplitude of the body's side-to-side sway
  double sway_yaw = 0.015;               ///< rad, amplitude of the yaw sway
  double bob_height = 0.005;             ///< m, amplitude of the vertical bob (2x step frequency)
  double body_height = 0.28;             ///< m, nominal camera height
  double sample_hz = 200.0;              ///< odometry rate
  double odom_velocity_noise = 0.03;     ///< m/s, 1 sigma per sample and axis
  double odom_scale_error = 0.02;        ///< 1 sigma of a per-run scale error of leg odometry
  double gyro_noise = 0.02;              ///< rad/s, 1 sigma per sample
  double gyro_bias = 0.004;              ///< rad/s, 1 sigma of a per-run constant bias
  double slip_noise = 0.02;              ///< m/s, 1 sigma of per-sample velocity disturbances
};

/// The planar walking robot (see the file comment). Satisfies the plant concept of
/// sim/loop/closed_loop.hpp with `odometry_sample`s.
class planar_walker {
 public:
  planar_walker(const planar_walker_params& p, const pose2d& start, std::uint64_t seed) noexcept
      : p_(p), base_(start), rng_(seed, 101) {
    scale_ = 1.0 + p_.odom_scale_error * rng_.normal();
    bias_ = p_.gyro_bias * rng_.normal();
    phase_ = 2.0 * k_pi * rng_.uniform();
  }

  double time() const noexcept { return t_; }
  double gait_phase() const noexcept { return phase_; }
  /// The planar pose of the body centre without the sway (the walking "base").
  const pose2d& base() const noexcept { return base_; }

  /// The true 3-D pose (with sway and bob).
  metrics::stamped_pose truth() const noexcept {
    const double sway = p_.sway_lateral * std::sin(phase_);
    const double yaw = base_.yaw + p_.sway_yaw * std::cos(phase_);
    metrics::stamped_pose s;
    s.t = t_;
    s.p =
        Eigen::Vector3d(base_.x - std::sin(base_.yaw) * sway, base_.y + std::cos(base_.yaw) * sway,
                        p_.body_height + p_.bob_height * std::sin(2.0 * phase_));
    s.q = Eigen::Quaterniond(Eigen::AngleAxisd(yaw, Eigen::Vector3d::UnitZ()));
    return s;
  }

  /// Walks `dt` seconds under command `u`, calling sink.on_sample(odometry_sample) at each
  /// sample. Fails on a non-finite command or dt <= 0 (state unchanged).
  template <class Sink>
  status advance(const body_command& u, double dt, Sink& sink) noexcept {
    if (!std::isfinite(u.vx) || !std::isfinite(u.vy) || !std::isfinite(u.yaw_rate)) {
      return status(errc::not_finite, "planar_walker: the command is not finite");
    }
    if (!(dt > 0.0) || !std::isfinite(dt)) {
      return status(errc::invalid_argument, "planar_walker: dt must be > 0");
    }
    const double h = 1.0 / p_.sample_hz;
    const double end = t_ + dt;
    while (t_ + 0.5 * h < end + 1e-12) {
      const double step = std::fmin(h, end - t_ + 1e-15);
      const double a = 1.0 - std::exp(-step / p_.velocity_time_constant);
      vx_ += a * (u.vx - vx_) + p_.slip_noise * std::sqrt(a) * rng_.normal();
      vy_ += a * (u.vy - vy_) + p_.slip_noise * std::sqrt(a) * rng_.normal();
      w_ += a * (u.yaw_rate - w_);
      const double mid = base_.yaw + 0.5 * w_ * step;
      base_.x += (std::cos(mid) * vx_ - std::sin(mid) * vy_) * step;
      base_.y += (std::sin(mid) * vx_ + std::cos(mid) * vy_) * step;
      base_.yaw = wrap_angle(base_.yaw + w_ * step);
      // The gait runs while walking; its step frequency grows a little with speed.
      const double speed = std::hypot(vx_, vy_) + 0.2 * std::fabs(w_);
      const double f = speed > 0.02 ? p_.step_frequency * (0.8 + 0.4 * std::fmin(speed, 1.0)) : 0.0;
      const double dphase = 2.0 * k_pi * f * step;
      phase_ = std::fmod(phase_ + dphase, 2.0 * k_pi);
      t_ += step;
      // The sway's own velocity is part of what the legs and the gyro sense.
      const double sway_v = p_.sway_lateral * std::cos(phase_) * 2.0 * k_pi * f;
      const double sway_w = -p_.sway_yaw * std::sin(phase_) * 2.0 * k_pi * f;
      odometry_sample s;
      s.t = t_;
      s.vx = scale_ * vx_ + p_.odom_velocity_noise * rng_.normal();
      s.vy = scale_ * (vy_ + sway_v) + p_.odom_velocity_noise * rng_.normal();
      s.yaw_rate = w_ + sway_w + bias_ + p_.gyro_noise * rng_.normal();
      sink.on_sample(s);
    }
    return status::success();
  }

 private:
  planar_walker_params p_;
  pose2d base_;
  sim::rng rng_;
  double t_ = 0.0;
  double vx_ = 0.0, vy_ = 0.0, w_ = 0.0;
  double phase_ = 0.0;
  double scale_ = 1.0, bias_ = 0.0;
};

/// Parameters of `planar_fusion`.
struct planar_fusion_params {
  double velocity_noise = 0.06;          ///< m/s, per-sample 1 sigma assumed for the odometry
  double yaw_rate_noise = 0.03;          ///< rad/s, per-sample 1 sigma assumed for the gyro
  double visual_position_sigma = 0.012;  ///< m, assumed visual position noise
  double visual_yaw_sigma = 0.012;       ///< rad, assumed visual yaw noise
  double gate_chi2 = 16.27;              ///< 3-DoF chi-square gate (p = 0.999)
  int reanchor_after = 6;                ///< consecutive rejections before re-anchoring
};

/// The planar EKF localiser (see the file comment).
class planar_fusion {
 public:
  static constexpr std::size_t k_history = 128;  ///< 0.64 s at 200 Hz

  explicit planar_fusion(const planar_fusion_params& p = planar_fusion_params{}) noexcept : p_(p) {}

  bool initialised() const noexcept { return init_; }
  std::size_t rejected() const noexcept { return rejected_total_; }
  std::size_t reanchored() const noexcept { return reanchors_; }
  std::size_t too_old() const noexcept { return too_old_; }

  /// Propagates with one odometry sample (ignored before the first visual pose, and when not
  /// finite or not after the previous sample).
  void on_sample(const odometry_sample& s) noexcept {
    if (!std::isfinite(s.t) || !std::isfinite(s.vx) || !std::isfinite(s.vy) ||
        !std::isfinite(s.yaw_rate)) {
      return;
    }
    if (!init_) {
      last_t_ = s.t;
      return;
    }
    const double dt = s.t - last_t_;
    if (!(dt > 0.0)) return;
    last_t_ = s.t;
    entry& e = append();              // written in place (see `entry`)
    const entry& b = at(count_ - 2);  // the previous newest (count_ >= 2 once initialised)
    e.t = s.t;
    e.u = s;
    e.dt = dt;
    propagate(b.x, b.P, s, dt, e.x, e.P);
  }

  /// A visual pose (at its exposure time; it may be up to the history's span late).
  void on_visual(const sim::visual_pose_measurement& m) noexcept {
    if (!m.valid || !m.p.allFinite() || !m.q.coeffs().allFinite()) return;
    const pose2d z = planar_pose(m.p, m.q);
    if (!init_) {
      count_ = 0;
      entry& e = append();
      e.t = std::fmax(m.t_meas, last_t_);
      e.u = odometry_sample{};
      e.dt = 0.0;
      e.x = Eigen::Vector3d(z.x, z.y, z.yaw);
      e.P = r_matrix();
      init_ = true;
      last_t_ = e.t;
      return;
    }
    // The newest history entry at or before the exposure.
    std::size_t j = count_;
    for (std::size_t i = count_; i-- > 0;) {
      if (at(i).t <= m.t_meas + 1e-9) {
        j = i;
        break;
      }
    }
    if (j == count_) {
      ++too_old_;
      return;
    }
    entry& e = at(j);
    Eigen::Vector3d innov(z.x - e.x.x(), z.y - e.x.y(), wrap_angle(z.yaw - e.x.z()));
    const Eigen::Matrix3d S = e.P + r_matrix();
    const Eigen::LDLT<Eigen::Matrix3d> ldlt(S);
    if (ldlt.info() != Eigen::Success) return;
    const double d2 = innov.dot(ldlt.solve(innov));
    if (!(d2 <= p_.gate_chi2)) {
      ++rejected_total_;
      if (++consecutive_rejections_ < p_.reanchor_after) return;
      // The visual map jumped: accept it, with the uncertainty of a fresh start.
      ++reanchors_;
      e.P += r_matrix() * 4.0 + innov.cwiseAbs2().asDiagonal().toDenseMatrix();
    }
    consecutive_rejections_ = 0;
    const Eigen::Matrix3d S2 = e.P + r_matrix();
    const Eigen::LDLT<Eigen::Matrix3d> ldlt2(S2);
    // K = P S^-1 (P and S symmetric): K^T = S^-1 P, solved a column at a time (a matrix
    // right-hand side makes GCC 12 warn falsely inside Eigen's AVX-512 blocked solver).
    Eigen::Matrix3d Kt;
    for (int col = 0; col < 3; ++col) {
      const Eigen::Vector3d rhs = e.P.col(col);
      Kt.col(col) = ldlt2.solve(rhs);
    }
    const Eigen::Matrix3d K = Kt.transpose();
    e.x += K * innov;
    e.x.z() = wrap_angle(e.x.z());
    const Eigen::Matrix3d IK = Eigen::Matrix3d::Identity() - K;
    e.P = IK * e.P * IK.transpose() + K * r_matrix() * K.transpose();  // Joseph form
    e.P = 0.5 * (e.P + e.P.transpose());
    for (std::size_t i = j + 1; i < count_; ++i) {  // re-propagate to now
      entry& n = at(i);
      const entry& b = at(i - 1);
      propagate(b.x, b.P, n.u, n.dt, n.x, n.P);
    }
  }

  /// The newest estimate (at the last sample's time).
  bool estimate(double /*t*/, pose2d& out) const noexcept {
    if (!init_) return false;
    const entry& e = newest();
    out.x = e.x.x();
    out.y = e.x.y();
    out.yaw = e.x.z();
    return true;
  }

 private:
  // History entries are written in place and have no Eigen default member initialisers:
  // copying such structs trips a false -Wmaybe-uninitialized in GCC 12's AVX-512 intrinsics.
  struct entry {
    double t;
    odometry_sample u;
    double dt;
    Eigen::Vector3d x;
    Eigen::Matrix3d P;
  };

  Eigen::Matrix3d r_matrix() const noexcept {
    Eigen::Matrix3d R = Eigen::Matrix3d::Zero();
    R(0, 0) = R(1, 1) = p_.visual_position_sigma * p_.visual_position_sigma;
    R(2, 2) = p_.visual_yaw_sigma * p_.visual_yaw_sigma;
    return R;
  }

  void propagate(const Eigen::Vector3d& x, const Eigen::Matrix3d& P, const odometry_sample& u,
                 double dt, Eigen::Vector3d& xo, Eigen::Matrix3d& Po) const noexcept {
    const double c = std::cos(x.z()), s = std::sin(x.z());
    xo = x;
    xo.x() += (c * u.vx - s * u.vy) * dt;
    xo.y() += (s * u.vx + c * u.vy) * dt;
    xo.z() = wrap_angle(x.z() + u.yaw_rate * dt);
    Eigen::Matrix3d F = Eigen::Matrix3d::Identity();
    F(0, 2) = -(s * u.vx + c * u.vy) * dt;
    F(1, 2) = (c * u.vx - s * u.vy) * dt;
    Eigen::Matrix3d B = Eigen::Matrix3d::Zero();
    B(0, 0) = c;
    B(0, 1) = -s;
    B(1, 0) = s;
    B(1, 1) = c;
    B(2, 2) = 1.0;
    const double qv = p_.velocity_noise * p_.velocity_noise * dt * dt;
    const double qw = p_.yaw_rate_noise * p_.yaw_rate_noise * dt * dt;
    const Eigen::Vector3d qd(qv, qv, qw);
    Po = F * P * F.transpose() + B * qd.asDiagonal() * B.transpose();
  }

  entry& at(std::size_t i) noexcept { return ring_[(head_ + i) % k_history]; }
  const entry& at(std::size_t i) const noexcept { return ring_[(head_ + i) % k_history]; }
  const entry& newest() const noexcept { return at(count_ - 1); }
  /// The slot after the newest entry (dropping the oldest when full); the caller fills it.
  entry& append() noexcept {
    if (count_ == k_history) {
      head_ = (head_ + 1) % k_history;
      --count_;
    }
    ++count_;
    return at(count_ - 1);
  }

  planar_fusion_params p_;
  entry ring_[k_history] = {};
  std::size_t head_ = 0, count_ = 0;
  double last_t_ = -std::numeric_limits<double>::infinity();
  bool init_ = false;
  int consecutive_rejections_ = 0;
  std::size_t rejected_total_ = 0, reanchors_ = 0, too_old_ = 0;
};

}  // namespace quadnav::sim::loop
