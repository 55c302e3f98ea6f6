/// @file
/// The one way to run quadnav's visual-inertial filter: `fusion::estimator` owns an `eskf`, a
/// short buffer of IMU samples and poses, and the start and restart policy.
///
/// Start: the filter starts from a visual-inertial alignment (`fusion/alignment.hpp`) of the
/// newest `window` seconds of poses with the IMU between them, as soon as that window holds
/// enough poses that agree with the IMU: from any start (static, carried, walking, flying),
/// without dead-reckoning agreement and without a static interval. The anchor world_T_map and
/// the covariance come from the alignment.
///
/// No lock-out: once started, when poses keep being refused (gated out, or held by any rule of
/// the filter) for `reinit_after` seconds of pose time, and the refused poses of the last
/// `window` seconds align with the IMU (they agree with each other through the IMU), the
/// filter is re-initialised from them, keeping the world frame's yaw and origin
/// (`estimator_stats::reinitialisations`). Poses that do not agree (garbage, a VO that is lost)
/// never re-initialise it. Every hold-out rule inside the filter is thereby bounded in time.
///
/// Poses and IMU samples are given as they arrive (poses late by the VO's latency are fine up
/// to the filter's history). Bad input is refused with a status and leaves everything as it
/// was. No allocation after construction; the object is large (the filter's history), create
/// it once.
#pragma once

#include <Eigen/Core>
#include <Eigen/Geometry>
#include <algorithm>
#include <cmath>
#include <cstddef>
#include <cstdint>
#include <cstring>

#include "quadnav/core/span.hpp"
#include "quadnav/core/status.hpp"
#include "quadnav/fusion/alignment.hpp"
#include "quadnav/fusion/eskf.hpp"
#include "quadnav/imu/imu_model.hpp"

namespace quadnav::fusion {

/// Settings of an `estimator`: the filter's, the alignment's, and the restart rule.
template <class S>
struct estimator_params {
  eskf_params<S> filter{};
  alignment_params alignment{};
  /// Seconds of poses used by a start or a restart (the newest ones).
  double window = 1.0;
  /// Seconds of refused poses (pose time, from the first refused one) before a restart is tried.
  double reinit_after = 1.0;
  /// The visual noise from the poses themselves: at the start and then once a `window`, the
  /// alignment's fit of the newest window gives the poses' noise about a motion that agrees
  /// with the IMU (`alignment_result::position_noise`, `rotation_noise`); its running estimate
  /// (weight `noise_smoothing` per window), times `noise_inflation` and clamped, becomes the
  /// filter's `pose_position_sigma` / `pose_rotation_sigma`. Off: the filter's fixed values.
  bool estimate_pose_noise = true;
  /// Refinement of the start: once `refine_window` seconds of poses have been taken since a
  /// (re)start, the alignment of that longer window gives a better gravity direction in the map
  /// frame; the world frame is tilted onto it (state, covariance and anchor together, so the
  /// output in the map frame does not move). A short start window leaves the anchor's tilt a
  /// degree or so off, which the filter cannot observe afterwards; 0 switches it off.
  double refine_window = 3.0;
  double noise_inflation = 1.5;
  double noise_smoothing = 0.3;
  double noise_min = 0.001;  ///< m and rad: the clamp of the estimated sigmas
  double noise_max = 0.1;

