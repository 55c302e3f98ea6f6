/// @file
/// The visual-inertial fusion filter of the paper's section 3: a 15-state error-state EKF
/// (position, velocity, orientation, accelerometer and gyro biases) propagated by the IMU model
/// of eq. 13 and corrected by 6-DoF camera poses from a visual odometry / SLAM in its own map
/// frame (eqs. 14-16 on the error state).
///
/// Frames and conventions:
///   - world: z up, gravity g_world = (0, 0, -g); the filter's own frame, fixed at
///     initialisation (origin and yaw arbitrary, tilt from gravity).
///   - imu: the body frame the IMU measures in. The nominal state is world_p_imu, world_v_imu,
///     world_q_imu (Hamilton, rotating imu to world), b_a, b_g.
///   - cam: the camera, at imu_T_cam (Kalibr's `T_imu_cam`, camera to IMU).
///   - map: the visual odometry's frame. map_T_cam is what the VO publishes. The filter keeps
///     world_T_map (the anchor), set from the current estimate at the first accepted pose and
///     re-set ("re-anchoring") when the VO jumps (relocalisation, map reset) instead of letting
///     the jump drag the state.
///   - error state (15): dx = [dp, dv, dtheta, dba, dbg] with world_R_imu = R_hat Exp(dtheta)
///     (a local, body-frame angle error; Sola, "Quaternion kinematics for the error-state
///     Kalman filter", 2017, sec. 7 uses the same choice).
///
/// Propagation per IMU sample (the previous sample's reading held over the interval, which
/// lets a delayed pose split an interval exactly the same way whether it arrives late or in
/// order): w = w_m - b_g, q+ = q Exp(w dt); the specific force is rotated into the world by the
/// interval's MIDPOINT attitude R_mid = R Exp(w dt / 2), a_w = R_mid (a_m - b_a) + g, then
/// p += v dt + a_w dt^2 / 2, v += a_w dt. (Rotating by the start attitude R, a zero-order hold
/// of the attitude, errs by about |w| dt / 2 |a| per step; the midpoint matches the exact
/// integral of a constant body-frame force to second order in |w| dt.) The covariance
/// P = F P F^T + Q is computed block-wise on the 3x3 blocks that F actually has (no dense 15x15
/// triple product); `dense_covariance` selects the plain dense computation of the same filter
/// (the benchmark baseline and the test reference).
///
/// Visual update: the camera pose map_T_cam becomes world_T_cam = world_T_map map_T_cam; the
/// residual is r = [p_meas - (p + R p_ic), Log((R R_ic)^T R_meas)] with H non-zero only in the
/// dp and dtheta columns (structured too). R (measurement noise) is configurable, or adaptive
/// (a Sage-Husa style innovation-based estimate, Mehra 1972), or given per pose as its 6x6
/// covariance in the map frame (`push_pose(t, q, p, covariance)`, order [position, local
/// rotation]). Every update is gated at a chi-square(6) quantile of its own S. The anchoring
/// rules (the first anchor's vote, re-anchoring, recoveries, the divergence reset) are in
/// fusion/detail/anchoring.hpp, the settings in fusion/eskf_params.hpp (docs/fusion.md,
/// "Parameters").
///
/// Zero-motion updates: `push_zero_velocity` (world velocity = 0, H on the dv block) and
/// `push_zero_rate` (gyro reading = b_g, H on the dbg block) for a robot known to stand still;
/// 3-DoF, chi-square(3) gated, events of the same history as poses (a late pose replays them in
/// order). docs/fusion.md says what the caller supplies.
///
/// Time: a bounded history (fixed capacity `History` events, no heap) of IMU samples and poses
/// with the filter state after each; a pose older than the newest event is inserted at its own
/// timestamp, the state is restored from just before it, and everything after it is replayed,
/// so a late pose gives exactly the result of the same pose delivered in order. `state_at(t)`
/// reads the history: the estimate at a past time t given every event up to t (after a late
/// pose's replay, every pose exposed by t), i.e. the output at equal latency with the VO.
///
/// Errors: every input is validated (NaN, time going back, duplicated samples, gaps over
/// `max_imu_gap`, poses older than the history) and rejected with a status that leaves the
/// filter as it was. Allocation: none after construction. The object is large (about
/// (History + 1) * 2 kB for double); create it once (e.g. with std::make_unique) and reuse it.
///
/// Cost: each IMU sample is propagated straight into its history slot (one state copy); the
/// ring has one spare slot, so a failed step never overwrites the oldest event. A late pose is
/// inserted and the newer events are replayed in place once; should the replay fail (a
/// non-finite state), the pose is taken out again and the old events are recomputed, which
/// restores them bit for bit (the propagation is deterministic).
///
/// Length: about 800 lines, in one file because the insertion, the replay and the veto of a
/// dropout's return all rewrite the same private history and must run the very same `advance`
/// (bit-identical replays); the parameters, state, kernels, updates, anchoring rules and the
/// history ring are in their own headers (eskf_params.hpp, eskf_state.hpp, detail/).
#pragma once

#include <Eigen/Cholesky>
#include <Eigen/Core>
#include <Eigen/Geometry>
#include <cmath>
#include <cstddef>
#include <cstdint>
#include <limits>
#include <type_traits>

