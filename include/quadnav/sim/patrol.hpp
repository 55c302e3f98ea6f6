/// @file
/// The Go1-like patrol simulator: a body walking a route (sim/smooth_route.hpp) with the trot's
/// oscillation on top (sim/gait.hpp), an IMU per the paper's eq. 13 (imu/imu_model.hpp) and the
/// stereo-SLAM-like visual pose stream (sim/visual_pose_model.hpp).
///
/// Motion (all analytic, C2 or better, so the IMU is exactly consistent with the ground truth):
/// - arc length s(t): the speed ramps up from rest with the quintic smoothstep over `ramp_time`,
///   then stays at `speed` (and ramps down to stop at the end of an open route);
/// - planar pose: position, heading, curvature of the path at s(t); world velocity v T and
///   acceleration a_t T + v^2 kappa N (T tangent, N left normal); yaw rate v kappa;
/// - gait: height, roll, pitch and lateral sway from `gait_params`, scaled by the envelope
///   e = v / speed (standing still: no oscillation), with analytic first and second derivatives;
/// - orientation world_R_body = Rz(yaw) Ry(pitch) Rx(roll); body rate from the Euler rates:
///   w = (roll' - yaw' sin(pitch), pitch' cos(roll) + yaw' cos(pitch) sin(roll),
///        -pitch' sin(roll) + yaw' cos(pitch) cos(roll)).
/// The IMU frame is the body frame (SEROW's Go1 configuration has R_base_to_gyro = I).
///
/// IMU (eq. 13): a_m = body_R_world (a - g) + b_a + n_a, w_m = w + b_w + n_w, g = (0, 0, -9.81);
/// biases start at a random turn-on value and follow random walks; densities are continuous-time
/// (Kalibr units). Defaults: the Go1 (docs/simulator.md explains the reading of SEROW's config).
///
/// Random draws use sim::rng (bit-reproducible per seed); the IMU, the turn-on biases and the
/// visual model have separate streams. `body_state_at` does not allocate; `simulate_patrol`
/// allocates its outputs.
#pragma once

#include <cmath>
#include <cstdint>
#include <limits>
#include <vector>

#include <Eigen/Core>
#include <Eigen/Geometry>

#include "quadnav/core/status.hpp"
#include "quadnav/imu/imu_model.hpp"
#include "quadnav/metrics/trajectory_io.hpp"
#include "quadnav/sim/gait.hpp"
#include "quadnav/sim/random.hpp"
#include "quadnav/sim/smooth_route.hpp"
#include "quadnav/sim/visual_pose_model.hpp"

namespace quadnav::sim {

/// The full kinematic state of the body at one instant.
struct body_state {
  double t = 0.0;
  Eigen::Vector3d p = Eigen::Vector3d::Zero();            ///< world position [m]
  Eigen::Vector3d v = Eigen::Vector3d::Zero();            ///< world velocity [m/s]
  Eigen::Vector3d a = Eigen::Vector3d::Zero();            ///< world acceleration [m/s^2]
  Eigen::Quaterniond q = Eigen::Quaterniond::Identity();  ///< world_R_body
  Eigen::Vector3d omega = Eigen::Vector3d::Zero();        ///< body angular rate [rad/s]
  double gait_phase = 0.0;                                ///< stride phase [rad]