  status validate() const noexcept {
    QUADNAV_TRY(alignment.validate());
    if (!(std::isfinite(window) && window >= alignment.min_window))
      return status(errc::invalid_argument,
                    "estimator_params::window must be >= alignment.min_window");
    if (!(std::isfinite(reinit_after) && reinit_after > 0))
      return status(errc::invalid_argument, "estimator_params::reinit_after must be > 0 s");
    if (!(std::isfinite(refine_window) && (refine_window == 0 || refine_window >= window)))
      return status(errc::invalid_argument,
                    "estimator_params::refine_window must be 0 or >= window");
    if (!(std::isfinite(noise_inflation) && noise_inflation > 0))
      return status(errc::invalid_argument, "estimator_params::noise_inflation must be > 0");
    if (!(noise_smoothing > 0 && noise_smoothing <= 1))
      return status(errc::invalid_argument, "estimator_params::noise_smoothing must be in (0, 1]");
    if (!(std::isfinite(noise_min) && noise_min > 0))
      return status(errc::invalid_argument, "estimator_params::noise_min must be > 0");
    if (!(std::isfinite(noise_max) && noise_max >= noise_min))
      return status(errc::invalid_argument, "estimator_params::noise_max must be >= noise_min");
    return status::success();
  }
};

/// Counters of the start and restart policy (the filter's own are in `eskf_stats`).
struct estimator_stats {
  std::uint32_t starts = 0;             ///< the first start and every restart
  std::uint32_t reinitialisations = 0;  ///< restarts after a refused stretch (not the first start)
  std::uint32_t alignments_tried = 0;
  std::uint32_t alignments_failed = 0;  ///< the window did not agree with the IMU (yet)
  std::uint32_t poses_waiting = 0;      ///< poses that arrived before the first start
  std::uint32_t poses_aligned = 0;      ///< poses used by a start or a restart
  std::uint32_t noise_updates = 0;      ///< windows that updated the visual noise estimate
  std::uint32_t poses_deferred = 0;  ///< poses ahead of the newest IMU sample, held until it passes
  std::uint32_t refinements = 0;     ///< world frames tilted onto a longer window's gravity
  double last_refinement_rad = 0;    ///< the tilt the last refinement applied
  std::int64_t first_start_ns = -1;  ///< time of the first start's state
  std::uint32_t first_start_dropped = 0;  ///< poses the first start's alignment left out
};

/// @tparam S float or double (the filter's scalar). @tparam History the filter's event history.
/// @tparam ImuCapacity IMU samples kept for a (re)start: the window plus the poses' latency.
/// @tparam PoseCapacity poses kept (the window's at the pose rate).
template <class S, std::size_t History = 512, std::size_t ImuCapacity = 2048,
          std::size_t PoseCapacity = 128>
class estimator {
  static_assert(ImuCapacity >= 64 && PoseCapacity >= 8, "estimator: buffers too small");

 public:
  using filter_type = eskf<S, History>;
  using sample_t = imu::imu_sample<S>;
  using quat = Eigen::Quaternion<S>;
  using vec3 = Eigen::Matrix<S, 3, 1>;
  using mat6 = Eigen::Matrix<S, 6, 6>;

  /// Precondition (QUADNAV_ENSURE): `params` valid.
  explicit estimator(const estimator_params<S>& params = estimator_params<S>()) noexcept {
    const status s = set_params(params);
    QUADNAV_ENSURE(s.ok(), "estimator: invalid parameters");
  }

  /// Replaces the settings (the filter's take effect at its next event). Refused settings leave
  /// the old ones.
  status set_params(const estimator_params<S>& p) noexcept {
    QUADNAV_TRY(p.validate());
    QUADNAV_TRY(filter_.set_params(p.filter));
    params_ = p;
    const rigid<S>& ic = params_.filter.imu_T_cam;
    cam_T_imu_.q = ic.q.template cast<double>().conjugate();
    cam_T_imu_.p = -(cam_T_imu_.q * ic.p.template cast<double>());
    return status::success();
  }
  const estimator_params<S>& params() const noexcept { return params_; }

  /// An IMU sample. Fails, changing nothing, with `not_finite` or `out_of_order` (not after the
  /// previous sample); once started, with the filter's refusals (a gap over
  /// `eskf_params::max_imu_gap` is bridged, up to 10 s).
  status push_imu(const sample_t& s) noexcept {
    if (!s.finite()) return status(errc::not_finite, "estimator::push_imu: sample not finite");
    if (imu_n_ > 0 && s.t_ns <= imu_[imu_n_ - 1].t_ns)
      return status(errc::out_of_order, "estimator::push_imu: time not increasing");
    if (started_) {
      status st = filter_.push_imu(s);
      if (st == errc::time_gap) {
        st = filter_.bridge_gap(s);
        if (st.ok()) ++gaps_bridged_;
      }
      if (!st.ok()) return st;
    }
    if (imu_n_ == ImuCapacity) {
      const std::size_t keep = ImuCapacity / 2;
      std::memmove(static_cast<void*>(imu_), static_cast<const void*>(imu_ + (ImuCapacity - keep)),
                   keep * sizeof(imu::imu_sample<double>));
      imu_n_ = keep;
    }
    imu::imu_sample<double>& d = imu_[imu_n_++];
    d.t_ns = s.t_ns;
    d.gyro = s.gyro.template cast<double>();
    d.accel = s.accel.template cast<double>();
    release_held(s.t_ns);
    return status::success();
  }