#include "quadnav/core/span.hpp"
#include "quadnav/core/status.hpp"
#include "quadnav/filter/chi_square.hpp"
#include "quadnav/filter/detail/joseph.hpp"
#include "quadnav/fusion/detail/anchoring.hpp"
#include "quadnav/fusion/detail/eskf_kernels.hpp"
#include "quadnav/fusion/detail/eskf_updates.hpp"
#include "quadnav/fusion/detail/event_history.hpp"
#include "quadnav/fusion/eskf_params.hpp"
#include "quadnav/fusion/eskf_state.hpp"
#include "quadnav/fusion/rigid.hpp"
#include "quadnav/fusion/so3.hpp"
#include "quadnav/fusion/static_init.hpp"
#include "quadnav/imu/imu_model.hpp"

namespace quadnav::fusion {

/// The error-state EKF. @tparam S float or double. @tparam History capacity of the event
/// history (IMU samples + poses); a pose older than the oldest event is `too_old`.
/// @tparam Policy `structured_covariance` or `dense_covariance`.
template <class S, std::size_t History = 256, class Policy = structured_covariance>
class eskf {
  static_assert(History >= 4, "eskf: the history needs a few events");

 public:
  static constexpr int N = 15;
  using vec3 = Eigen::Matrix<S, 3, 1>;
  using mat3 = Eigen::Matrix<S, 3, 3>;
  using quat = Eigen::Quaternion<S>;
  using cov_t = Eigen::Matrix<S, N, N>;
  using vec15 = Eigen::Matrix<S, N, 1>;
  using mat6 = Eigen::Matrix<S, 6, 6>;
  using vec6 = Eigen::Matrix<S, 6, 1>;
  using sample_t = imu::imu_sample<S>;

  /// The complete mutable filter state (restored on a replay).
  using filter_state = eskf_state<S>;

  /// Precondition (QUADNAV_ENSURE): `params` is valid (see `set_params`).
  explicit eskf(const eskf_params<S>& params = eskf_params<S>()) noexcept {
    const status s = set_params(params);
    QUADNAV_ENSURE(s.ok(), "eskf: invalid parameters");
  }

  /// Changes the settings (takes effect for the next event; not replayed). Fails with
  /// `invalid_argument` and the message of `eskf_params::validate` (naming the first bad
  /// field), keeping the old settings.
  status set_params(const eskf_params<S>& p) noexcept {
    QUADNAV_TRY(p.validate());
    params_ = p;
    params_.imu_T_cam.q.normalize();
    gate_ = p.gate_probability >= S(1) ? std::numeric_limits<S>::infinity()
                                       : static_cast<S>(filter::chi_square_quantile(
                                             static_cast<double>(p.gate_probability), 6.0));
    gate3_ = p.gate_probability >= S(1) ? std::numeric_limits<S>::infinity()
                                        : static_cast<S>(filter::chi_square_quantile(
                                              static_cast<double>(p.gate_probability), 3.0));
    return status::success();
  }
  const eskf_params<S>& params() const noexcept { return params_; }

  /// Starts the filter at the IMU sample `first` with the given nominal state and covariance.
  /// Clears the history. Fails with `not_finite` / `not_positive_definite` (P) and then changes
  /// nothing.
  status initialize(const sample_t& first, const nominal_state<S>& x0, const cov_t& P0) noexcept {
    if (!first.finite() || !x0.p.allFinite() || !x0.v.allFinite() || !x0.q.coeffs().allFinite() ||
        !x0.ba.allFinite() || !x0.bg.allFinite() || !P0.allFinite())
      return status(errc::not_finite, "eskf::initialize: input not finite");
    const cov_t Ps = S(0.5) * (P0 + P0.transpose());
    Eigen::LDLT<cov_t> ldlt(Ps);
    if (!filter::detail::ldlt_positive_definite<S, N>(ldlt))
      return status(errc::not_positive_definite, "eskf::initialize: P0 not positive definite");
    filter_state s;
    s.t_ns = first.t_ns;
    s.last_accepted_ns = first.t_ns;
    s.last_good_ns = first.t_ns;
    s.x = x0;
    s.x.q.normalize();
    s.P = Ps;
    s.held_gyro = first.gyro;
    s.held_accel = first.accel;
    s.adaptive_var_p = params_.pose_position_sigma * params_.pose_position_sigma;
    s.adaptive_var_r = params_.pose_rotation_sigma * params_.pose_rotation_sigma;
    s.stats.imu_samples = 1;
    for (int i = 0; i < 6; ++i) bias_var0_[i] = Ps(9 + i, 9 + i);
    history_.clear();
    event& e = history_.spare();
    e.kind = event_kind::imu;
    e.t_ns = first.t_ns;
    e.gyro = first.gyro;
    e.accel = first.accel;
    e.post = s;
    history_.commit_append();
    initialized_ = true;
    return status::success();
  }

  bool initialized() const noexcept { return initialized_; }
  /// The current (newest) filter state.
  const filter_state& current() const noexcept { return last().post; }
  const nominal_state<S>& state() const noexcept { return last().post.x; }
  const cov_t& covariance() const noexcept { return last().post.P; }
  std::int64_t time_ns() const noexcept { return last().post.t_ns; }
  const eskf_stats& stats() const noexcept { return last().post.stats; }
  bool anchored() const noexcept { return last().post.anchored; }
  const rigid<S>& world_T_map() const noexcept { return last().post.world_T_map; }
  /// The NIS of the newest update attempt (pose or zero-motion update) in the history; after a
  /// late pose's replay, that of the newest update replayed (diagnostics).
  S last_nis() const noexcept { return last().post.last_nis; }
  /// True while a dropout's return is on probation (eskf_params::return_vetoes): the newest
  /// accepted pose may still be taken back.
  bool return_pending() const noexcept { return last().post.return_probation > 0; }
  std::size_t history_size() const noexcept { return history_.size(); }
  static constexpr std::size_t history_capacity() noexcept { return History; }
  /// Time of the oldest event in the history (the earliest time `state_at` answers) [ns].
  std::int64_t history_begin_ns() const noexcept { return initialized_ ? history_.at(0).t_ns : 0; }
  /// The gate threshold in use (chi-square(6) quantile).
  S gate_threshold() const noexcept { return gate_; }
  /// The gate threshold of the 3-DoF zero-velocity / zero-rate updates (chi-square(3) quantile
  /// of the same `gate_probability`).
  S zero_update_gate_threshold() const noexcept { return gate3_; }