  /// world_T_body as a rigid transform (what the renderer's cameras take).
  Eigen::Isometry3d world_T_body() const noexcept {
    Eigen::Isometry3d T = Eigen::Isometry3d::Identity();
    T.linear() = q.toRotationMatrix();
    T.translation() = p;
    return T;
  }
};

/// Go1-class IMU noise: SEROW's per-sample covariances (imu_rate 500 Hz) read as densities
/// sigma_c = sqrt(cov / 500 Hz). See docs/simulator.md.
inline imu::noise_densities<double> go1_imu_noise() noexcept {
  imu::noise_densities<double> d;
  d.gyro_noise_density = std::sqrt(1e-3 / 500.0);   // 1.41e-3 rad/s/sqrt(Hz)
  d.accel_noise_density = std::sqrt(1e-2 / 500.0);  // 4.47e-3 m/s^2/sqrt(Hz)
  d.gyro_random_walk = std::sqrt(1e-5 / 500.0);     // 1.41e-4 rad/s^2/sqrt(Hz)
  d.accel_random_walk = std::sqrt(1e-4 / 500.0);    // 4.47e-4 m/s^3/sqrt(Hz)
  return d;
}

struct patrol_config {
  // route and motion
  std::vector<Eigen::Vector2d> route = square_route(3.0);
  bool closed = true;
  double speed = 0.4;         ///< m/s, walking speed on the route
  double turn_radius = 0.4;   ///< m, smallest radius of the corner turns
  double ramp_time = 2.0;     ///< s, from standing to walking speed
  double body_height = 0.30;  ///< m, nominal height of the body (IMU) frame above the floor
  double duration = 120.0;    ///< s
  gait_params gait = gait_params::go1();
  // IMU
  double imu_rate = 400.0;  ///< Hz (the real Go1 log is at 400 Hz; 200-500 Hz are sensible)
  imu::noise_densities<double> imu_noise = go1_imu_noise();
  double gyro_bias_initial = 0.01;   ///< rad/s, 1 sigma per axis (SEROW's initial bias cov 1e-4)
  double accel_bias_initial = 0.01;  ///< m/s^2, 1 sigma per axis (idem)
  double gravity = 9.81;
  // camera
  double camera_rate = 20.0;  ///< Hz
  visual_pose_params visual{};
  Eigen::Vector3d body_p_camera = Eigen::Vector3d(0.25, 0.0, 0.08);  ///< camera in the body frame
};

/// Composes the 3-D body state from a planar base motion (position, heading and their
/// derivatives; `v`, `a` in the world frame) plus the gait offsets (height, roll, pitch, and
/// lateral sway along the base's left normal). Shared by the patrol and the closed-loop robot.
inline body_state compose_body_state(double t, const Eigen::Vector2d& p, double yaw,
                                     const Eigen::Vector2d& v, const Eigen::Vector2d& a,
                                     double yaw_rate, double yaw_acc, double base_height,
                                     const gait_offsets& g, double phase) noexcept {
  const double ch = std::cos(yaw), sh = std::sin(yaw);
  const Eigen::Vector3d tan(ch, sh, 0.0), nor(-sh, ch, 0.0);
  body_state out;
  out.t = t;
  out.gait_phase = phase;
  const double y = g.lateral.q, dy = g.lateral.dq, ddy = g.lateral.ddq;
  // d/dt N = -yaw' T, d/dt T = yaw' N
  out.p = Eigen::Vector3d(p.x(), p.y(), base_height + g.height.q) + y * nor;
  out.v = Eigen::Vector3d(v.x(), v.y(), g.height.dq) + dy * nor - y * yaw_rate * tan;
  out.a = Eigen::Vector3d(a.x(), a.y(), g.height.ddq) + ddy * nor - 2.0 * dy * yaw_rate * tan -
          y * yaw_acc * tan - y * yaw_rate * yaw_rate * nor;
  const double roll = g.roll.q, pitch = g.pitch.q;
  out.q = Eigen::Quaterniond(Eigen::AngleAxisd(yaw, Eigen::Vector3d::UnitZ()) *
                             Eigen::AngleAxisd(pitch, Eigen::Vector3d::UnitY()) *
                             Eigen::AngleAxisd(roll, Eigen::Vector3d::UnitX()));
  const double dr = g.roll.dq, dp = g.pitch.dq;
  const double cr = std::cos(roll), sr = std::sin(roll), cp = std::cos(pitch), sp = std::sin(pitch);
  out.omega = Eigen::Vector3d(dr - yaw_rate * sp, dp * cr + yaw_rate * cp * sr,
                              -dp * sr + yaw_rate * cp * cr);
  return out;
}

/// The analytic body motion of a patrol (no sensors). Construct with `make`.
class patrol_motion {
 public:
  static expected<patrol_motion> make(const patrol_config& c) {
    if (!(c.speed > 0.0) || !(c.ramp_time > 0.0) || !(c.duration > 0.0) ||
        !std::isfinite(c.speed) || !std::isfinite(c.duration)) {
      return status(errc::invalid_argument,
                    "patrol: speed, ramp time and duration must be positive");
    }
    auto r = smooth_route::make(c.route, c.closed, c.turn_radius);
    if (!r) return r.error();
    patrol_motion m;
    m.route_ = std::move(*r);
    m.speed_ = c.speed;
    m.ramp_ = c.ramp_time;
    m.height_ = c.body_height;
    m.gait_ = c.gait;
    m.stop_s_ = c.closed ? std::numeric_limits<double>::infinity() : m.route_.length();
    return m;
  }

