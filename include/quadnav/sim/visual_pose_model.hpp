/// @file
/// A stereo-SLAM-like visual pose error model: turns ground-truth poses into the pose stream a
/// stereo ORB-SLAM would publish, with arrival times.
///
/// Error terms (each stated and justified in docs/simulator.md; all can be switched off by a
/// zero parameter):
/// 1. white noise on position and rotation (per-frame feature noise);
/// 2. slow drift: an Ornstein-Uhlenbeck (mean-reverting) random walk on position, yaw and tilt;
///    with `drift_time_constant = 0` a pure random walk (visual odometry without a map);
/// 3. latency: the measurement taken at t_meas arrives at t_meas + latency (+ jitter), in order;
/// 4. vibration-correlated jitter: an error locked to the body's gait phase (motion blur and
///    rolling shutter at the trot's foot strikes), only when a phase is given;
/// 5. rare gross outliers (wrong relocalisation, a mismatched frame);
/// 6. dropouts: dark stretches with no output, started at random (Poisson) or at given times;
/// 7. relocalisation jumps: when tracking resumes after a dropout, and at random moments, the
///    drift state steps to a new value (the map-based relocalisation lands elsewhere).
///
/// The measured pose is `world_T_body_meas = D * world_T_body_true * E` with D the drift (yaw and
/// tilt rotation, position offset) in the world frame and E the per-frame error (white,
/// vibration, outliers) in the body frame for rotation; the position error is added in the world
/// frame (white, outlier) and in the body frame (vibration).
///
/// Each term draws from its own random stream, a fixed number of draws per call, so a seed gives
/// the same realisation of one term whatever the others' settings. `measure` never allocates.
#pragma once

#include <cmath>
#include <cstdint>
#include <limits>
#include <vector>

#include <Eigen/Core>
#include <Eigen/Geometry>

#include "quadnav/core/static_vector.hpp"
#include "quadnav/core/status.hpp"
#include "quadnav/metrics/trajectory_io.hpp"
#include "quadnav/sim/random.hpp"

namespace quadnav::sim {

/// A time interval [begin, end) in seconds (a dark stretch).
struct time_interval {
  double begin = 0.0;
  double end = 0.0;
};

/// Parameters of the visual pose error model. Defaults: a stereo ORB-SLAM on a Go1 in a lit
/// room at 20 Hz (docs/simulator.md gives the reasons for each number).
struct visual_pose_params {
  // 1. white noise (per axis, 1 sigma)
  double position_noise = 0.003;   ///< m
  double rotation_noise = 0.0025;  ///< rad (0.14 deg)
  // 2. drift (Ornstein-Uhlenbeck; density in unit/sqrt(s), time constant in s, 0 = random walk)
  double drift_position_density = 0.003;  ///< m/sqrt(s), per axis
  double drift_yaw_density = 0.0006;      ///< rad/sqrt(s)
  double drift_tilt_density = 0.0002;     ///< rad/sqrt(s), roll and pitch
  double drift_time_constant = 60.0;      ///< s
  // 3. latency
  double latency = 0.060;         ///< s, mean delay from exposure to arrival
  double latency_jitter = 0.006;  ///< s, 1 sigma, truncated so the delay stays >= latency_min
  double latency_min = 0.020;     ///< s
  // 4. vibration-correlated jitter (amplitude of a term locked to the gait phase)
  double vibration_position = 0.002;  ///< m, body-frame amplitude
  double vibration_rotation = 0.002;  ///< rad, amplitude
  // 5. gross outliers
  double outlier_probability = 0.002;  ///< per frame
  double outlier_position = 0.15;      ///< m, 1 sigma per axis
  double outlier_rotation = 0.09;      ///< rad (5 deg), 1 sigma per axis
  // 6. dropouts
  double dropout_rate = 1.0 / 60.0;                 ///< random dark stretches started per second
  double dropout_duration = 2.0;                    ///< s
  static_vector<time_interval, 16> dark_intervals;  ///< explicit dark stretches (absolute time)
  // 7. relocalisation jumps
  double relocalisation_rate = 1.0 / 120.0;  ///< spontaneous jumps per second
  double relocalisation_position = 0.02;     ///< m, 1 sigma per axis of the jump
  double relocalisation_yaw = 0.01;          ///< rad, 1 sigma of the jump