  /// A camera pose map_T_cam measured at `t_ns` (as `eskf::push_pose`). Before the first start
  /// the pose is kept for the alignment (`outcome` voting, or anchored when it started the
  /// filter). A pose ahead of the newest IMU sample is held (up to 8, `outcome` voting) and
  /// applied by the `push_imu` that reaches its time; it then counts in the stats only. Fails, changing nothing, with `not_finite`, `invalid_argument` (quaternion not
  /// unit), `out_of_order` (a pose at the time of a kept one) and, once started, the filter's
  /// refusals.
  status push_pose(std::int64_t t_ns, const quat& map_q_cam, const vec3& map_p_cam,
                   pose_outcome* outcome = nullptr) noexcept {
    return push_pose_impl(t_ns, map_q_cam, map_p_cam, nullptr, outcome);
  }
  /// The same with the pose's own 6x6 covariance (see `eskf::push_pose`).
  status push_pose(std::int64_t t_ns, const quat& map_q_cam, const vec3& map_p_cam,
                   const mat6& covariance, pose_outcome* outcome = nullptr) noexcept {
    return push_pose_impl(t_ns, map_q_cam, map_p_cam, &covariance, outcome);
  }

  /// The VO reset its map: the filter re-anchors at the next pose; the kept poses (of the old
  /// map) are forgotten.
  void reset_map() noexcept {
    pose_n_ = 0;
    held_n_ = 0;
    first_refused_ns_ = -1;
    if (started_) filter_.reset_map();
  }

  bool started() const noexcept { return started_; }
  const filter_type& filter() const noexcept { return filter_; }
  const estimator_stats& stats() const noexcept { return stats_; }
  /// The filter's counters summed over every start.
  eskf_stats filter_stats() const noexcept {
    eskf_stats s = carried_;
    if (started_) add(s, filter_.stats());
    return s;
  }
  std::uint32_t gaps_bridged() const noexcept { return gaps_bridged_; }
  /// The newest state (valid once started).
  const nominal_state<S>& state() const noexcept { return filter_.state(); }
  /// The anchor world_T_map (valid once started).
  const rigid<S>& world_T_map() const noexcept { return filter_.world_T_map(); }
  /// The estimate at a past time (see `eskf::state_at`); `not_initialized` before the start.
  status state_at(std::int64_t t_ns, typename filter_type::filter_state& out) const noexcept {
    if (!started_) return status(errc::not_initialized, "estimator: not started");
    return filter_.state_at(t_ns, out);
  }
  /// The last alignment that started the filter.
  const alignment_result& last_alignment() const noexcept { return alignment_; }
  /// The visual noise in use (estimated or fixed): position [m], rotation [rad], 1 sigma per axis.
  double pose_position_sigma() const noexcept {
    return static_cast<double>(filter_.params().pose_position_sigma);
  }
  double pose_rotation_sigma() const noexcept {
    return static_cast<double>(filter_.params().pose_rotation_sigma);
  }

