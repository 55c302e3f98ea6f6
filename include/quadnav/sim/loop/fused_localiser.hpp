/// @file
/// The closed loop's fused localiser: quadnav's 15-state error-state EKF (fusion/eskf.hpp) fed
/// by the robot's IMU samples (sim/robot.hpp, eq. 13) and by the stereo-SLAM-like visual poses
/// at their exposure time. It satisfies the localiser concept of sim/loop/closed_loop.hpp.
///
///     sim::loop::eskf_localiser_params p;
///     p.filter.imu = sim::go1_imu_noise();                  // the densities the filter assumes
///     auto loc = std::make_unique<sim::loop::eskf_localiser<>>(p);   // ~0.5 MB: keep it off the stack
///     sim::loop::run_closed_loop(go1, *loc, camera, tracker, cfg, result);
///
/// Start-up: while the robot has no estimate the closed loop keeps it standing, so the IMU
/// samples form a still window. At the first valid pose after `still_seconds` the filter
/// starts at that pose (position and orientation from vision, velocity zero) with the gyro bias
/// from the window's mean (fusion::initialize_static; if the window is too short or not still the
/// bias starts at zero with a wider prior). The visual map frame is the world frame (the anchor is
/// the identity), so the estimate is in the route's frame. Later re-anchoring by the filter (a
/// map reset) is undone in `estimate`: the pose is reported as map_T_imu.
///
/// Samples and poses the filter refuses (out of order, not finite, too old, ...) are counted and
/// otherwise ignored; the filter's state is then unchanged (fusion/eskf.hpp's contract). An IMU
/// gap longer than the filter's `max_imu_gap` is bridged explicitly and counted.
///
/// No allocation after construction; never throws.
#pragma once

#include <cmath>
#include <cstddef>
#include <cstdint>
#include <type_traits>
#include <utility>

#include <Eigen/Cholesky>
#include <Eigen/Core>
#include <Eigen/Geometry>

#include "quadnav/sim/loop/closed_loop.hpp"
#include "quadnav/control/pure_pursuit.hpp"
#include "quadnav/core/span.hpp"
#include "quadnav/fusion/eskf.hpp"
#include "quadnav/imu/imu_model.hpp"
#include "quadnav/sim/visual_pose_model.hpp"

namespace quadnav::sim::loop {

/// fusion::eskf_params with the zero-velocity recovery on (after 3 gated-out updates).
inline fusion::eskf_params<double> stand_aware_filter_params() noexcept {
  fusion::eskf_params<double> p;
  p.zero_velocity_recover_after = 3;
  return p;
}

/// Settings of `eskf_localiser`.
struct eskf_localiser_params {
  /// The filter's own settings (IMU densities, visual noise, gate, ...). `imu_T_cam` is the
  /// transform from the frame the visual poses describe to the IMU frame (identity for
  /// sim::robot, whose visual poses are of the body = IMU frame). The defaults are
  /// fusion::eskf_params' but for `zero_velocity_recover_after` = 3: `on_stand` is called on a
  /// COMMANDED stand, so three gated-out zero-velocity updates in a row mean the filter's
  /// velocity is wrong, not that the robot moves (fusion::eskf_params).
  fusion::eskf_params<double> filter = stand_aware_filter_params();
  /// Prior 1-sigma of the initial state: position, velocity, attitude, accel bias, gyro bias
  /// (the gyro-bias prior is used as is only when the still window fails).
  double prior_position = 0.01;          ///< m
  double prior_velocity = 0.02;          ///< m/s (the robot stands still at the start)
  double prior_attitude = 0.01;          ///< rad
  double prior_accel_bias = 0.05;        ///< m/s^2
  double prior_gyro_bias = 0.02;         ///< rad/s, without a still window
  double prior_gyro_bias_still = 0.002;  ///< rad/s, after a still window
  /// The filter starts at the first visual pose once the still window spans this long
  /// (poses before are ignored: the robot keeps standing without an estimate).
  double still_seconds = 0.5;  ///< s, at most k_window samples are kept
  /// 1-sigma of the zero-velocity pseudo-measurement `on_stand` applies (m/s): a legged robot
  /// standing on four feet moves its IMU by at most millimetres per second (the body settles
  /// and sways a little); 2 cm/s leaves room for the last of the stop.
  double zero_velocity_sigma = 0.02;
};

/// True when Filter has push_pose(t_ns, q, p, 6x6 covariance) (fusion::eskf's per-pose R).
template <class Filter, class = void>
struct detail_has_cov_push : std::false_type {};
template <class Filter>
struct detail_has_cov_push<Filter, std::void_t<decltype(std::declval<Filter&>().push_pose(
                                       std::int64_t{}, std::declval<const Eigen::Quaterniond&>(),
                                       std::declval<const Eigen::Vector3d&>(),
                                       std::declval<const Eigen::Matrix<double, 6, 6>&>()))>>
    : std::true_type {};

/// True when Filter has push_zero_velocity(t_ns, sigma) (fusion::eskf's zero-velocity update).
template <class Filter, class = void>
struct detail_has_zero_velocity : std::false_type {};
template <class Filter>
struct detail_has_zero_velocity<
    Filter,
    std::void_t<decltype(std::declval<Filter&>().push_zero_velocity(std::int64_t{}, double{}))>>
    : std::true_type {};

/// The fused localiser (see the file comment). @tparam History the filter's event history
/// (IMU samples + poses); it must span the visual latency: 256 events = 0.6 s at 400 Hz.
template <std::size_t History = 256>
class eskf_localiser {
 public:
  using filter_type = fusion::eskf<double, History>;
  using sample_type = imu::imu_sample<double>;
  static constexpr std::size_t k_window = 256;  ///< still-window capacity (samples)