  /// Fixes the anchor world_T_map (a known map alignment) instead of taking it from the first
  /// pose. Not replayed into the past: the events before the call leave the history, so a
  /// later event older than the newest one is refused as `too_old` (a replay from before the
  /// call would recompute the newest state without the anchor), and `state_at` answers from the
  /// newest event's time on. Fails with `not_initialized` / `not_finite`.
  status set_anchor(const rigid<S>& world_T_map) noexcept {
    if (!initialized_) return status(errc::not_initialized, "eskf: not initialised");
    if (!world_T_map.q.coeffs().allFinite() || !world_T_map.p.allFinite())
      return status(errc::not_finite, "eskf::set_anchor: not finite");
    filter_state& s = last().post;
    s.world_T_map = world_T_map;
    s.world_T_map.q.normalize();
    s.anchored = true;
    s.have_confirmed_anchor = true;  // a known alignment
    s.confirmed_anchor = s.world_T_map;
    s.accepted_since_anchor =
        params_.reanchor_after;  // confirmed: a rejection does not re-anchor at once
    s.return_probation = 0;
    history_.keep_newest();
    return status::success();
  }

  /// Declares that the VO has reset its map: the next pose re-anchors. As with `set_anchor`,
  /// the events before the call leave the history (a pose measured in the old map can no
  /// longer be inserted after the request, and no replay loses the request).
  void reset_map() noexcept {
    if (initialized_) {
      last().post.reset_requested = true;
      last().post.return_probation = 0;
      history_.keep_newest();
    }
  }

  /// Propagates to the IMU sample `s` (the previous sample's reading held over the interval).
  /// Fails, leaving everything unchanged, with `not_initialized`, `not_finite`,
  /// `out_of_order` (time not after the newest event: duplicated or older samples) or
  /// `time_gap` (more than `max_imu_gap` after the previous event: use `bridge_gap`).
  /// No allocation.
  status push_imu(const sample_t& s) noexcept {
    if (!initialized_) return status(errc::not_initialized, "eskf: not initialised");
    if (!s.finite()) return status(errc::not_finite, "eskf::push_imu: sample not finite");
    const std::int64_t t_last = last().t_ns;
    if (s.t_ns <= t_last) return status(errc::out_of_order, "eskf::push_imu: time not increasing");
    if (static_cast<double>(s.t_ns - t_last) * 1e-9 > static_cast<double>(params_.max_imu_gap))
      return status(errc::time_gap, "eskf::push_imu: gap larger than max_imu_gap");
    return append_imu(s);
  }

  /// Accepts a sample after a gap larger than `max_imu_gap`: coasts over it on the held input
  /// (the covariance grows by the process noise of the whole gap). Fails like `push_imu` except
  /// for `time_gap`; rejects gaps over 10 s (`time_gap`).
  status bridge_gap(const sample_t& s) noexcept {
    if (!initialized_) return status(errc::not_initialized, "eskf: not initialised");
    if (!s.finite()) return status(errc::not_finite, "eskf::bridge_gap: sample not finite");
    const std::int64_t t_last = last().t_ns;
    if (s.t_ns <= t_last)
      return status(errc::out_of_order, "eskf::bridge_gap: time not increasing");
    if (static_cast<double>(s.t_ns - t_last) * 1e-9 > 10.0)
      return status(errc::time_gap, "eskf::bridge_gap: gap over 10 s; re-initialise");
    return append_imu(s);
  }

  /// Applies the camera pose map_T_cam = (`map_q_cam`, `map_p_cam`) measured at `t_ns`.
  /// A pose older than the newest event is applied at its own time and the newer events are
  /// replayed. `outcome` (optional) says what happened. Fails, leaving the filter unchanged,
  /// with `not_initialized`, `not_finite` (or a quaternion far from unit norm), `too_old`
  /// (older than the history), `time_gap` (more than `max_imu_gap` ahead of the newest IMU
  /// sample), `not_positive_definite` (S). A gated-out pose returns `rejected_by_gate`: the
  /// estimate is unchanged, only the re-anchoring bookkeeping and the counters move.
  /// No allocation.
  status push_pose(std::int64_t t_ns, const quat& map_q_cam, const vec3& map_p_cam,
                   pose_outcome* outcome = nullptr) noexcept {
    return push_pose_impl(t_ns, map_q_cam, map_p_cam, nullptr, outcome);
  }