 private:
  struct held_pose {
    std::int64_t t_ns = 0;
    quat q = quat::Identity();
    vec3 p = vec3::Zero();
    bool has_cov = false;
    mat6 cov = mat6::Identity();
  };
  static void add(eskf_stats& a, const eskf_stats& b) noexcept {
    a.imu_samples += b.imu_samples;
    a.poses_accepted += b.poses_accepted;
    a.poses_rejected += b.poses_rejected;
    a.reanchors += b.reanchors;
    a.poses_voting += b.poses_voting;
    a.divergence_resets += b.divergence_resets;
    a.recoveries += b.recoveries;
    a.zero_velocity_accepted += b.zero_velocity_accepted;
    a.zero_velocity_rejected += b.zero_velocity_rejected;
    a.zero_velocity_recovered += b.zero_velocity_recovered;
    a.zero_rate_accepted += b.zero_rate_accepted;
    a.zero_rate_rejected += b.zero_rate_rejected;
    a.vote_timeouts += b.vote_timeouts;
    a.return_vetoes += b.return_vetoes;
  }

  status keep_pose(std::int64_t t_ns, const quat& q, const vec3& p) noexcept {
    // map_T_imu = map_T_cam cam_T_imu, in double.
    aligned_pose a;
    a.t_ns = t_ns;
    const Eigen::Quaterniond qc = q.template cast<double>().normalized();
    a.q = (qc * cam_T_imu_.q).normalized();
    a.p = p.template cast<double>() + qc * cam_T_imu_.p;
    std::size_t pos = pose_n_;
    while (pos > 0 && poses_[pos - 1].t_ns > t_ns) --pos;
    if (pos > 0 && poses_[pos - 1].t_ns == t_ns)
      return status(errc::out_of_order, "estimator::push_pose: a pose at this time exists");
    if (pose_n_ == PoseCapacity) {
      if (pos == 0) return status::success();  // older than everything kept: not needed
      for (std::size_t i = 1; i < pose_n_; ++i) poses_[i - 1] = poses_[i];
      --pose_n_;
      --pos;
    }
    for (std::size_t i = pose_n_; i > pos; --i) poses_[i] = poses_[i - 1];
    poses_[pos] = a;
    ++pose_n_;
    return status::success();
  }

  /// Applies the held poses the IMU has now reached (their outcomes are counted in the stats).
  void release_held(std::int64_t t_imu) noexcept {
    std::size_t k = 0;
    while (k < held_n_ && held_[k].t_ns <= t_imu) {
      const held_pose& h = held_[k];
      static_cast<void>(push_pose_impl(h.t_ns, h.q, h.p, h.has_cov ? &h.cov : nullptr, nullptr));
      ++k;
    }
    if (k == 0) return;
    for (std::size_t i = k; i < held_n_; ++i) held_[i - k] = held_[i];
    held_n_ -= k;
  }

  /// Folds one window's noise into the running estimate and hands it to the filter.
  void update_noise(const alignment_result& a) noexcept {
    if (!params_.estimate_pose_noise) return;
    const double w = have_noise_ ? params_.noise_smoothing : 1.0;
    noise_p_ = (1.0 - w) * noise_p_ + w * a.position_noise;
    noise_r_ = (1.0 - w) * noise_r_ + w * a.rotation_noise;
    have_noise_ = true;
    eskf_params<S> fp = filter_.params();
    const double k = params_.noise_inflation;
    fp.pose_position_sigma =
        static_cast<S>(std::min(params_.noise_max, std::max(params_.noise_min, k * noise_p_)));
    fp.pose_rotation_sigma =
        static_cast<S>(std::min(params_.noise_max, std::max(params_.noise_min, k * noise_r_)));
    if (filter_.set_params(fp).ok()) ++stats_.noise_updates;
  }

  /// Once a window: the noise of the newest window's poses, when they agree with the IMU.
  void monitor_noise() noexcept {
    if (!params_.estimate_pose_noise) return;
    const std::size_t end = covered_end();
    if (end == 0) return;
    const std::int64_t newest = poses_[end - 1].t_ns;
    const auto w_ns = static_cast<std::int64_t>(params_.window * 1e9);
    if (newest - last_noise_ns_ < w_ns) return;
    std::size_t first = end - 1;
    while (first > 0 && poses_[first - 1].t_ns >= newest - w_ns) --first;
    if (imu_[0].t_ns > poses_[first].t_ns) return;
    last_noise_ns_ = newest;
    auto res = align_visual_inertial<PoseCapacity>(
        span<const aligned_pose>(poses_ + first, end - first),
        span<const imu::imu_sample<double>>(imu_, imu_n_), params_.alignment);
    if (res.has_value()) update_noise(*res);
  }