  /// The body state at time t >= 0 (t = 0: standing at the start). No allocation.
  body_state state_at(double t) const noexcept {
    constexpr double k_two_pi = 6.283185307179586476925;
    double s = 0.0, v = 0.0, at = 0.0, jerk = 0.0;
    speed_profile(t, s, v, at, jerk);
    const path_point pp = route_.at(s);
    const double th = pp.heading;
    const Eigen::Vector2d tan(std::cos(th), std::sin(th)), nor(-std::sin(th), std::cos(th));
    const double yaw_rate = v * pp.curvature;
    const double yaw_acc = at * pp.curvature + v * v * pp.dcurvature;
    const double phase_rate = k_two_pi * gait_.stride_frequency;
    const double phase = phase_rate * t;
    const double e = v / speed_, de = at / speed_, dde = jerk / speed_;
    const gait_offsets g = evaluate_gait(gait_, phase, phase_rate, e, de, dde);
    return compose_body_state(t, pp.p, th, v * tan, at * tan + v * v * pp.curvature * nor, yaw_rate,
                              yaw_acc, height_, g, phase);
  }

  const smooth_route& route() const noexcept { return route_; }

 private:
  static double smooth(double x) noexcept { return x * x * x * (10.0 + x * (-15.0 + 6.0 * x)); }
  static double smooth_d(double x) noexcept { return 30.0 * x * x * (1.0 - x) * (1.0 - x); }
  static double smooth_dd(double x) noexcept { return 60.0 * x * (1.0 - x) * (1.0 - 2.0 * x); }
  static double smooth_int(double x) noexcept { return x * x * x * x * (2.5 + x * (-3.0 + x)); }

  /// s, v, a, jerk at time t: ramp up from rest; for an open route, ramp down to stop at its end.
  void speed_profile(double t, double& s, double& v, double& a, double& j) const noexcept {
    const double vm = speed_, tr = ramp_;
    const double ramp_len = 0.5 * vm * tr;  // distance covered by one ramp
    auto up = [&](double tt, double& s_, double& v_, double& a_, double& j_) {
      if (tt <= 0.0) {
        s_ = v_ = a_ = j_ = 0.0;
      } else if (tt < tr) {
        const double x = tt / tr;
        s_ = vm * tr * smooth_int(x);
        v_ = vm * smooth(x);
        a_ = vm * smooth_d(x) / tr;
        j_ = vm * smooth_dd(x) / (tr * tr);
      } else {
        s_ = ramp_len + vm * (tt - tr);
        v_ = vm;
        a_ = j_ = 0.0;
      }
    };
    up(t, s, v, a, j);
    if (std::isfinite(stop_s_)) {
      // time at which the ramp down must start so the body stops at stop_s_
      const double cruise = std::max(0.0, (stop_s_ - 2.0 * ramp_len) / vm);
      const double t_down = tr + cruise;
      if (t > t_down) {
        const double tt = t - t_down;
        double s2, v2, a2, j2;
        up(std::min(tt, tr), s2, v2, a2, j2);
        // mirror: distance lost relative to cruising
        const double s_cruise = ramp_len + vm * (t_down - tr);
        const double td = std::min(tt, tr);
        s = s_cruise + vm * td - s2;
        v = vm - v2;
        a = -a2;
        j = -j2;
        if (tt >= tr) {
          s = s_cruise + vm * tr - ramp_len;
          v = a = j = 0.0;
        }
      }
    }
  }

  smooth_route route_;
  gait_params gait_;
  double speed_ = 0.4, ramp_ = 2.0, height_ = 0.3;
  double stop_s_ = 0.0;
};

/// The ideal (noise-free, bias-free) IMU readings of a body state (eq. 13 without noise).
inline void ideal_imu(const body_state& s, double gravity, Eigen::Vector3d& accel,
                      Eigen::Vector3d& gyro) noexcept {
  imu::eq13_ideal<double>(s.q.toRotationMatrix(), s.a, s.omega, imu::gravity_world<double>(gravity),
                          Eigen::Vector3d::Zero(), Eigen::Vector3d::Zero(), accel, gyro);
}

/// Eq. 13 sensor: turns body states sampled every `1 / rate` seconds into IMU samples with
/// turn-on biases, bias random walks and white noise. Own random streams of the seed; no
/// allocation.
class imu_simulator {
 public:
  imu_simulator(const imu::noise_densities<double>& noise, double rate, double gyro_bias_initial,
                double accel_bias_initial, double gravity, std::uint64_t seed) noexcept
      : dn_(noise.discretise(1.0 / rate)), gravity_(gravity), rng_(seed, 100) {
    rng bias_rng(seed, 101);
    for (int i = 0; i < 3; ++i) bg_[i] = gyro_bias_initial * bias_rng.normal();
    for (int i = 0; i < 3; ++i) ba_[i] = accel_bias_initial * bias_rng.normal();
  }