  /// Precondition (QUADNAV_ENSURE inside the filter): `p.filter` is valid.
  explicit eskf_localiser(const eskf_localiser_params& p = eskf_localiser_params{}) noexcept
      : p_(p), filter_(p.filter) {}

  /// Counters of what was refused or bridged.
  struct counters {
    std::size_t imu_refused = 0;         ///< IMU samples the filter refused
    std::size_t imu_bridged = 0;         ///< gaps bridged explicitly
    std::size_t poses_refused = 0;       ///< poses refused with an error (gated-out ones are not)
    std::size_t poses_before_start = 0;  ///< poses exposed before the filter started
    std::size_t poses_with_covariance = 0;  ///< poses the filter took with their own R
    std::size_t covariances_refused = 0;    ///< per-pose covariances the filter refused
    std::size_t zero_velocity_updates = 0;  ///< zero-velocity updates the filter applied
    std::size_t zero_velocity_gated = 0;    ///< ... it gated out (it saw the robot moving)
    std::size_t zero_velocity_refused = 0;  ///< ... it refused with an error (last_refusal)
    bool still_start = false;               ///< the gyro bias came from a still window
    status last_refusal{};                  ///< why the last sample or pose was refused
  };

  /// Feeds one IMU sample (from the plant).
  void on_sample(const sample_type& s) noexcept {
    if (!filter_.initialized()) {
      if (!s.finite() || (window_size_ > 0 && s.t_ns <= window_[window_size_ - 1].t_ns)) {
        ++counters_.imu_refused;
        return;
      }
      if (window_size_ == k_window) {  // keep the newest samples (rare: a long wait)
        for (std::size_t i = 1; i < k_window; ++i) window_[i - 1] = window_[i];
        --window_size_;
      }
      window_[window_size_++] = s;
      return;
    }
    status st = filter_.push_imu(s);
    if (st == errc::time_gap) {
      st = filter_.bridge_gap(s);
      if (st.ok()) ++counters_.imu_bridged;
    }
    if (!st.ok()) {
      ++counters_.imu_refused;
      counters_.last_refusal = st;
    }
  }

  /// Feeds one arrived visual pose (valid == false is ignored).
  void on_visual(const sim::visual_pose_measurement& m) noexcept { deliver(m, nullptr); }

  /// Feeds one arrived visual pose with its own 6x6 covariance `cov` (rows 0-2 the position in
  /// the map = route frame [m^2], rows 3-5 a local, body-frame rotation error [rad^2]: the
  /// order and frames of fusion::eskf's covariance overload of push_pose). The filter uses it
  /// as R for this update when it has that overload (`has_pose_covariance`); otherwise, and
  /// for the filter's start, the configured pose sigmas are used. A covariance the filter
  /// refuses (not finite, not positive definite) is counted and the pose is pushed with the
  /// configured sigmas instead. No allocation.
  void on_visual(const sim::visual_pose_measurement& m,
                 const Eigen::Matrix<double, 6, 6>& cov) noexcept {
    deliver(m, &cov);
  }