  /// The refinement of the start (estimator_params::refine_window), once per (re)start.
  void refine() noexcept {
    if (!(params_.refine_window > 0) || refined_) return;
    const std::size_t end = covered_end();
    if (end == 0) return;
    const std::int64_t newest = poses_[end - 1].t_ns;
    const auto w_ns = static_cast<std::int64_t>(params_.refine_window * 1e9);
    if (newest - start_ns_ < w_ns) return;
    refined_ = true;  // one try: a window that does not agree keeps the start's frame
    std::size_t first = end - 1;
    while (first > 0 && poses_[first - 1].t_ns >= newest - w_ns) --first;
    if (imu_[0].t_ns > poses_[first].t_ns ||
        end - first < 2 * static_cast<std::size_t>(params_.alignment.min_poses))
      return;
    auto res = align_visual_inertial<PoseCapacity>(
        span<const aligned_pose>(poses_ + first, end - first),
        span<const imu::imu_sample<double>>(imu_, imu_n_), params_.alignment);
    if (!res.has_value()) return;
    typename filter_type::filter_state now;
    if (!filter_.state_at(res->t_ns, now).ok()) return;
    // The rotation of the world that takes the current anchor's down onto the new one's.
    using quatd = Eigen::Quaterniond;
    using vec3d = Eigen::Vector3d;
    const quatd wRm_old = now.world_T_map.q.template cast<double>();
    const vec3d down_old = -vec3d::UnitZ();
    const vec3d down_new = wRm_old * res->gravity_map.normalized();
    const quatd D = quatd::FromTwoVectors(down_new, down_old);  // rotates the new down onto -z
    const double angle = 2.0 * std::atan2(D.vec().norm(), std::abs(D.w()));
    if (!(angle < 0.1)) return;  // not a refinement: keep the frame
    const vec3d wpm = now.world_T_map.p.template cast<double>();
    nominal_state<S> x = now.x;
    x.p = (wpm + D * (x.p.template cast<double>() - wpm)).template cast<S>();
    x.v = (D * x.v.template cast<double>()).template cast<S>();
    x.q = (D * x.q.template cast<double>()).normalized().template cast<S>();
    Eigen::Matrix<double, 15, 15> T = Eigen::Matrix<double, 15, 15>::Identity();
    const Eigen::Matrix3d Dm = D.toRotationMatrix();
    T.template block<3, 3>(0, 0) = Dm;
    T.template block<3, 3>(3, 3) = Dm;
    const Eigen::Matrix<double, 15, 15> P = T * now.P.template cast<double>() * T.transpose();
    rigid<S> anchor;
    anchor.q = (D * wRm_old).normalized().template cast<S>();
    anchor.p = now.world_T_map.p;
    sample_t s0;
    s0.t_ns = res->t_ns;
    s0.gyro = now.held_gyro;
    s0.accel = now.held_accel;
    const eskf_stats before = filter_.stats();
    if (!filter_.initialize(s0, x, (0.5 * (P + P.transpose())).template cast<S>()).ok()) return;
    static_cast<void>(filter_.set_anchor(anchor));
    add(carried_, before);
    replay_imu_after(res->t_ns);
    ++stats_.refinements;
    stats_.last_refinement_rad = angle;
  }

  /// Feeds the buffered IMU samples after `t_ns` to the (re)started filter.
  void replay_imu_after(std::int64_t t_ns) noexcept {
    std::size_t i = imu_n_;
    while (i > 0 && imu_[i - 1].t_ns > t_ns) --i;
    for (; i < imu_n_; ++i) {
      sample_t s;
      s.t_ns = imu_[i].t_ns;
      s.gyro = imu_[i].gyro.template cast<S>();
      s.accel = imu_[i].accel.template cast<S>();
      status st = filter_.push_imu(s);
      if (st == errc::time_gap) st = filter_.bridge_gap(s);
      static_cast<void>(st);
    }
  }