  /// The sample of state `s`; the biases walk one step before every sample but the first.
  imu::imu_sample<double> sample(const body_state& s) noexcept {
    if (started_) {
      for (int i = 0; i < 3; ++i) bg_[i] += dn_.gyro_bias_sigma * rng_.normal();
      for (int i = 0; i < 3; ++i) ba_[i] += dn_.accel_bias_sigma * rng_.normal();
    }
    started_ = true;
    Eigen::Vector3d acc, gyr;
    ideal_imu(s, gravity_, acc, gyr);
    imu::imu_sample<double> m;
    m.t_ns = std::llround(s.t * 1e9);
    for (int i = 0; i < 3; ++i) m.gyro[i] = gyr[i] + bg_[i] + dn_.gyro_sigma * rng_.normal();
    for (int i = 0; i < 3; ++i) m.accel[i] = acc[i] + ba_[i] + dn_.accel_sigma * rng_.normal();
    return m;
  }
  const Eigen::Vector3d& gyro_bias() const noexcept { return bg_; }
  const Eigen::Vector3d& accel_bias() const noexcept { return ba_; }

 private:
  imu::discrete_noise<double> dn_;
  double gravity_;
  rng rng_;
  Eigen::Vector3d bg_ = Eigen::Vector3d::Zero(), ba_ = Eigen::Vector3d::Zero();
  bool started_ = false;
};

/// Everything a patrol simulation produces.
struct patrol_data {
  metrics::trajectory ground_truth;             ///< at the IMU rate, with extras (v, true biases)
  std::vector<double> gait_phase;               ///< one per ground-truth pose
  std::vector<imu::imu_sample<double>> imu;     ///< at the IMU rate, same times as ground_truth
  std::vector<visual_pose_measurement> visual;  ///< at the camera rate (dark frames: valid false)
  std::vector<double> camera_height;            ///< camera z at each visual frame [m] (fig. 3)
};

/// Runs the patrol: samples the motion at the IMU rate from t = 0 to `duration`, corrupts the
/// IMU per eq. 13 and produces the visual stream at the camera rate (camera frames fall on IMU
/// sample times when imu_rate / camera_rate is an integer). Allocates the outputs.
inline expected<patrol_data> simulate_patrol(const patrol_config& c, std::uint64_t seed) {
  if (!(c.imu_rate >= 50.0 && c.imu_rate <= 2000.0))
    return status(errc::invalid_argument, "patrol: imu_rate must be in [50, 2000] Hz");
  if (!(c.camera_rate > 0.0 && c.camera_rate <= c.imu_rate))
    return status(errc::invalid_argument, "patrol: camera_rate must be in (0, imu_rate]");
  if (!c.imu_noise.valid())
    return status(errc::invalid_argument, "patrol: invalid IMU noise densities");
  auto motion = patrol_motion::make(c);
  if (!motion) return motion.error();
  patrol_data out;
  const auto n = static_cast<std::size_t>(std::floor(c.duration * c.imu_rate)) + 1;
  out.ground_truth.poses.reserve(n);
  out.ground_truth.extras.reserve(n);
  out.imu.reserve(n);
  out.gait_phase.reserve(n);

  imu_simulator sensor(c.imu_noise, c.imu_rate, c.gyro_bias_initial, c.accel_bias_initial,
                       c.gravity, seed);
  const double dt = 1.0 / c.imu_rate;
  visual_pose_model camera(c.visual, seed);
  const double cam_period = 1.0 / c.camera_rate;
  long long next_frame = 0;

  for (std::size_t k = 0; k < n; ++k) {
    const double t = static_cast<double>(k) * dt;
    const body_state s = motion->state_at(t);
    out.imu.push_back(sensor.sample(s));
    metrics::stamped_pose gt;
    gt.t = t;
    gt.p = s.p;
    gt.q = s.q;
    out.ground_truth.poses.push_back(gt);
    metrics::euroc_state_extra x;
    x.v = s.v;
    x.bw = sensor.gyro_bias();
    x.ba = sensor.accel_bias();
    out.ground_truth.extras.push_back(x);
    out.gait_phase.push_back(s.gait_phase);

    if (t + 1e-9 >= static_cast<double>(next_frame) * cam_period) {
      visual_pose_measurement vm;
      QUADNAV_TRY(camera.measure(gt, s.gait_phase, vm));
      out.visual.push_back(vm);
      out.camera_height.push_back((s.p + s.q * c.body_p_camera).z());
      ++next_frame;
    }
  }
  return out;
}

}  // namespace quadnav::sim