  /// The same with the pose's own 6x6 measurement covariance, used as R for this update (and
  /// its gate) instead of `pose_position_sigma` / `pose_rotation_sigma` (or the adaptive
  /// estimate). Order and frames, those of the filter's measurement model:
  ///   rows/cols 0-2: the camera POSITION map_p_cam in the VO's map frame [m^2];
  ///   rows/cols 3-5: the camera ROTATION error as a local (camera-frame) angle, i.e.
  ///                  map_R_cam_measured = map_R_cam_true Exp(n), n ~ N(0, C_rr) [rad^2];
  ///   the off-diagonal blocks are their cross-covariance.
  /// The position rows are rotated into the world frame by the anchor's rotation when the
  /// update runs (R = B C B^T, B = diag(world_R_map, I)); the rotation rows need nothing.
  /// With C = diag(sp^2, sp^2, sp^2, sr^2, sr^2, sr^2) this is the old overload (to rounding).
  /// Fails, leaving the filter unchanged, like the old overload, and with `not_finite` (C has
  /// a NaN or inf), `invalid_argument` (C not symmetric to 1e-6 of its largest entry) or
  /// `not_positive_definite` (C is not). The covariance is stored with the event, so a late
  /// pose and its replay use it too. No allocation.
  status push_pose(std::int64_t t_ns, const quat& map_q_cam, const vec3& map_p_cam,
                   const mat6& covariance, pose_outcome* outcome = nullptr) noexcept {
    if (!covariance.allFinite())
      return status(errc::not_finite, "eskf::push_pose: covariance not finite");
    const S scale = covariance.cwiseAbs().maxCoeff();
    if (!((covariance - covariance.transpose()).cwiseAbs().maxCoeff() <= S(1e-6) * scale))
      return status(errc::invalid_argument, "eskf::push_pose: covariance not symmetric");
    const mat6 C = S(0.5) * (covariance + covariance.transpose());
    Eigen::LDLT<mat6> ldlt(C);
    if (!(scale > S(0)) || !filter::detail::ldlt_positive_definite<S, 6>(ldlt))
      return status(errc::not_positive_definite,
                    "eskf::push_pose: covariance not positive definite");
    return push_pose_impl(t_ns, map_q_cam, map_p_cam, &C, outcome);
  }

  /// Convenience: the covariance overload with the camera pose as a `rigid`.
  status push_pose(std::int64_t t_ns, const rigid<S>& map_T_cam, const mat6& covariance,
                   pose_outcome* outcome = nullptr) noexcept {
    return push_pose(t_ns, map_T_cam.q, map_T_cam.p, covariance, outcome);
  }

  /// Convenience: the same with the camera pose as a `rigid`.
  status push_pose(std::int64_t t_ns, const rigid<S>& map_T_cam,
                   pose_outcome* outcome = nullptr) noexcept {
    return push_pose(t_ns, map_T_cam.q, map_T_cam.p, outcome);
  }

  /// Zero-velocity update ("ZUPT"): the IMU is known to be at rest in the world at `t_ns` (a
  /// standing quadruped with its feet on the ground, a commanded stand, a vehicle at a stop).
  /// Measurement: the world-frame velocity, y = world_v_imu + n = 0, n ~ N(0, sigma^2 I3), with
  /// `sigma_velocity` [m/s per axis] covering what the "rest" really is (body sway on the legs,
  /// the foot-contact detector's slack). Residual r = 0 - v_hat; the velocity error is additive
  /// in the world frame (v = v_hat + dv), so H = [0 I3 0 0 0] selects the dv block exactly, with
  /// no attitude term under this filter's body-local dtheta (a BODY-frame velocity R^T v would
  /// add [R^T v_hat]x on dtheta). It bounds the velocity, and with it the accelerometer bias and
  /// roll/pitch (which reach v through gravity); position and yaw stay unobserved (they drift
  /// only by the integral of the residual velocity error: docs/fusion.md).
  ///
  /// The same semantics as a pose: stored in the event history (so a late pose before it
  /// replays it in order, and a late ZUPT is inserted at its own time), chi-square(3) gated at
  /// `gate_probability` (`rejected_by_gate` when the robot is in fact moving: the estimate is
  /// unchanged, only `stats().zero_velocity_rejected` counts), one event of the history.
  /// Fails, leaving the filter unchanged, with `not_initialized`, `not_finite` (sigma NaN or
  /// inf), `invalid_argument` (sigma <= 0), `too_old` (older than the history), `time_gap`
  /// (more than `max_imu_gap` ahead of the newest IMU sample), `not_positive_definite`.
  /// Typical call: right after `push_imu(sample)` with `sample.t_ns` while the stance holds,
  /// at 5-20 Hz. No allocation.
  [[nodiscard]] status push_zero_velocity(std::int64_t t_ns, S sigma_velocity,
                                          pose_outcome* outcome = nullptr) noexcept {
    return push_zero(event_kind::zero_velocity, t_ns, sigma_velocity, outcome);
  }

  /// Zero angular-rate update: the IMU is known not to rotate at `t_ns`, so the gyro reading
  /// held at that time (the newest sample at or before t_ns) measures the gyro bias:
  /// y = w_m = b_g + n, n ~ N(0, sigma^2 I3), r = w_m - bg_hat, H = [0 0 0 0 I3] (the dbg
  /// block). `sigma_rate` [rad/s per axis] must cover the gyro's per-sample white noise
  /// (gyro_noise_density * sqrt(IMU rate)) plus any sway. It makes the yaw gyro bias observable,
  /// which a zero-velocity update cannot. Semantics, failures and gate as `push_zero_velocity`
  /// (counted in `stats().zero_rate_*`). Note: the held sample also drives the propagation, a
  /// small correlation the filter ignores (one sample against many). No allocation.
  [[nodiscard]] status push_zero_rate(std::int64_t t_ns, S sigma_rate,
                                      pose_outcome* outcome = nullptr) noexcept {
    return push_zero(event_kind::zero_rate, t_ns, sigma_rate, outcome);
  }