  /// One past the newest kept pose that the IMU covers (0: none).
  std::size_t covered_end() const noexcept {
    if (imu_n_ == 0) return 0;
    const std::int64_t t_imu = imu_[imu_n_ - 1].t_ns;
    std::size_t end = pose_n_;
    while (end > 0 && poses_[end - 1].t_ns > t_imu) --end;
    return end;
  }

  /// Tries to (re)start from the kept poses at or after `from_ns` within the newest window.
  bool try_start(std::int64_t from_ns) noexcept {
    const std::size_t end = covered_end();
    if (end == 0) return false;
    const std::int64_t newest = poses_[end - 1].t_ns;
    const auto w_ns = static_cast<std::int64_t>(params_.window * 1e9);
    std::size_t first = end - 1;
    while (first > 0 && poses_[first - 1].t_ns >= newest - w_ns &&
           poses_[first - 1].t_ns >= from_ns)
      --first;
    const std::size_t count = end - first;
    if (count < static_cast<std::size_t>(params_.alignment.min_poses)) return false;
    if (static_cast<double>(newest - poses_[first].t_ns) * 1e-9 < params_.alignment.min_window)
      return false;
    if (imu_[0].t_ns > poses_[first].t_ns) return false;
    ++stats_.alignments_tried;
    rigid<double> ref;
    const rigid<double>* yaw_ref = nullptr;
    if (started_) {
      ref.q = filter_.world_T_map().q.template cast<double>();
      ref.p = filter_.world_T_map().p.template cast<double>();
      yaw_ref = &ref;
    }
    auto res = align_visual_inertial<PoseCapacity>(
        span<const aligned_pose>(poses_ + first, count),
        span<const imu::imu_sample<double>>(imu_, imu_n_), params_.alignment, yaw_ref);
    if (!res.has_value()) {
      ++stats_.alignments_failed;
      return false;
    }
    update_noise(*res);  // before the filter starts: its first updates use the measured noise
    last_noise_ns_ = res->t_ns;
    // The filter's first sample: the state's time with the reading held then.
    std::size_t i = imu_n_;
    while (i > 0 && imu_[i - 1].t_ns > res->t_ns) --i;
    if (i == 0) {
      ++stats_.alignments_failed;
      return false;
    }
    sample_t s0;
    s0.t_ns = res->t_ns;
    s0.gyro = imu_[i - 1].gyro.template cast<S>();
    s0.accel = imu_[i - 1].accel.template cast<S>();
    nominal_state<S> x0;
    x0.p = res->x.p.template cast<S>();
    x0.v = res->x.v.template cast<S>();
    x0.q = res->x.q.template cast<S>();
    x0.ba = res->x.ba.template cast<S>();
    x0.bg = res->x.bg.template cast<S>();
    const eskf_stats before = started_ ? filter_.stats() : eskf_stats{};
    Eigen::Matrix<double, 15, 15> P0 = res->P;
    if (!filter_.initialize(s0, x0, P0.template cast<S>()).ok()) {
      ++stats_.alignments_failed;
      return false;
    }
    rigid<S> anchor;
    anchor.q = res->world_T_map.q.template cast<S>();
    anchor.p = res->world_T_map.p.template cast<S>();
    static_cast<void>(filter_.set_anchor(anchor));
    // Catch up with the IMU that arrived after the state's time.
    replay_imu_after(res->t_ns);
    start_ns_ = res->t_ns;
    refined_ = false;

    if (started_) {
      add(carried_, before);
      ++stats_.reinitialisations;
    } else {
      stats_.first_start_ns = res->t_ns;
      stats_.first_start_dropped = static_cast<std::uint32_t>(res->poses_dropped);
    }
    started_ = true;
    ++stats_.starts;
    stats_.poses_aligned += static_cast<std::uint32_t>(res->poses_used);
    alignment_ = *res;
    first_refused_ns_ = -1;
    return true;
  }