  /// The slow parts scaled by `k` (`quadnav experiment --visual-drift K`, docs/fusion.md's
  /// sweep): the drift densities and the relocalisation jumps' sizes; their rate is kept.
  void scale_drift(double k) noexcept {
    drift_position_density *= k;
    drift_yaw_density *= k;
    drift_tilt_density *= k;
    relocalisation_position *= k;
    relocalisation_yaw *= k;
  }

  /// Every error term off: the stream equals the truth (with zero latency).
  static visual_pose_params perfect() noexcept {
    visual_pose_params p;
    p.position_noise = p.rotation_noise = 0.0;
    p.drift_position_density = p.drift_yaw_density = p.drift_tilt_density = 0.0;
    p.latency = p.latency_jitter = p.latency_min = 0.0;
    p.vibration_position = p.vibration_rotation = 0.0;
    p.outlier_probability = 0.0;
    p.dropout_rate = 0.0;
    p.relocalisation_rate = 0.0;
    return p;
  }
};

/// Flags of a measurement (what the model did to it; for analysis, not visible to a filter).
enum visual_flags : std::uint8_t {
  visual_flag_none = 0,
  visual_flag_outlier = 1,        ///< a gross outlier
  visual_flag_relocalised = 2,    ///< the drift jumped just before this frame
  visual_flag_after_dropout = 4,  ///< the first frame after a dark stretch
};

/// One output of the visual pipeline.
struct visual_pose_measurement {
  double t_meas = 0.0;     ///< exposure time of the frame [s]
  double t_arrival = 0.0;  ///< when the pose reaches the consumer [s] (>= t_meas, non-decreasing)
  Eigen::Vector3d p = Eigen::Vector3d::Zero();            ///< world position [m]
  Eigen::Quaterniond q = Eigen::Quaterniond::Identity();  ///< world_R_body
  bool valid = false;  ///< false in a dark stretch (no pose is published)
  std::uint8_t flags = visual_flag_none;
};

/// The model. Feed ground-truth poses in time order; each call gives the measurement of that
/// frame (or `valid == false` in a dropout).
class visual_pose_model {
 public:
  visual_pose_model(const visual_pose_params& params, std::uint64_t seed) noexcept
      : params_(params), seed_(seed) {
    reset();
  }

  /// Back to the state after construction (same seed: the same stream again).
  void reset() noexcept {
    for (int i = 0; i < k_streams; ++i) rng_[i].reseed(seed_, static_cast<std::uint64_t>(i));
    drift_p_.setZero();
    drift_yaw_ = drift_roll_ = drift_pitch_ = 0.0;
    last_t_ = std::numeric_limits<double>::quiet_NaN();
    last_arrival_ = -std::numeric_limits<double>::infinity();
    dropout_end_ = -std::numeric_limits<double>::infinity();
    was_dark_ = false;
    // Per-run phase lags of the vibration term (the camera's response to the gait).
    for (int i = 0; i < 6; ++i) vib_lag_[i] = 2.0 * k_pi * rng_[k_vibration].uniform();
  }

  const visual_pose_params& params() const noexcept { return params_; }