  /// The filter's estimate at a past time `t_ns` still in the history: the state after every
  /// event (IMU sample or pose) with time <= t_ns, propagated to t_ns on the held input, exactly
  /// as the filter itself would have been at t_ns (an IMU sample at t_ns gives its own state).
  /// After a late pose's replay this includes every pose with exposure time <= t_ns delivered so
  /// far: the estimate at equal latency ("smoothed to t_ns by what has arrived"), while
  /// `current()` is the causal one. Read-only, no allocation (one state copy on the stack).
  /// Fails, leaving `out` unchanged, with `not_initialized`, `too_old` (before the oldest event),
  /// `time_gap` (after the newest event: no IMU there yet) or `not_finite`.
  status state_at(std::int64_t t_ns, filter_state& out) const noexcept {
    if (!initialized_) return status(errc::not_initialized, "eskf: not initialised");
    if (t_ns < history_.at(0).t_ns)
      return status(errc::too_old, "eskf::state_at: older than the history");
    if (t_ns > last().t_ns) return status(errc::time_gap, "eskf::state_at: after the newest event");
    const filter_state& base = history_.at(history_.last_at_or_before(t_ns)).post;
    if (base.t_ns == t_ns) {
      out = base;
      return status::success();
    }
    filter_state tmp;
    const status st = predict(base, tmp, t_ns);
    if (!st.ok()) return st;
    out = tmp;
    return status::success();
  }

  /// world_T_imu at a past time, see `state_at`.
  status pose_at(std::int64_t t_ns, rigid<S>& world_T_imu) const noexcept {
    filter_state tmp;
    const status st = state_at(t_ns, tmp);
    if (!st.ok()) return st;
    world_T_imu.q = tmp.x.q;
    world_T_imu.p = tmp.x.p;
    return status::success();
  }

  /// `out` = `in` propagated to `t_ns` (>= in.t_ns) on its held input, the covariance with it
  /// (F P F^T + Q): the filter's own prediction step, with no event applied (what
  /// `fusion::rts_smooth` compares a smoothed state against). Fails, leaving `out` unchanged,
  /// with `out_of_order` (t_ns before in.t_ns) or `not_finite`. No allocation.
  status predict_state(const filter_state& in, std::int64_t t_ns,
                       filter_state& out) const noexcept {
    if (t_ns < in.t_ns)
      return status(errc::out_of_order, "eskf::predict_state: time before the state's");
    filter_state tmp;
    const status st = predict(in, tmp, t_ns);
    if (!st.ok()) return st;
    out = tmp;
    return status::success();
  }

  /// The error-state Jacobian F and the process noise Q of one propagation step from `s` over
  /// `dt` (for tests and the dense policy).
  void transition(const filter_state& s, S dt, cov_t& F, cov_t& Q) const noexcept {
    detail::fill_transition<S>(detail::terms_of<S>(s, dt), dt, F);
    Q.setZero();
    detail::add_noise<S>(params_, Q, dt);
  }

  /// One covariance propagation P <- F P F^T + Q for the state `s` over `dt`, by the policy
  /// (exposed for the structured == dense test and the benchmark).
  void propagate_covariance(const filter_state& s, S dt, cov_t& P) const noexcept {
    const cov_t P_in = P;
    detail::propagate_cov<S>(params_, detail::terms_of<S>(s, dt), dt, P_in, P, Policy{});
  }

 private:
  enum class event_kind : std::uint8_t { imu, pose, zero_velocity, zero_rate };
  struct event {
    event_kind kind = event_kind::imu;
    pose_outcome outcome = pose_outcome::accepted;
    std::int64_t t_ns = 0;
    vec3 gyro = vec3::Zero(), accel = vec3::Zero();
    rigid<S> pose{};
    bool has_cov = false;          ///< the pose came with its own covariance (map frame)
    bool vetoed = false;           ///< a dropout's return taken back (eskf_params::return_vetoes)
    bool no_veto = false;          ///< its veto was tried and let it in no better: it asks no more
    mat6 pose_cov = mat6::Zero();  ///< see the covariance overload of push_pose
    S zero_sigma = S(0);           ///< sigma of a zero-velocity / zero-rate event
    filter_state post{};
  };

  event& last() noexcept { return history_.last(); }
  const event& last() const noexcept { return history_.last(); }

  status push_pose_impl(std::int64_t t_ns, const quat& map_q_cam, const vec3& map_p_cam,
                        const mat6* cov, pose_outcome* outcome) noexcept {
    if (!initialized_) return status(errc::not_initialized, "eskf: not initialised");
    if (!map_q_cam.coeffs().allFinite() || !map_p_cam.allFinite())
      return status(errc::not_finite, "eskf::push_pose: pose not finite");
    if (std::abs(map_q_cam.norm() - S(1)) > S(1e-3))
      return status(errc::invalid_argument, "eskf::push_pose: quaternion not unit");
    const std::int64_t newest = last().t_ns;
    if (t_ns > newest &&
        static_cast<double>(t_ns - newest) * 1e-9 > static_cast<double>(params_.max_imu_gap))
      return status(errc::time_gap, "eskf::push_pose: pose too far ahead of the IMU");
    return insert_event(
        t_ns,
        [&](event& e) {
          e.kind = event_kind::pose;
          e.outcome = pose_outcome::accepted;
          e.t_ns = t_ns;
          e.pose.q = map_q_cam.normalized();
          e.pose.p = map_p_cam;
          e.has_cov = cov != nullptr;
          e.vetoed = false;
          e.no_veto = false;
          if (cov != nullptr) e.pose_cov = *cov;
        },
        outcome, "eskf::push_pose: older than the history");
  }

