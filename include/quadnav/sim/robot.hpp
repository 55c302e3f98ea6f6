/// @file
/// A closed-loop Go1-like robot: a body kinematic model stepped by (vx, vy, yaw_rate) commands,
/// with the measured trot oscillation on top and the eq. 13 IMU, for controllers and fusion
/// filters that close the loop in simulation (sim/loop/closed_loop.hpp's Plant concept).
///
///     sim::robot bot(sim::robot_params{}, seed);             // standing at (0, 0), yaw 0
///     struct imu_sink { void on_sample(const imu::imu_sample<double>& s) { ... } } sink;
///     body_command u{0.4, 0.0, 0.2};                          // any type with vx, vy, yaw_rate
///     bot.advance(u, 0.05, sink);                             // 50 ms: 20 IMU samples at 400 Hz
///     metrics::stamped_pose truth = bot.truth();              // world_T_body now
///     double phase = bot.gait_phase();                        // for sim::visual_pose_model
///
/// Model: each of the body-frame velocities vx, vy and the yaw rate follows its command through
/// a critically damped second-order response with time constant `response_time` (a legged
/// robot's locomotion controller does not track velocity steps instantly; this keeps the
/// acceleration continuous), integrated exactly for the piecewise-constant command. The planar
/// pose integrates the world velocity R(yaw) (vx, vy) with RK4 at the IMU rate; the acceleration
/// is R(yaw) (dvx - r vy, dvy + r vx). The gait envelope (0 standing, 1 walking) follows the
/// same second-order response towards 1 while the command moves the robot and 0 otherwise, so
/// the oscillation fades in and out smoothly. The 3-D state is composed as in the patrol
/// (sim/patrol.hpp: height, roll, pitch, lateral sway; IMU frame = body frame).
///
/// `advance` never allocates; bad input (non-finite command, dt <= 0 or > 10 s) is refused with
/// the state unchanged.
#pragma once

#include <cmath>
#include <cstdint>

#include <Eigen/Core>
#include <Eigen/Geometry>

#include "quadnav/core/status.hpp"
#include "quadnav/imu/imu_model.hpp"
#include "quadnav/metrics/trajectory_io.hpp"
#include "quadnav/sim/gait.hpp"
#include "quadnav/sim/patrol.hpp"

namespace quadnav::sim {

struct robot_params {
  double response_time = 0.15;  ///< s, 1 / natural frequency of the velocity response
  double body_height = 0.30;    ///< m
  gait_params gait = gait_params::go1();
  double walking_threshold = 0.02;  ///< m/s or rad/s: a command above it makes the robot trot
  double imu_rate = 400.0;          ///< Hz
  imu::noise_densities<double> imu_noise = go1_imu_noise();
  double gyro_bias_initial = 0.01;   ///< rad/s, 1 sigma
  double accel_bias_initial = 0.01;  ///< m/s^2, 1 sigma
  double gravity = 9.81;
  double x0 = 0.0, y0 = 0.0, yaw0 = 0.0;  ///< start pose
};

class robot {
 public:
  robot(const robot_params& p, std::uint64_t seed) noexcept
      : p_(p),
        imu_(p.imu_noise, p.imu_rate, p.gyro_bias_initial, p.accel_bias_initial, p.gravity, seed) {
    pos_ = Eigen::Vector2d(p.x0, p.y0);
    yaw_ = p.yaw0;
    state_ = compose(0.0);
  }

  double time() const noexcept { return t_; }
  /// The full 3-D state now (position, velocity, acceleration, orientation, body rate).
  const body_state& state() const noexcept { return state_; }
  /// world_T_body now.
  metrics::stamped_pose truth() const noexcept {
    metrics::stamped_pose s;
    s.t = t_;
    s.p = state_.p;
    s.q = state_.q;
    return s;
  }
  double gait_phase() const noexcept { return state_.gait_phase; }
  /// The IMU's current (true) biases.
  const Eigen::Vector3d& gyro_bias() const noexcept { return imu_.gyro_bias(); }
  const Eigen::Vector3d& accel_bias() const noexcept { return imu_.accel_bias(); }

  /// Walks `dt` seconds under command `u` (any type with members vx, vy, yaw_rate: m/s, m/s,
  /// rad/s, body frame), calling `sink.on_sample(const imu::imu_sample<double>&)` for every IMU
  /// sample that falls in (t, t + dt]. Errors: `not_finite` (command), `invalid_argument` (dt).
  template <class Command, class Sink>
  status advance(const Command& u, double dt, Sink& sink) noexcept {
    const double cmd[3] = {static_cast<double>(u.vx), static_cast<double>(u.vy),
                           static_cast<double>(u.yaw_rate)};
    for (double c : cmd)
      if (!std::isfinite(c)) return status(errc::not_finite, "robot: the command is not finite");
    if (!(dt > 0.0) || !(dt <= 10.0))
      return status(errc::invalid_argument, "robot: dt must be in (0, 10] s");
    for (int i = 0; i < 3; ++i) cmd_[i] = cmd[i];
    const bool walking = std::abs(cmd[0]) > p_.walking_threshold ||
                         std::abs(cmd[1]) > p_.walking_threshold ||
                         std::abs(cmd[2]) > p_.walking_threshold;
    cmd_[3] = walking ? 1.0 : 0.0;
    const double t_end = t_ + dt;
    const double period = 1.0 / p_.imu_rate;
    while (true) {
      const double t_next = static_cast<double>(next_sample_) * period;
      if (t_next > t_end + 1e-12) break;
      step_to(t_next);
      sink.on_sample(imu_.sample(state_));
      ++next_sample_;
    }
    step_to(t_end);
    return status::success();
  }