  /// True when the filter takes a per-pose covariance (fusion::eskf's overload exists).
  static constexpr bool has_pose_covariance = detail_has_cov_push<filter_type>::value;
  /// True when the filter has a zero-velocity update (fusion::eskf::push_zero_velocity).
  static constexpr bool has_zero_velocity = detail_has_zero_velocity<filter_type>::value;

  /// The controller says the robot stands (it has been commanded to stand long enough for the
  /// body to stop) at time `t` (s, the newest IMU sample's time or later): applies a
  /// zero-velocity update of sigma `zero_velocity_sigma` when the filter has one and has
  /// started; otherwise nothing. Refusals are counted. No allocation.
  void on_stand(double t) noexcept { stand_update<filter_type>(t); }

  /// The newest full estimate world_T_body (map = route frame, the IMU's time), e.g. as the
  /// VO's motion prediction. False before the filter starts.
  bool predict(Eigen::Isometry3d& world_T_body) const noexcept {
    if (!filter_.initialized()) return false;
    const auto& x = filter_.state();
    const fusion::rigid<double> map_T_world = filter_.world_T_map().inverse();
    world_T_body = Eigen::Isometry3d::Identity();
    world_T_body.linear() = (map_T_world.q * x.q).normalized().toRotationMatrix();
    world_T_body.translation() = map_T_world.q * x.p + map_T_world.p;
    return true;
  }

 private:
  void deliver(const sim::visual_pose_measurement& m,
               const Eigen::Matrix<double, 6, 6>* cov) noexcept {
    if (!m.valid) return;
    if (!m.p.allFinite() || !m.q.coeffs().allFinite() || !std::isfinite(m.t_meas)) {
      refuse_pose(status(errc::not_finite, "eskf_localiser: the visual pose is not finite"));
      return;
    }
    const std::int64_t t_ns = std::llround(m.t_meas * 1e9);
    if (!filter_.initialized()) {
      start(m);
      return;
    }
    if (t_ns < start_ns_) {  // exposed before the filter started (it was in flight)
      ++counters_.poses_before_start;
      return;
    }
    status st;
    if (cov != nullptr && push_with_cov(t_ns, m, *cov, st)) {
      ++counters_.poses_with_covariance;
    } else {
      st = filter_.push_pose(t_ns, m.q.normalized(), m.p);
    }
    // A gated-out pose is the filter's decision (counted in filter().stats()), not a refusal.
    if (!st.ok() && st != errc::rejected_by_gate) refuse_pose(st);
  }

 public:
  /// The newest estimate as the planar pose of the IMU in the map (route) frame.
  bool estimate(double /*t*/, pose2d& out) const noexcept {
    if (!filter_.initialized()) return false;
    const auto& x = filter_.state();
    const fusion::rigid<double> map_T_world = filter_.world_T_map().inverse();
    const Eigen::Vector3d p = map_T_world.q * x.p + map_T_world.p;
    const Eigen::Quaterniond q = map_T_world.q * x.q;
    out = planar_pose(p, q);
    return true;
  }

  /// The 1-sigma horizontal position uncertainty of the estimate (m): the square root of the
  /// largest eigenvalue of the filter's 2x2 horizontal position covariance, taken in the map
  /// (route) frame, P_map = R P_pp R^T with R = map_R_world. It grows while the filter coasts
  /// on the IMU and drops with each accepted visual pose; the image loop's staleness limit
  /// (image_loop_config::max_guide_sigma) compares it with a bound. False (out untouched)
  /// before the filter starts or when the covariance is not finite. No allocation.
  bool horizontal_sigma(double& out) const noexcept {
    if (!filter_.initialized()) return false;
    const Eigen::Matrix3d R = filter_.world_T_map().inverse().q.toRotationMatrix();
    const Eigen::Matrix3d P = R * filter_.covariance().template block<3, 3>(0, 0) * R.transpose();
    const double a = P(0, 0), c = P(1, 1), b = 0.5 * (P(0, 1) + P(1, 0));
    // Largest eigenvalue of [[a, b], [b, c]].
    const double half = 0.5 * (a - c);
    const double lmax = 0.5 * (a + c) + std::sqrt(half * half + b * b);
    if (!std::isfinite(lmax)) return false;
    out = std::sqrt(std::fmax(lmax, 0.0));
    return true;
  }

  const filter_type& filter() const noexcept { return filter_; }
  const counters& stats() const noexcept { return counters_; }