  status push_zero(event_kind kind, std::int64_t t_ns, S sigma, pose_outcome* outcome) noexcept {
    if (!initialized_) return status(errc::not_initialized, "eskf: not initialised");
    if (!std::isfinite(sigma))
      return status(errc::not_finite, "eskf::push_zero_*: sigma not finite");
    if (!(sigma > S(0)))
      return status(errc::invalid_argument, "eskf::push_zero_*: sigma not positive");
    const std::int64_t newest = last().t_ns;
    if (t_ns > newest &&
        static_cast<double>(t_ns - newest) * 1e-9 > static_cast<double>(params_.max_imu_gap))
      return status(errc::time_gap, "eskf::push_zero_*: too far ahead of the IMU");
    return insert_event(
        t_ns,
        [&](event& e) {
          e.kind = kind;
          e.outcome = pose_outcome::accepted;
          e.t_ns = t_ns;
          e.has_cov = false;
          e.vetoed = false;
          e.no_veto = false;
          e.zero_sigma = sigma;
        },
        outcome, "eskf::push_zero_*: older than the history");
  }

  status append_imu(const sample_t& s) noexcept {
    event& e = history_.spare();  // the history is untouched until the commit
    e.kind = event_kind::imu;
    e.outcome = pose_outcome::accepted;
    e.t_ns = s.t_ns;
    e.gyro = s.gyro;
    e.accel = s.accel;
    const status st = advance(last().post, e.post, e);
    if (!st.ok()) return st;
    history_.commit_append();
    return status::success();
  }

  /// Inserts the event that `fill(event&)` writes (time `t_ns`, already validated against the
  /// newest event) after every event with time <= t_ns, applies it and replays the newer ones.
  template <class Fill>
  status insert_event(std::int64_t t_ns, const Fill& fill, pose_outcome* outcome,
                      const char* too_old_msg) noexcept {
    auto& h = history_;
    const std::size_t pos = h.insertion_point(t_ns);
    if (pos == 0) return status(errc::too_old, too_old_msg);
    if (pos == h.size()) {
      // The newest event: built straight in the spare slot, nothing to replay.
      event& e = h.spare();
      fill(e);
      const status st = advance(h.at(pos - 1).post, e.post, e);
      if (st != errc::ok && st != errc::rejected_by_gate) return st;  // nothing stored
      h.commit_append();
      return finish_insert(t_ns, st, outcome);
    }
    // A late event: move the newer events up by one (into the spare slot), apply it at its own
    // time and replay the newer events in place.
    h.open_gap(pos);
    event& e = h.at(pos);
    fill(e);
    const status st = advance(h.at(pos - 1).post, e.post, e);
    if (st != errc::ok && st != errc::rejected_by_gate) {
      h.close_gap(pos);
      return st;  // nothing changed
    }
    for (std::size_t i = pos + 1; i <= h.size(); ++i) {
      const status sr = advance(h.at(i - 1).post, h.at(i).post, h.at(i));
      if (sr != errc::ok && sr != errc::rejected_by_gate) {
        // Take the event out again and recompute the old events: bit-identical to before.
        h.close_gap(pos);
        for (std::size_t k = pos; k < h.size(); ++k)
          static_cast<void>(advance(h.at(k - 1).post, h.at(k).post, h.at(k)));
        return status(errc::not_finite, "eskf: replay after a late event failed");
      }
    }
    h.commit_append();
    return finish_insert(t_ns, st, outcome);
  }

  /// After an insertion: carries out a veto the newest state asks for, then reports the
  /// inserted event's outcome (the newest event at time `t_ns`; a veto can change it).
  status finish_insert(std::int64_t t_ns, status st, pose_outcome* outcome) noexcept {
    const bool veto = last().post.veto_ns >= 0;
    if (veto) carry_out_veto();
    std::size_t i = history_.size() - 1;
    while (i > 0 && history_.at(i).t_ns > t_ns) --i;
    const pose_outcome oc = history_.at(i).outcome;
    if (veto)
      st = oc == pose_outcome::rejected
               ? status(errc::rejected_by_gate, "eskf: pose outside the gate")
               : status::success();
    if (outcome != nullptr) *outcome = oc;
    return st;
  }

  /// The veto of a pose during a dropout's return's probation (eskf_params::return_vetoes): a
  /// later pose was gated out against it, so the vetoed pose is marked and the history replayed
  /// from it; the gated-out pose then meets the coasted estimate. When it is refused there too,
  /// or its position jumps further from the coasted estimate than the return's did, the veto
  /// is undone (the return stands, the pose is refused without asking again), as is a veto
  /// whose replay fails. Bounded: each veto is counted in the state, and a return whose
  /// vetoes are spent is not on probation.
  void carry_out_veto() noexcept {
    auto& h = history_;
    for (int k = 0; k <= params_.return_vetoes && last().post.veto_ns >= 0; ++k) {
      const std::int64_t t = last().post.veto_ns;
      std::size_t i = h.size() - 1;
      while (i > 0 && !(h.at(i).kind == event_kind::pose && h.at(i).t_ns == t)) --i;
      if (i == 0 || h.at(i).vetoed) break;  // no longer in the history
      // The pose that asked: the first whose state carries the request (a pose refused earlier
      // in the same probation without asking lies between the two).
      std::size_t j = i + 1;
      while (j < h.size() && !(h.at(j).kind == event_kind::pose && h.at(j).post.veto_ns == t)) ++j;
      if (j == h.size()) break;
      const S return_jump = h.at(i).post.last_jump;  // the return's jump from the coasted estimate
      h.at(i).vetoed = true;
      if (!replay_from(i)) {
        h.at(i).vetoed = false;
        static_cast<void>(replay_from(i));  // bit-identical to before
        break;
      }
      if (h.at(j).outcome == pose_outcome::rejected || !(h.at(j).post.last_jump < return_jump)) {
        // Without the return the asking pose is refused too (the veto would leave the estimate
        // coasting), or it jumps further from the coasted estimate than the return did (an
        // outlier adds its offset to the coast's error: it is the likelier of the two to be
        // wrong). Keep the return; the pose is refused without asking.
        h.at(i).vetoed = false;
        h.at(j).no_veto = true;
        static_cast<void>(replay_from(i));
        break;
      }
    }
    last().post.veto_ns = -1;
  }