  /// Measures one frame. `vibration_phase` is the gait phase in radians (NaN when unknown: no
  /// vibration term). Errors: non-finite input (`not_finite`), a time not after the previous
  /// call (`out_of_order`); the model's state is then unchanged. Never allocates.
  status measure(const metrics::stamped_pose& truth, double vibration_phase,
                 visual_pose_measurement& out) noexcept {
    if (!std::isfinite(truth.t) || !truth.p.allFinite() || !truth.q.coeffs().allFinite()) {
      return status(errc::not_finite, "visual_pose_model: the ground-truth pose is not finite");
    }
    if (!std::isnan(last_t_) && !(truth.t > last_t_)) {
      return status(errc::out_of_order, "visual_pose_model: ground-truth times must increase");
    }
    const double dt = std::isnan(last_t_) ? 0.0 : truth.t - last_t_;
    last_t_ = truth.t;
    const visual_pose_params& k = params_;

    // Fixed draws per stream and call.
    Eigen::Vector3d n_p, n_r, n_dp, n_out_p, n_out_r, n_jump_p;
    for (int i = 0; i < 3; ++i) {
      n_p[i] = rng_[k_white].normal();
      n_r[i] = rng_[k_white].normal();
      n_dp[i] = rng_[k_drift].normal();
      n_out_p[i] = rng_[k_outlier].normal();
      n_out_r[i] = rng_[k_outlier].normal();
      n_jump_p[i] = rng_[k_reloc].normal();
    }
    const double n_dyaw = rng_[k_drift].normal();
    const double n_droll = rng_[k_drift].normal();
    const double n_dpitch = rng_[k_drift].normal();
    const double u_outlier = rng_[k_outlier].uniform();
    const double u_dropout = rng_[k_dropout].uniform();
    const double u_reloc = rng_[k_reloc].uniform();
    const double n_jump_yaw = rng_[k_reloc].normal();
    const double n_latency = rng_[k_latency].normal();

    // 2. drift: exact discretisation of the OU process (random walk when tau = 0).
    if (dt > 0.0) {
      const double tau = k.drift_time_constant;
      const double a = tau > 0.0 ? std::exp(-dt / tau) : 1.0;
      const double var_scale = tau > 0.0 ? 0.5 * tau * (1.0 - a * a) : dt;
      const double s = std::sqrt(var_scale);
      drift_p_ = a * drift_p_ + (k.drift_position_density * s) * n_dp;
      drift_yaw_ = a * drift_yaw_ + k.drift_yaw_density * s * n_dyaw;
      drift_roll_ = a * drift_roll_ + k.drift_tilt_density * s * n_droll;
      drift_pitch_ = a * drift_pitch_ + k.drift_tilt_density * s * n_dpitch;
    }

    // 6. dropouts
    bool dark = truth.t < dropout_end_;
    if (!dark && dt > 0.0 && k.dropout_rate > 0.0 &&
        u_dropout < 1.0 - std::exp(-k.dropout_rate * dt)) {
      dropout_end_ = truth.t + k.dropout_duration;
      dark = true;
    }
    for (const auto& iv : k.dark_intervals)
      if (truth.t >= iv.begin && truth.t < iv.end) dark = true;

    // 7. relocalisation: after a dark stretch, and spontaneously.
    std::uint8_t flags = visual_flag_none;
    const bool resumed = was_dark_ && !dark;
    const bool spontaneous = !dark && dt > 0.0 && k.relocalisation_rate > 0.0 &&
                             u_reloc < 1.0 - std::exp(-k.relocalisation_rate * dt);
    if (resumed || spontaneous) {
      drift_p_ += k.relocalisation_position * n_jump_p;
      drift_yaw_ += k.relocalisation_yaw * n_jump_yaw;
      if (k.relocalisation_position > 0.0 || k.relocalisation_yaw > 0.0)
        flags = static_cast<std::uint8_t>(flags | visual_flag_relocalised);
    }
    if (resumed) flags = static_cast<std::uint8_t>(flags | visual_flag_after_dropout);
    was_dark_ = dark;

    visual_pose_measurement m;
    m.t_meas = truth.t;
    if (dark) {
      m.valid = false;
      m.t_arrival = truth.t;
      m.p = truth.p;
      m.q = truth.q;
      out = m;
      return status::success();
    }

    // 1 + 4 + 5: per-frame errors.
    Eigen::Vector3d e_p = k.position_noise * n_p;
    Eigen::Vector3d e_r = k.rotation_noise * n_r;
    const Eigen::Quaterniond q_true = truth.q.normalized();
    if (std::isfinite(vibration_phase)) {
      Eigen::Vector3d vp, vr;
      for (int i = 0; i < 3; ++i) {
        vp[i] = std::sin(vibration_phase + vib_lag_[i]);
        vr[i] = std::sin(vibration_phase + vib_lag_[3 + i]);
      }
      e_p += q_true * (k.vibration_position * vp);
      e_r += k.vibration_rotation * vr;
    }
    if (u_outlier < k.outlier_probability) {
      e_p += k.outlier_position * n_out_p;
      e_r += k.outlier_rotation * n_out_r;
      flags = static_cast<std::uint8_t>(flags | visual_flag_outlier);
    }
    const Eigen::Quaterniond d_rot =
        Eigen::Quaterniond(Eigen::AngleAxisd(drift_yaw_, Eigen::Vector3d::UnitZ())) *
        Eigen::Quaterniond(Eigen::AngleAxisd(drift_pitch_, Eigen::Vector3d::UnitY())) *
        Eigen::Quaterniond(Eigen::AngleAxisd(drift_roll_, Eigen::Vector3d::UnitX()));
    m.p = truth.p + drift_p_ + e_p;
    m.q = (d_rot * q_true * exp_so3(e_r)).normalized();
    m.valid = true;
    m.flags = flags;

    // 3. latency (arrivals stay in order).
    double delay = k.latency + k.latency_jitter * n_latency;
    if (delay < k.latency_min) delay = k.latency_min;
    m.t_arrival = truth.t + delay;
    if (m.t_arrival < last_arrival_) m.t_arrival = last_arrival_;
    last_arrival_ = m.t_arrival;
    out = m;
    return status::success();
  }