 private:
  /// Critically damped response of channel i over h seconds towards cmd_[i] (exact).
  void channel_step(int i, double h) noexcept {
    const double w = 1.0 / p_.response_time;
    const double y0 = x_[i] - cmd_[i], dy0 = dx_[i];
    const double b = dy0 + w * y0;
    const double e = std::exp(-w * h);
    x_[i] = cmd_[i] + (y0 + b * h) * e;
    dx_[i] = (b - w * (y0 + b * h)) * e;
  }
  double channel_acc(int i) const noexcept {
    const double w = 1.0 / p_.response_time;
    return w * w * (cmd_[i] - x_[i]) - 2.0 * w * dx_[i];
  }

  /// Advances the planar pose and the channels to time t (RK4 on the pose, exact channels).
  void step_to(double t) noexcept {
    double h = t - t_;
    if (h <= 0.0) return;
    const double period = 1.0 / p_.imu_rate;
    while (h > 0.0) {
      const double hs = h > period ? period : h;
      // channel values at the RK4 nodes (0, hs/2, hs), evaluated exactly
      double xs[3][4], dxs[3][4];
      const double save_x[4] = {x_[0], x_[1], x_[2], x_[3]};
      const double save_dx[4] = {dx_[0], dx_[1], dx_[2], dx_[3]};
      const double nodes[3] = {0.0, 0.5 * hs, hs};
      for (int n = 0; n < 3; ++n) {
        for (int i = 0; i < 4; ++i) {
          x_[i] = save_x[i];
          dx_[i] = save_dx[i];
          channel_step(i, nodes[n]);
          xs[n][i] = x_[i];
          dxs[n][i] = dx_[i];
        }
      }
      auto deriv = [&](int n, double yaw, Eigen::Vector2d& dp) {
        const double c = std::cos(yaw), s = std::sin(yaw);
        dp = Eigen::Vector2d(c * xs[n][0] - s * xs[n][1], s * xs[n][0] + c * xs[n][1]);
        return xs[n][2];
      };
      Eigen::Vector2d k1, k2, k3, k4;
      const double y1 = deriv(0, yaw_, k1);
      const double y2 = deriv(1, yaw_ + 0.5 * hs * y1, k2);
      const double y3 = deriv(1, yaw_ + 0.5 * hs * y2, k3);
      const double y4 = deriv(2, yaw_ + hs * y3, k4);
      pos_ += hs / 6.0 * (k1 + 2.0 * k2 + 2.0 * k3 + k4);
      // the yaw rate is a known function of time: Simpson's rule is exact enough (and RK4's)
      yaw_ += hs / 6.0 * (y1 + 2.0 * y2 + 2.0 * y3 + y4);
      for (int i = 0; i < 4; ++i) {
        x_[i] = xs[2][i];
        dx_[i] = dxs[2][i];
      }
      t_ += hs;
      h -= hs;
    }
    t_ = t;
    state_ = compose(t_);
  }

  body_state compose(double t) const noexcept {
    constexpr double k_two_pi = 6.283185307179586476925;
    const double c = std::cos(yaw_), s = std::sin(yaw_);
    const double vx = x_[0], vy = x_[1], r = x_[2];
    const double ax = dx_[0] - r * vy, ay = dx_[1] + r * vx;
    const Eigen::Vector2d v(c * vx - s * vy, s * vx + c * vy);
    const Eigen::Vector2d a(c * ax - s * ay, s * ax + c * ay);
    const double phase_rate = k_two_pi * p_.gait.stride_frequency;
    const double phase = phase_rate * t;
    const gait_offsets g = evaluate_gait(p_.gait, phase, phase_rate, x_[3], dx_[3], channel_acc(3));
    return compose_body_state(t, pos_, yaw_, v, a, r, dx_[2], p_.body_height, g, phase);
  }

  robot_params p_;
  imu_simulator imu_;
  double t_ = 0.0;
  Eigen::Vector2d pos_ = Eigen::Vector2d::Zero();
  double yaw_ = 0.0;
  // channels: vx, vy, yaw rate, gait envelope (value and rate)
  double x_[4] = {0, 0, 0, 0};
  double dx_[4] = {0, 0, 0, 0};
  double cmd_[4] = {0, 0, 0, 0};
  body_state state_{};
  long long next_sample_ = 0;
};

}  // namespace quadnav::sim