  /// Recomputes the events i .. size() - 1 from the state before i; false when one fails.
  bool replay_from(std::size_t i) noexcept {
    auto& h = history_;
    for (std::size_t j = i; j < h.size(); ++j) {
      const status sr = advance(h.at(j - 1).post, h.at(j).post, h.at(j));
      if (sr != errc::ok && sr != errc::rejected_by_gate) return false;
    }
    return true;
  }

  /// `out` = `in` moved forward to the event `ev` with the event applied. A pure function of
  /// (in, ev, params), kept out of line so that in-order steps and replays run the very same
  /// machine code (bit-identical results). `out` must not alias `in`. On `rejected_by_gate`
  /// `out` is the propagated state with the rejection bookkeeping; on another failure of a pose
  /// it is the propagated state; on a non-finite propagation or a non-finite covariance after a
  /// correction it is unusable (the callers never keep a failed `out`).
#if defined(__GNUC__)
  __attribute__((noinline))
#endif
  status
  advance(const filter_state& in, filter_state& out, event& ev) const noexcept {
    const status sp = predict(in, out, ev.t_ns);
    if (!sp.ok()) return sp;
    if (ev.kind == event_kind::imu) {
      out.held_gyro = ev.gyro;
      out.held_accel = ev.accel;
      ++out.stats.imu_samples;
      return status::success();
    }
    if (ev.kind == event_kind::pose)
      return update_pose(out, ev.pose, ev.has_cov ? &ev.pose_cov : nullptr, ev.vetoed, !ev.no_veto,
                         ev.outcome);
    return detail::zero_update<S, Policy>(
        params_, gate3_, out, ev.kind == event_kind::zero_velocity, ev.zero_sigma, ev.outcome);
  }

  /// `out` = `in` propagated to `t_ns` (>= in.t_ns) on the held input. Out of line, shared by
  /// `advance` and `state_at`, so both run the same machine code (bit-identical results).
#if defined(__GNUC__)
  __attribute__((noinline))
#endif
  status
  predict(const filter_state& in, filter_state& out, std::int64_t t_ns) const noexcept {
    const S dt = detail::seconds_between<S>(in.t_ns, t_ns);
    if (dt > S(0)) {
      // The book (everything but P) is copied; P is written once, from in.P (saves a 15x15 copy
      // per step).
      static_cast<typename filter_state::book&>(out) = in;
      propagate(in, out, dt);
    } else {
      out = in;
    }
    out.t_ns = t_ns;
    if (!detail::finite<S>(out.x.p) || !detail::finite<S>(out.x.v) || !detail::finite<S>(out.P))
      return status(errc::not_finite, "eskf: propagation not finite");
    return status::success();
  }

  /// `s` (its book already copied from `in`) propagated over dt; P from in.P into s.P.
  void propagate(const filter_state& in, filter_state& s, S dt) const noexcept {
    const detail::step_terms<S> t = detail::terms_of<S>(in, dt);
    detail::propagate_cov<S>(params_, t, dt, in.P, s.P, Policy{});
    // Nominal state (after the covariance, which linearises at the start of the interval).
    const vec3 acc_w = t.Rmid * t.a + vec3(S(0), S(0), -params_.gravity);
    s.x.p += s.x.v * dt + S(0.5) * dt * dt * acc_w;
    s.x.v += acc_w * dt;
    s.x.q = (s.x.q * t.dq).normalized();
  }