  /// The current drift position offset (for tests and analysis).
  const Eigen::Vector3d& drift_position() const noexcept { return drift_p_; }

 private:
  static constexpr double k_pi = 3.14159265358979323846;
  enum stream : int {
    k_white,
    k_drift,
    k_latency,
    k_vibration,
    k_outlier,
    k_dropout,
    k_reloc,
    k_streams
  };

  static Eigen::Quaterniond exp_so3(const Eigen::Vector3d& w) noexcept {
    const double angle = w.norm();
    if (angle < 1e-12)
      return Eigen::Quaterniond(1.0, 0.5 * w.x(), 0.5 * w.y(), 0.5 * w.z()).normalized();
    return Eigen::Quaterniond(Eigen::AngleAxisd(angle, w / angle));
  }

  visual_pose_params params_;
  std::uint64_t seed_;
  rng rng_[k_streams];
  Eigen::Vector3d drift_p_ = Eigen::Vector3d::Zero();
  double drift_yaw_ = 0.0, drift_roll_ = 0.0, drift_pitch_ = 0.0;
  double last_t_ = 0.0, last_arrival_ = 0.0, dropout_end_ = 0.0;
  double vib_lag_[6] = {};
  bool was_dark_ = false;
};

/// Runs the model over a ground-truth trajectory at `rate_hz` (the first ground-truth sample at
/// or after each tick t0 + k / rate_hz is measured; `rate_hz <= 0` measures every sample).
/// `phases`, when not null, holds one gait phase per ground-truth pose. Returns every frame,
/// dark ones with `valid == false`. Allocates the output (not a per-frame path).
inline expected<std::vector<visual_pose_measurement>> simulate_visual_poses(
    const metrics::trajectory& truth, const visual_pose_params& params, std::uint64_t seed,
    double rate_hz, const std::vector<double>* phases = nullptr) {
  if (truth.empty()) return status(errc::empty_input, "simulate_visual_poses: no ground truth");
  if (phases != nullptr && phases->size() != truth.size()) {
    return status(errc::bad_size, "simulate_visual_poses: one phase per ground-truth pose needed");
  }
  visual_pose_model model(params, seed);
  std::vector<visual_pose_measurement> out;
  const double period = rate_hz > 0.0 ? 1.0 / rate_hz : 0.0;
  const double t0 = truth.poses.front().t;
  double next_tick = t0;
  long long tick = 0;
  for (std::size_t i = 0; i < truth.size(); ++i) {
    const auto& s = truth.poses[i];
    if (period > 0.0 && s.t < next_tick - 1e-9) continue;
    visual_pose_measurement m;
    const double phase =
        phases != nullptr ? (*phases)[i] : std::numeric_limits<double>::quiet_NaN();
    const status st = model.measure(s, phase, m);
    if (!st.ok()) return st;
    out.push_back(m);
    if (period > 0.0) {
      while (next_tick <= s.t + 1e-9) next_tick = t0 + static_cast<double>(++tick) * period;
    }
  }
  return out;
}

}  // namespace quadnav::sim