  status push_pose_impl(std::int64_t t_ns, const quat& q, const vec3& p, const mat6* cov,
                        pose_outcome* outcome) noexcept {
    if (!q.coeffs().allFinite() || !p.allFinite())
      return status(errc::not_finite, "estimator::push_pose: pose not finite");
    if (std::abs(q.norm() - S(1)) > S(1e-3))
      return status(errc::invalid_argument, "estimator::push_pose: quaternion not unit");
    if (imu_n_ > 0 && t_ns > imu_[imu_n_ - 1].t_ns) {
      // Ahead of the IMU (a camera clock a little ahead, or no latency): held until the IMU
      // passes it, so that the filter never predicts past its newest sample.
      if (held_n_ == HeldCapacity)
        return status(errc::capacity_exceeded,
                      "estimator::push_pose: too many poses ahead of the IMU");
      if (held_n_ > 0 && t_ns <= held_[held_n_ - 1].t_ns)
        return status(errc::out_of_order, "estimator::push_pose: not after the held pose");
      if (static_cast<double>(t_ns - imu_[imu_n_ - 1].t_ns) * 1e-9 >
          static_cast<double>(params_.filter.max_imu_gap) + params_.window)
        return status(errc::time_gap, "estimator::push_pose: too far ahead of the IMU");
      held_pose& h = held_[held_n_++];
      h.t_ns = t_ns;
      h.q = q;
      h.p = p;
      h.has_cov = cov != nullptr;
      if (cov != nullptr) h.cov = *cov;
      ++stats_.poses_deferred;
      if (outcome != nullptr) *outcome = pose_outcome::voting;
      return status::success();
    }
    if (!started_) {
      QUADNAV_TRY(keep_pose(t_ns, q, p));
      ++stats_.poses_waiting;
      const bool ok = try_start(-1);
      if (outcome != nullptr) *outcome = ok ? pose_outcome::anchored : pose_outcome::voting;
      return status::success();
    }
    pose_outcome oc = pose_outcome::rejected;
    const status st = cov != nullptr ? filter_.push_pose(t_ns, q, p, *cov, &oc)
                                     : filter_.push_pose(t_ns, q, p, &oc);
    if (!st.ok() && st != errc::rejected_by_gate) return st;  // bad input: nothing kept
    static_cast<void>(keep_pose(t_ns, q, p));
    monitor_noise();
    // The start's refinement reads the filter's state: only on a pose the filter took and will
    // keep (not a dropout's return that the next pose may still veto).
    if (oc == pose_outcome::accepted && !filter_.return_pending()) refine();
    const bool refused = st == errc::rejected_by_gate || oc == pose_outcome::voting;
    if (!refused) {
      first_refused_ns_ = -1;
      if (outcome != nullptr) *outcome = oc;
      return st;
    }
    if (first_refused_ns_ < 0 || t_ns < first_refused_ns_) first_refused_ns_ = t_ns;
    if (static_cast<double>(t_ns - first_refused_ns_) * 1e-9 >= params_.reinit_after &&
        try_start(first_refused_ns_)) {
      if (outcome != nullptr) *outcome = pose_outcome::reset;
      return status::success();
    }
    if (outcome != nullptr) *outcome = oc;
    return st;
  }

  estimator_params<S> params_{};
  filter_type filter_{};
  rigid<double> cam_T_imu_{};
  imu::imu_sample<double> imu_[ImuCapacity];
  std::size_t imu_n_ = 0;
  aligned_pose poses_[PoseCapacity];
  std::size_t pose_n_ = 0;
  bool started_ = false;
  std::int64_t first_refused_ns_ = -1;
  estimator_stats stats_{};
  eskf_stats carried_{};
  std::uint32_t gaps_bridged_ = 0;
  alignment_result alignment_{};
  static constexpr std::size_t HeldCapacity = 8;
  held_pose held_[HeldCapacity];
  std::size_t held_n_ = 0;
  bool have_noise_ = false;
  bool refined_ = false;
  std::int64_t start_ns_ = 0;
  double noise_p_ = 0, noise_r_ = 0;
  std::int64_t last_noise_ns_ = 0;
};

}  // namespace quadnav::fusion