  /// The visual update on `s` (already at the pose's time): the first anchor's vote, the
  /// anchor, the innovation and its gate, a gated-out pose's rules (rejection, divergence
  /// reset, re-anchor or recovery) and the correction. Transactional: nothing in `s` changes
  /// unless the pose is accepted, gated out (only the bookkeeping) or re-anchors; but for a
  /// non-finite P+, which is written in place (the callers discard it).
  status update_pose(filter_state& s, const rigid<S>& map_T_cam, const mat6* map_cov, bool vetoed,
                     bool may_veto, pose_outcome& outcome) const noexcept {
    const rigid<S>& ic = params_.imu_T_cam;
    rigid<S> world_T_imu;
    world_T_imu.q = s.x.q;
    world_T_imu.p = s.x.p;
    const rigid<S> world_T_cam_hat = world_T_imu * ic;
    const rigid<S> candidate = world_T_cam_hat * map_T_cam.inverse();  // anchor it implies
    if (detail::vote_for_first_anchor(params_, s, map_T_cam, world_T_cam_hat, candidate)) {
      outcome = pose_outcome::voting;
      return status::success();
    }
    if (detail::take_anchor_if_due(s, candidate, outcome)) {
      s.return_probation = 0;
      return status::success();
    }
    if (vetoed) {  // a pose on a return's probation that a later pose disagreed with: not applied
      ++s.return_vetoes;
      ++s.stats.return_vetoes;
      ++s.stats.poses_rejected;
      outcome = pose_outcome::rejected;
      return status(errc::rejected_by_gate, "eskf: returning pose vetoed");
    }
    // The innovation: residual, H's blocks, R.
    const rigid<S> world_T_cam = s.world_T_map * map_T_cam;
    const mat3 R = s.x.q.toRotationMatrix();
    const mat3 Ric = ic.q.toRotationMatrix();
    vec6 r;
    detail::pose_residual(world_T_cam, world_T_cam_hat, r);
    s.last_jump = r.template head<3>().norm();
    const mat3 Hpt = -R * hat<S>(ic.p);  // d p_cam / d dtheta
    const mat3 Htt = Ric.transpose();    // d theta_cam / d dtheta
    mat6 Rm = mat6::Zero();
    S vp, vr;
    detail::pose_noise(params_, s, map_cov, Rm, vp, vr);
    // Seconds since the last accepted pose (the coast of a dropout; the rules read it).
    const S coasted = detail::seconds_between<S>(s.last_accepted_ns, s.t_ns);
    // The gate, and the rules for a gated-out pose. `s` changes only by the rules' bookkeeping
    // until the pose is applied; a recovery widens a copy of P and takes the pose.
    const cov_t* P = &s.P;
    cov_t P_wide;  // the widened covariance of a recovery (rare)
    eskf_stats stats = s.stats;
    Eigen::Matrix<S, N, 6> PHt;
    mat6 Sm;
    Eigen::Matrix<S, 6, N> H;
    Eigen::LDLT<mat6> ldlt;
    for (int pass = 0;; ++pass) {
      if (!detail::factor_pose_innovation<S, Policy>(*P, Hpt, Htt, Rm, PHt, H, Sm, ldlt))
        return status(errc::not_positive_definite, "eskf: innovation covariance not PD");
      const S nis = r.dot(ldlt.solve(r));
      s.last_nis = nis;
      if (nis <= gate_ || pass > 0) break;
      if (s.return_probation > 0 && may_veto) {
        // A pose disagrees with the estimate of a return on probation: the last accepted pose
        // had only its own word (or the return's). Ask for its veto (carry_out_veto).
        s.veto_ns = s.last_accepted_ns;
        s.return_probation = 0;
        ++s.stats.poses_rejected;
        outcome = pose_outcome::rejected;
        return status(errc::rejected_by_gate, "eskf: pose outside the gate");
      }
      // The rotation part of the innovation against its own 3-DoF gate (the dropout-return rule).
      bool rotation_agrees = false;
      {
        const mat3 Srr = Sm.template bottomRightCorner<3, 3>();
        const vec3 rr = r.template tail<3>();
        const Eigen::LDLT<mat3> l3(Srr);
        rotation_agrees =
            filter::detail::ldlt_positive_definite<S, 3>(l3) && rr.dot(l3.solve(rr)) <= gate3_;
      }
      const detail::gate_action act =
          detail::on_gated_out(params_, s, map_T_cam, world_T_cam_hat, candidate, r, vp, vr,
                               coasted, R, Ric, rotation_agrees, stats, P_wide);
      if (act == detail::gate_action::recover) {
        P = &P_wide;
        continue;
      }
      s.stats = stats;
      if (act == detail::gate_action::rejected) {
        outcome = pose_outcome::rejected;
        return status(errc::rejected_by_gate, "eskf: pose outside the gate");
      }
      if (act == detail::gate_action::reset) {
        // The run-away estimate may have dragged the biases along: their uncertainty goes back
        // to at least what it was at `initialize`, so the poses can pull them in again.
        for (int i = 0; i < 6; ++i) s.P(9 + i, 9 + i) = std::max(s.P(9 + i, 9 + i), bias_var0_[i]);
        outcome = pose_outcome::reset;
      } else {
        outcome = pose_outcome::reanchored;
      }
      return status::success();
    }
    // Apply: the correction, the adaptive R, the nominal state and the bookkeeping.
    vec15 dx;
    if (!detail::correct_pose<S, Policy>(s, *P, PHt, H, Sm, ldlt, r, Rm, dx))
      return status(errc::not_finite, "eskf: correction not finite");
    const bool recovered = P != &s.P;
    if (detail::adapts_here(params_, s, recovered, coasted))
      detail::adapt_noise(params_, s, r, mat6(Sm - Rm));
    detail::inject<S>(s.x, dx);
    detail::book_acceptance(params_, s, candidate, recovered);
    // A dropout's return is on probation until the next pose is accepted
    // (eskf_params::return_vetoes).
    const bool returned =
        params_.recover_after_coast > S(0) && coasted >= params_.recover_after_coast;
    if (returned) {
      s.return_probation = s.return_vetoes < params_.return_vetoes ? 1 : 0;
    } else if (s.return_probation > 0) {
      if (--s.return_probation == 0) s.return_vetoes = 0;  // confirmed
    } else {
      s.return_vetoes = 0;
    }
    ++stats.poses_accepted;
    s.stats = stats;
    outcome = pose_outcome::accepted;
    return status::success();
  }

  eskf_params<S> params_{};
  S gate_ = S(0);
  S gate3_ = S(0);
  detail::event_history<event, History> history_;
  bool initialized_ = false;
  Eigen::Matrix<S, 6, 1> bias_var0_ =
      Eigen::Matrix<S, 6, 1>::Zero();  ///< P0's bias variances (a divergence reset's floor)
};

}  // namespace quadnav::fusion