 private:
  void start(const sim::visual_pose_measurement& m) noexcept {
    const double span_s =
        window_size_ < 2
            ? 0.0
            : static_cast<double>(window_[window_size_ - 1].t_ns - window_[0].t_ns) * 1e-9;
    if (window_size_ < k_window && span_s < p_.still_seconds) {
      ++counters_.poses_before_start;
      return;
    }
    fusion::nominal_state<double> x0;
    // The pose is of the frame imu_T_cam maps to the IMU: world_T_imu = world_T_cam cam_T_imu.
    const fusion::rigid<double> cam_T_imu = p_.filter.imu_T_cam.inverse();
    fusion::rigid<double> world_T_cam;
    world_T_cam.q = m.q.normalized();
    world_T_cam.p = m.p;
    const fusion::rigid<double> world_T_imu = world_T_cam * cam_T_imu;
    x0.p = world_T_imu.p;
    x0.q = world_T_imu.q;
    double bg_sigma = p_.prior_gyro_bias;
    const auto still =
        fusion::initialize_static<double>(span<const sample_type>(window_, window_size_));
    if (still.has_value()) {
      x0.bg = still->gyro_bias;
      bg_sigma = p_.prior_gyro_bias_still;
      counters_.still_start = true;
    }
    Eigen::Matrix<double, 15, 15> P0 = Eigen::Matrix<double, 15, 15>::Zero();
    const double sd[5] = {p_.prior_position, p_.prior_velocity, p_.prior_attitude,
                          p_.prior_accel_bias, bg_sigma};
    for (int b = 0; b < 5; ++b)
      for (int i = 0; i < 3; ++i) P0(3 * b + i, 3 * b + i) = sd[b] * sd[b];
    if (!filter_.initialize(window_[window_size_ - 1], x0, P0).ok() ||
        !filter_.set_anchor(fusion::rigid<double>{}).ok()) {
      refuse_pose(status(errc::invalid_argument, "eskf_localiser: the filter did not start"));
      return;
    }
    start_ns_ = window_[window_size_ - 1].t_ns;
  }

  /// Pushes with the per-pose covariance when the filter has the overload; false (nothing
  /// pushed) when it has not, or when it refused the covariance itself.
  template <class F = filter_type>
  bool push_with_cov(std::int64_t t_ns, const sim::visual_pose_measurement& m,
                     const Eigen::Matrix<double, 6, 6>& cov, status& st) noexcept {
    if constexpr (detail_has_cov_push<F>::value) {
      // The filter's own checks, done first so that a bad covariance falls back to the
      // configured sigmas instead of losing the pose.
      const Eigen::Matrix<double, 6, 6> C = 0.5 * (cov + cov.transpose());
      const Eigen::LDLT<Eigen::Matrix<double, 6, 6>> ldlt(C);
      const bool good =
          cov.allFinite() &&
          (cov - cov.transpose()).cwiseAbs().maxCoeff() <= 1e-7 * cov.cwiseAbs().maxCoeff() &&
          ldlt.info() == Eigen::Success && ldlt.isPositive() &&
          (ldlt.vectorD().array() > 0.0).all();
      if (!good) {
        ++counters_.covariances_refused;
        return false;
      }
      st = filter_.push_pose(t_ns, m.q.normalized(), m.p, C);
      return true;
    } else {
      static_cast<void>(t_ns);
      static_cast<void>(m);
      static_cast<void>(cov);
      static_cast<void>(st);
      return false;
    }
  }

  template <class F>
  void stand_update(double t) noexcept {
    if constexpr (detail_has_zero_velocity<F>::value) {
      if (!filter_.initialized() || !std::isfinite(t)) return;
      const status st = filter_.push_zero_velocity(std::llround(t * 1e9), p_.zero_velocity_sigma);
      if (st.ok()) {
        ++counters_.zero_velocity_updates;
      } else if (st == errc::rejected_by_gate) {
        ++counters_.zero_velocity_gated;  // the filter judged the robot moving
      } else {
        ++counters_.zero_velocity_refused;
        counters_.last_refusal = st;
      }
    } else {
      static_cast<void>(t);
    }
  }

  void refuse_pose(const status& st) noexcept {
    ++counters_.poses_refused;
    counters_.last_refusal = st;
  }

  eskf_localiser_params p_;
  filter_type filter_;
  sample_type window_[k_window] = {};
  std::size_t window_size_ = 0;
  std::int64_t start_ns_ = 0;
  counters counters_{};
};

}  // namespace quadnav::sim::loop
