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
/// integral of a constant body-frame force to second order in |w| dt.) The covariance P = F P F^T + Q is computed block-wise on the 3x3 blocks
/// that F actually has (no dense 15x15 triple product); `dense_covariance` selects the plain
/// dense computation of the same filter (the benchmark baseline and the test reference).
///
/// Visual update: the camera pose map_T_cam becomes world_T_cam = world_T_map map_T_cam; the
/// residual is r = [p_meas - (p + R p_ic), Log((R R_ic)^T R_meas)] with H non-zero only in the
/// dp and dtheta columns (structured too). R (measurement noise) is configurable, or adaptive
/// (a Sage-Husa style innovation-based estimate, Mehra 1972), or given per pose as its 6x6
/// covariance in the map frame (`push_pose(t, q, p, covariance)`, order [position, local
/// rotation]). Every update is gated at a chi-square(6) quantile of its own S.
///
/// Zero-motion updates (session 4): `push_zero_velocity` (world velocity = 0, H on the dv
/// block) and `push_zero_rate` (gyro reading = b_g, H on the dbg block) for a robot known to
/// stand still; 3-DoF, chi-square(3) gated, events of the same history as poses (a late pose
/// replays them in order). docs/fusion.md says what the caller supplies.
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
#include "quadnav/fusion/so3.hpp"
#include "quadnav/imu/imu_model.hpp"

namespace quadnav::fusion {

/// Covariance computation policies.
struct structured_covariance {};  ///< block-sparse F and H (default)
struct dense_covariance {};       ///< dense 15x15 F and 6x15 H (baseline, reference)

/// The nominal state.
template <class S>
struct nominal_state {
  using vec3 = Eigen::Matrix<S, 3, 1>;
  vec3 p = vec3::Zero();                                    ///< world_p_imu [m]
  vec3 v = vec3::Zero();                                    ///< world_v_imu [m/s]
  Eigen::Quaternion<S> q = Eigen::Quaternion<S>::Identity();  ///< world_q_imu
  vec3 ba = vec3::Zero();                                   ///< accelerometer bias [m/s^2]
  vec3 bg = vec3::Zero();                                   ///< gyro bias [rad/s]
};

/// A rigid transform a_T_b as rotation and translation.
template <class S>
struct rigid {
  Eigen::Quaternion<S> q = Eigen::Quaternion<S>::Identity();
  Eigen::Matrix<S, 3, 1> p = Eigen::Matrix<S, 3, 1>::Zero();
  rigid inverse() const noexcept {
    rigid r;
    r.q = q.conjugate();
    r.p = -(r.q * p);
    return r;
  }
  friend rigid operator*(const rigid& a, const rigid& b) noexcept {
    rigid r;
    r.q = (a.q * b.q).normalized();
    r.p = a.p + a.q * b.p;
    return r;
  }
};

/// Filter settings. The IMU densities default to the EuRoC datasheet (Kalibr) values; a real
/// platform needs them inflated (docs/fusion.md measured x12 white, x4 walk on EuRoC).
template <class S>
struct eskf_params {
  /// IMU continuous-time densities used for the process noise (already inflated: the effective
  /// noise of a real IMU on a moving platform is several times its datasheet values).
  imu::noise_densities<S> imu{};
  S gravity = S(9.81);                ///< [m/s^2]
  rigid<S> imu_T_cam{};               ///< camera to IMU (Kalibr T_imu_cam)
  S pose_position_sigma = S(0.005);   ///< visual position noise, 1 sigma per axis [m]
  S pose_rotation_sigma = S(0.005);   ///< visual rotation noise, 1 sigma per axis [rad]
  bool adaptive_noise = false;        ///< estimate R from the innovations instead
  S adaptive_forgetting = S(0.05);    ///< weight of a new innovation in the adaptive estimate
  S adaptive_min_sigma = S(0.001);    ///< floor of the adaptive position/rotation sigma
  S adaptive_max_sigma = S(0.10);     ///< ceiling
  S gate_probability = S(0.999);      ///< chi-square(6) gate; >= 1 disables the gate
  S vibration_accel_psd = S(0);       ///< extra white acceleration (gait vibration) [m^2/s^3]
  S max_imu_gap = S(0.05);            ///< largest accepted IMU period [s]
  /// Consecutive gated-out poses that agree with each other (see below) before the filter
  /// acts on them: it either recovers (widens P by the disagreement and takes the pose) or,
  /// for a large disagreement, re-anchors (new world_T_map).
  int reanchor_after = 3;
  /// The first gated-out pose after at least this long without an accepted pose (a dropout's
  /// return; no rejection in between) is a recovery at once, not the first of `reanchor_after`.
  /// A coasted error on a real IMU can end far outside P (a 2-s dark stretch on EuRoC V1_02:
  /// 0.56 m against a 1-sigma of 0.08 m, docs/fusion.md), and waiting for agreement leaves
  /// the estimate that far off for two more frames. One pose alone never re-anchors: a
  /// re-anchor still needs `reanchor_after` agreeing poses. 0 switches the rule off.
  S recover_after_coast = S(0.5);  ///< [s]
  S reanchor_position_tolerance = S(0.05);  ///< agreement of the rejected poses' anchors [m]
  S reanchor_rotation_tolerance = S(0.03);  ///< ... [rad]
  /// A consistent disagreement larger than this is a new map (re-anchor); a smaller one is the
  /// filter's own error (coasting through a dropout, an overconfident P) or a relocalisation
  /// step of the VO's drift in the same map, and is recovered from. Chosen by measurement
  /// (docs/fusion.md): decimetres / several degrees, well above a 2-s coast on a real IMU and
  /// the VO's relocalisation steps (2 cm / 10 mrad per axis), well below a map reset.
  S reanchor_min_jump_position = S(0.25);   ///< [m]
  S reanchor_min_jump_rotation = S(0.10);   ///< [rad]
  /// After coasting (no accepted pose for a while) the position limit grows by
  /// a c^2 / 2 with c the coasting time: the unmodelled acceleration error of dead reckoning.
  /// On EuRoC even dead reckoning from the TRUE state and biases drifts 6-20 cm in 2 s
  /// (docs/fusion.md); 0.25 m/s^2 allows 0.75 m after a 2-s dropout.
  S reanchor_coast_accel = S(0.25);         ///< [m/s^2]
  /// Poses whose implied anchors must agree (within the reanchor tolerances, judged at the
  /// camera like a re-anchor) before the FIRST anchor is taken from poses; the poses of the
  /// vote are counted (`eskf_stats::poses_voting`) but not applied. The first pose alone
  /// sets the frame of everything after it: an outlier there (a pose tilted by 7 degrees on
  /// the real MH_01 IMU, docs/fusion.md) tilts the map against gravity, and the estimate runs
  /// away before the re-anchor rule can act. 1 is the old rule (the first pose anchors).
  /// `set_anchor` and a re-anchor after `reset_map` do not vote (a known alignment; the first
  /// pose of a new VO map is its origin, measured against a running estimate).
  int anchor_votes = 3;
  /// Divergence reset. A run-away estimate gates out every pose, and since agreement between
  /// rejections is judged through the estimate, it never comes: the filter would coast on (seen
  /// on the real MH_01 IMU from a hand-held start: 72093x the visual error; docs/fusion.md).
  /// The reset fires on a gated-out pose when, since the last GOOD pose (accepted under a
  /// confirmed anchor without a recovery), `reset_after` seconds and at least
  /// `reset_min_poses` poses have passed, an anchor has been confirmed (or set), the pose is
  /// not a dropout's return, it is more than `reset_min_error` from the estimate, and the last
  /// three gated-out poses move smoothly in the map frame (second difference under
  /// `reset_max_accel`: a running VO, not garbage). The filter then returns to the last
  /// confirmed anchor, takes position and attitude from the pose and velocity from the last
  /// two, keeps the biases and their covariance, and resets the rest of P
  /// (`eskf_stats::divergence_resets`). A self-consistent re-anchor (a new VO map) restarts the
  /// watch and forgets the old confirmed anchor. `reset_min_error` keeps a filter that is right
  /// to refuse a bad VO (a night stretch of the rendered patrol, seed 2: decimetres off for
  /// over a second) from being reset onto it; a run-away estimate leaves the poses by metres.
  /// `reset_after = 0` switches the rule off.
  S reset_min_error = S(1.0);   ///< [m]
  S reset_after = S(1.0);       ///< [s]
  int reset_min_poses = 5;
  S reset_max_accel = S(20.0);  ///< [m/s^2] (second difference of 20-Hz poses)
  /// Zero-velocity recovery. After this many consecutive gated-out `push_zero_velocity`
  /// updates (none accepted in between), the next gated-out one widens the velocity block of P
  /// by its innovation (per axis, r_i^2) and is applied (`eskf_stats::zero_velocity_recovered`).
  /// For a caller that KNOWS the robot stands (a commanded stand, feet loaded): then a
  /// persistent disagreement is the filter's own velocity error, not motion. Without it, a
  /// velocity that coasted outside its covariance through a long VO loss gates out every
  /// zero-velocity update, and the estimate runs away while the robot stands (the rendered
  /// image loop at light 0.01, seed 1: 2.3 m/s estimated against a 1-sigma of 0.17 m/s at
  /// the first stand, 449 m away 30 s later; docs/fusion.md). 0 (the default) switches it
  /// off: a stance DETECTED from the IMU can be wrong, and the gate is its check.
  int zero_velocity_recover_after = 0;
  /// The recovery's attitude widening in tilt (roll/pitch), as a share of the rotation
  /// disagreement's horizontal part (yaw is always widened by its vertical part). 1 widens tilt
  /// by its whole disagreement, like the rule to session 9 (which spread the squared norm of
  /// the whole disagreement over the three axes). 0 (default): tilt
  /// only by the pose's own noise. The IMU's tilt is held by gravity whenever poses arrive, so
  /// a tilt disagreement beyond P is the VO's. Measured (docs/fusion.md, session 10): on the
  /// rendered image loop at light 0.01 (seed 1) three recoveries on tilted night poses took
  /// the tilt from 8 to 95 mrad, 0.93 m/s^2 of gravity into the horizontal, and the estimate
  /// ran away from the robot when the VO was lost. In [0, 1].
  S recover_tilt = S(0);
};

/// Counters kept by the filter (part of its state, so a replay recounts consistently).
struct eskf_stats {
  std::uint32_t imu_samples = 0;
  std::uint32_t poses_accepted = 0;
  std::uint32_t poses_rejected = 0;  ///< gated out (includes those that triggered a re-anchor)
  std::uint32_t reanchors = 0;       ///< anchor re-set after a jump or a map reset
  std::uint32_t poses_voting = 0;    ///< not applied: spent agreeing on the first anchor
  std::uint32_t divergence_resets = 0;  ///< re-initialised from the poses (eskf_params::reset_after)
  std::uint32_t recoveries = 0;      ///< covariance widened after consistent small rejections
  std::uint32_t zero_velocity_accepted = 0;  ///< `push_zero_velocity` updates applied
  std::uint32_t zero_velocity_rejected = 0;  ///< ... gated out (the robot was moving)
  std::uint32_t zero_velocity_recovered = 0;  ///< ... applied after widening P (zero_velocity_recover_after)
  std::uint32_t zero_rate_accepted = 0;      ///< `push_zero_rate` updates applied
  std::uint32_t zero_rate_rejected = 0;      ///< ... gated out (the robot was turning)
};

/// What happened to one pose.
/// `voting`: before the first anchor, a pose that counted towards it (eskf_params::anchor_votes)
/// and was not applied.
/// `reset`: the pose re-initialised a run-away estimate (eskf_params::reset_after).
enum class pose_outcome : std::uint8_t { accepted, anchored, rejected, reanchored, voting, reset };

/// The result of a static initialisation.
template <class S>
struct static_init {
  Eigen::Quaternion<S> q = Eigen::Quaternion<S>::Identity();  ///< world_q_imu, yaw 0
  Eigen::Matrix<S, 3, 1> gyro_bias = Eigen::Matrix<S, 3, 1>::Zero();
  S accel_norm_std = S(0);  ///< spread of |a| over the interval [m/s^2]
  S gyro_std = S(0);        ///< spread of the gyro over the interval [rad/s]
};

/// Static initialisation from a still interval: the mean accelerometer gives the gravity
/// direction (roll and pitch; yaw is set to 0), the mean gyro the gyro bias. Fails with
/// `empty_input` (fewer than 20 samples) or `not_converged` (not still: the spread of |a|
/// exceeds `max_accel_std` or of the gyro `max_gyro_std`). No allocation.
template <class S>
inline expected<static_init<S>> initialize_static(span<const imu::imu_sample<S>> samples,
                                                  S max_accel_std = S(0.3),
                                                  S max_gyro_std = S(0.05)) noexcept {
  using vec3 = Eigen::Matrix<S, 3, 1>;
  if (samples.size() < 20) return status(errc::empty_input, "initialize_static: too few samples");
  vec3 ma = vec3::Zero(), mg = vec3::Zero();
  double mn = 0;
  for (const auto& s : samples) {
    if (!s.finite()) return status(errc::not_finite, "initialize_static: a sample is not finite");
    ma += s.accel;
    mg += s.gyro;
    mn += static_cast<double>(s.accel.norm());
  }
  const S n = static_cast<S>(samples.size());
  ma /= n;
  mg /= n;
  mn /= static_cast<double>(samples.size());
  double va = 0, vg = 0;
  for (const auto& s : samples) {
    const double d = static_cast<double>(s.accel.norm()) - mn;
    va += d * d;
    vg += static_cast<double>((s.gyro - mg).squaredNorm());
  }
  static_init<S> out;
  out.accel_norm_std = static_cast<S>(std::sqrt(va / static_cast<double>(samples.size())));
  out.gyro_std = static_cast<S>(std::sqrt(vg / (3.0 * static_cast<double>(samples.size()))));
  if (out.accel_norm_std > max_accel_std || out.gyro_std > max_gyro_std)
    return status(errc::not_converged, "initialize_static: the interval is not still");
  // world_R_imu maps the measured "up" (mean specific force) to world +z.
  out.q = Eigen::Quaternion<S>::FromTwoVectors(ma.normalized(), vec3::UnitZ());
  // Remove yaw: keep only the tilt (rotate about world z so that the imu x axis has no y part).
  const vec3 x_w = out.q * vec3::UnitX();
  const S yaw = std::atan2(x_w.y(), x_w.x());
  out.q = (Eigen::Quaternion<S>(Eigen::AngleAxis<S>(-yaw, vec3::UnitZ())) * out.q).normalized();
  out.gyro_bias = mg;
  return out;
}

/// The complete mutable state of an `eskf` (what a replay restores). A new field must also be
/// copied in `eskf::copy_all_but_covariance` (the propagation's copy, which skips P).
template <class S>
struct eskf_state {
  using vec3 = Eigen::Matrix<S, 3, 1>;
  std::int64_t t_ns = 0;
  nominal_state<S> x{};
  Eigen::Matrix<S, 15, 15> P = Eigen::Matrix<S, 15, 15>::Identity();
  vec3 held_gyro = vec3::Zero();  ///< the IMU input held over the current interval
  vec3 held_accel = vec3::Zero();
  rigid<S> world_T_map{};
  bool anchored = false;
  bool reset_requested = false;
  std::int64_t last_accepted_ns = 0;  ///< time of the last accepted (or anchoring) pose
  S adaptive_var_p = S(0), adaptive_var_r = S(0);
  int rejections_in_row = 0;
  int accepted_since_anchor = 0;  ///< poses accepted under the current anchor (capped)
  rigid<S> last_candidate{};  ///< the anchor the last rejected pose implied
  rigid<S> vote_candidate{};  ///< the anchor the last voting pose implied
  int votes = 0;              ///< agreeing poses so far in the vote for the first anchor
  // The divergence watch (eskf_params::reset_after): poses since the last GOOD one (accepted
  // without a recovery under a confirmed anchor) and its time, the map positions and times of
  // the last two gated-out poses, and the last confirmed anchor.
  int poses_since_good = 0;
  std::int64_t last_good_ns = 0;
  bool have_confirmed_anchor = false;
  rigid<S> confirmed_anchor{};  ///< the last anchor that reanchor_after accepted poses confirmed
  vec3 rejected_map_p[2] = {vec3::Zero(), vec3::Zero()};
  std::int64_t rejected_ns[2] = {0, 0};
  int zero_velocity_rejections_in_row = 0;  ///< see eskf_params::zero_velocity_recover_after
  eskf_stats stats{};
};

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
  /// `invalid_argument` for non-positive noise or a non-unit extrinsic rotation.
  status set_params(const eskf_params<S>& p) noexcept {
    if (!p.imu.valid() || !(p.pose_position_sigma > S(0)) || !(p.pose_rotation_sigma > S(0)) ||
        !(p.max_imu_gap > S(0)) || !(p.gravity > S(0)) || !(p.vibration_accel_psd >= S(0)) ||
        std::abs(p.imu_T_cam.q.norm() - S(1)) > S(1e-3) || !p.imu_T_cam.p.allFinite() ||
        p.reanchor_after < 1 || p.anchor_votes < 1 || !(p.reset_after >= S(0)) || p.reset_min_poses < 3 ||
        !(p.reset_max_accel > S(0)) || !(p.reset_min_error >= S(0)) || !(p.recover_after_coast >= S(0)) || !(p.adaptive_min_sigma > S(0)) ||
        !(p.adaptive_max_sigma >= p.adaptive_min_sigma) || !(p.reanchor_coast_accel >= S(0)) || p.zero_velocity_recover_after < 0 ||
        !(p.recover_tilt >= S(0) && p.recover_tilt <= S(1)))
      return status(errc::invalid_argument, "eskf: invalid parameters");
    params_ = p;
    params_.imu_T_cam.q.normalize();
    gate_ = p.gate_probability >= S(1)
                ? std::numeric_limits<S>::infinity()
                : static_cast<S>(filter::chi_square_quantile(static_cast<double>(p.gate_probability), 6.0));
    gate3_ = p.gate_probability >= S(1)
                 ? std::numeric_limits<S>::infinity()
                 : static_cast<S>(filter::chi_square_quantile(static_cast<double>(p.gate_probability), 3.0));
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
    head_ = 0;
    count_ = 0;
    event& e = slot(count_++);
    e.kind = event_kind::imu;
    e.t_ns = first.t_ns;
    e.gyro = first.gyro;
    e.accel = first.accel;
    e.post = s;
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
  std::size_t history_size() const noexcept { return count_; }
  static constexpr std::size_t history_capacity() noexcept { return History; }
  /// The gate threshold in use (chi-square(6) quantile).
  S gate_threshold() const noexcept { return gate_; }
  /// The gate threshold of the 3-DoF zero-velocity / zero-rate updates (chi-square(3) quantile
  /// of the same `gate_probability`).
  S zero_update_gate_threshold() const noexcept { return gate3_; }

  /// Fixes the anchor world_T_map (a known map alignment) instead of taking it from the first
  /// pose. Not replayed into the past. Fails with `not_initialized` / `not_finite`.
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
    return status::success();
  }

  /// Declares that the VO has reset its map: the next pose re-anchors.
  void reset_map() noexcept {
    if (initialized_) last().post.reset_requested = true;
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
    if (s.t_ns <= t_last) return status(errc::out_of_order, "eskf::bridge_gap: time not increasing");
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
      return status(errc::not_positive_definite, "eskf::push_pose: covariance not positive definite");
    return push_pose_impl(t_ns, map_q_cam, map_p_cam, &C, outcome);
  }

  /// Convenience: the covariance overload with the camera pose as a `rigid`.
  status push_pose(std::int64_t t_ns, const rigid<S>& map_T_cam, const mat6& covariance,
                   pose_outcome* outcome = nullptr) noexcept {
    return push_pose(t_ns, map_T_cam.q, map_T_cam.p, covariance, outcome);
  }

 private:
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
        t_ns, [&](event& e) { set_pose_event(e, t_ns, map_q_cam, map_p_cam, cov); }, outcome,
        "eskf::push_pose: older than the history");
  }

  /// Inserts the event that `fill(event&)` writes (time `t_ns`, already validated against the
  /// newest event) after every event with time <= t_ns, applies it and replays the newer ones.
  template <class Fill>
  status insert_event(std::int64_t t_ns, const Fill& fill, pose_outcome* outcome, const char* too_old_msg) noexcept {
    // Insertion point: after every event with time <= t_ns.
    std::size_t pos = count_;
    while (pos > 0 && at(pos - 1).t_ns > t_ns) --pos;
    if (pos == 0) return status(errc::too_old, too_old_msg);
    if (pos == count_) {
      // The newest event: built straight in the spare slot, nothing to replay.
      event& e = at(count_);
      fill(e);
      const status st = advance(at(pos - 1).post, e.post, e);
      if (st != errc::ok && st != errc::rejected_by_gate) return st;  // nothing stored
      const pose_outcome oc = e.outcome;
      commit_append();
      if (outcome != nullptr) *outcome = oc;
      return st;
    }
    // A late pose: move the newer events up by one (into the spare slot), apply the pose at its
    // own time and replay the newer events in place.
    for (std::size_t i = count_; i > pos; --i) at(i) = at(i - 1);
    event& e = at(pos);
    fill(e);
    const status st = advance(at(pos - 1).post, e.post, e);
    if (st != errc::ok && st != errc::rejected_by_gate) {
      for (std::size_t i = pos; i < count_; ++i) at(i) = at(i + 1);
      return st;  // nothing changed
    }
    for (std::size_t i = pos + 1; i <= count_; ++i) {
      const status sr = advance(at(i - 1).post, at(i).post, at(i));
      if (sr != errc::ok && sr != errc::rejected_by_gate) {
        // Take the pose out again and recompute the old events: bit-identical to before.
        for (std::size_t k = pos; k < count_; ++k) at(k) = at(k + 1);
        for (std::size_t k = pos; k < count_; ++k)
          static_cast<void>(advance(at(k - 1).post, at(k).post, at(k)));
        return status(errc::not_finite, "eskf: replay after a late event failed");
      }
    }
    const pose_outcome oc = at(pos).outcome;
    commit_append();
    if (outcome != nullptr) *outcome = oc;
    return st;
  }

 public:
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
  [[nodiscard]] status push_zero_rate(std::int64_t t_ns, S sigma_rate, pose_outcome* outcome = nullptr) noexcept {
    return push_zero(event_kind::zero_rate, t_ns, sigma_rate, outcome);
  }

  /// Convenience: the same with the camera pose as a `rigid`.
  status push_pose(std::int64_t t_ns, const rigid<S>& map_T_cam, pose_outcome* outcome = nullptr) noexcept {
    return push_pose(t_ns, map_T_cam.q, map_T_cam.p, outcome);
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
    if (t_ns < at(0).t_ns) return status(errc::too_old, "eskf::state_at: older than the history");
    if (t_ns > last().t_ns) return status(errc::time_gap, "eskf::state_at: after the newest event");
    // The last event with time <= t_ns (binary search over the logical indices).
    std::size_t lo = 0, hi = count_;  // invariant: at(lo).t_ns <= t_ns, answer in [lo, hi)
    while (hi - lo > 1) {
      const std::size_t mid = lo + (hi - lo) / 2;
      if (at(mid).t_ns <= t_ns)
        lo = mid;
      else
        hi = mid;
    }
    const filter_state& base = at(lo).post;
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

  /// Time of the oldest event in the history (the earliest time `state_at` answers) [ns].
  std::int64_t history_begin_ns() const noexcept { return initialized_ ? at(0).t_ns : 0; }

  /// The error-state Jacobian F and the process noise Q of one propagation step from `s` over
  /// `dt` (for tests and the dense policy).
  void transition(const filter_state& s, S dt, cov_t& F, cov_t& Q) const noexcept {
    fill_transition(terms_of(s, dt), dt, F);
    Q.setZero();
    add_noise(Q, dt);
  }

  /// One covariance propagation P <- F P F^T + Q for the state `s` over `dt`, by the policy
  /// (exposed for the structured == dense test and the benchmark).
  void propagate_covariance(const filter_state& s, S dt, cov_t& P) const noexcept {
    const cov_t P_in = P;
    propagate_cov(terms_of(s, dt), dt, P_in, P, Policy{});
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
    mat6 pose_cov = mat6::Zero();  ///< see the covariance overload of push_pose
    S zero_sigma = S(0);           ///< sigma of a zero-velocity / zero-rate event
    filter_state post{};
  };

  // The ring holds History + 1 slots: logical index count_ is always free (the spare slot),
  // so a new event is built in place and committed only when it succeeded.
  static constexpr std::size_t Slots = History + 1;
  event& slot(std::size_t logical) noexcept { return ring_[(head_ + logical) % Slots]; }
  event& at(std::size_t i) noexcept { return ring_[(head_ + i) % Slots]; }
  const event& at(std::size_t i) const noexcept { return ring_[(head_ + i) % Slots]; }
  event& last() noexcept { return at(count_ - 1); }
  const event& last() const noexcept { return at(count_ - 1); }

  /// Makes the event in the spare slot (logical index count_) part of the history, dropping
  /// the oldest event when the history is full.
  void commit_append() noexcept {
    if (count_ == History)
      head_ = (head_ + 1) % Slots;
    else
      ++count_;
  }

  static void set_pose_event(event& e, std::int64_t t_ns, const quat& q, const vec3& p,
                             const mat6* cov) noexcept {
    e.kind = event_kind::pose;
    e.outcome = pose_outcome::accepted;
    e.t_ns = t_ns;
    e.pose.q = q.normalized();
    e.pose.p = p;
    e.has_cov = cov != nullptr;
    if (cov != nullptr) e.pose_cov = *cov;
  }

  status append_imu(const sample_t& s) noexcept {
    event& e = at(count_);  // the spare slot: the history is untouched until the commit
    e.kind = event_kind::imu;
    e.outcome = pose_outcome::accepted;
    e.t_ns = s.t_ns;
    e.gyro = s.gyro;
    e.accel = s.accel;
    const status st = advance(last().post, e.post, e);
    if (!st.ok()) return st;
    commit_append();
    return status::success();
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
  status advance(const filter_state& in, filter_state& out, event& ev) const noexcept {
    const status sp = predict(in, out, ev.t_ns);
    if (!sp.ok()) return sp;
    if (ev.kind == event_kind::imu) {
      out.held_gyro = ev.gyro;
      out.held_accel = ev.accel;
      ++out.stats.imu_samples;
      return status::success();
    }
    if (ev.kind == event_kind::pose)
      return update_pose(out, ev.pose, ev.has_cov ? &ev.pose_cov : nullptr, ev.outcome);
    return update_zero(out, ev.kind == event_kind::zero_velocity, ev.zero_sigma, ev.outcome);
  }

  status push_zero(event_kind kind, std::int64_t t_ns, S sigma, pose_outcome* outcome) noexcept {
    if (!initialized_) return status(errc::not_initialized, "eskf: not initialised");
    if (!std::isfinite(sigma)) return status(errc::not_finite, "eskf::push_zero_*: sigma not finite");
    if (!(sigma > S(0))) return status(errc::invalid_argument, "eskf::push_zero_*: sigma not positive");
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
          e.zero_sigma = sigma;
        },
        outcome, "eskf::push_zero_*: older than the history");
  }

  /// Folds an error-state correction dx = [dp, dv, dtheta, dba, dbg] into the nominal state:
  /// additive but for the attitude, R <- R Exp(dtheta) (the local error of the file comment).
  /// Always inlined (the machine code of the in-place version; see joseph_expanded).
  static EIGEN_ALWAYS_INLINE void inject(nominal_state<S>& x, const vec15& dx) noexcept {
    x.p += dx.template segment<3>(0);
    x.v += dx.template segment<3>(3);
    x.q = (x.q * so3_exp<S>(vec3(dx.template segment<3>(6)))).normalized();
    x.ba += dx.template segment<3>(9);
    x.bg += dx.template segment<3>(12);
  }

  /// The 3-DoF update y = 0 on the velocity (`velocity`) or y = w_m - b_g = 0 on the gyro
  /// bias, H = [0 .. I3 .. 0] selecting the error block k (3 or 12); gated at chi-square(3).
  /// On `s` (already at the event's time); transactional like `update_pose`.
  status update_zero(filter_state& s, bool velocity, S sigma, pose_outcome& outcome) const noexcept {
    const int k = velocity ? 3 : 12;
    const vec3 r = velocity ? vec3(-s.x.v) : vec3(s.held_gyro - s.x.bg);
    const S var = sigma * sigma;
    Eigen::Matrix<S, N, 3> PHt;
    mat3 Sm;
    Eigen::Matrix<S, 3, N> H;
    if constexpr (std::is_same_v<Policy, dense_covariance>) {
      H.setZero();
      H.template middleCols<3>(k).setIdentity();
    }
    Eigen::LDLT<mat3> ldlt;
    // P H^T and the innovation covariance H P H^T + var I (symmetrised) from the current s.P,
    // and its factorisation; false when it is not positive definite.
    auto factor_innovation = [&]() -> bool {
      if constexpr (std::is_same_v<Policy, dense_covariance>) {
        PHt.noalias() = s.P * H.transpose();
        Sm.noalias() = H * PHt;
      } else {
        PHt = s.P.template middleCols<3>(k);
        Sm = s.P.template block<3, 3>(k, k);
      }
      Sm.diagonal().array() += var;
      Sm = S(0.5) * (Sm + Sm.transpose()).eval();
      ldlt.compute(Sm);
      return filter::detail::ldlt_positive_definite<S, 3>(ldlt);
    };
    if (!factor_innovation())
      return status(errc::not_positive_definite, "eskf: zero-update innovation covariance not PD");
    const S nis = r.dot(ldlt.solve(r));
    last_nis_ = nis;
    bool recovered = false;
    if (!(nis <= gate3_)) {
      const int after = params_.zero_velocity_recover_after;
      if (!velocity || after == 0 || s.zero_velocity_rejections_in_row < after) {
        ++(velocity ? s.stats.zero_velocity_rejected : s.stats.zero_rate_rejected);
        if (velocity) ++s.zero_velocity_rejections_in_row;
        outcome = pose_outcome::rejected;
        return status(errc::rejected_by_gate, "eskf: zero-motion update outside the gate");
      }
      // Recovery (the robot is known to stand): the velocity error is the filter's own. Widen
      // the velocity variances by the innovation, so the update pulls the estimate to rest.
      for (int i = 0; i < 3; ++i) s.P(3 + i, 3 + i) += r(i) * r(i);
      if (!factor_innovation())
        return status(errc::not_positive_definite, "eskf: zero-update innovation covariance not PD");
      recovered = true;
    }
    const Eigen::Matrix<S, N, 3> K = filter::detail::gain_small<S, N, 3>(PHt, ldlt);
    const vec15 dx = K * r;
    if (!finite(dx)) return status(errc::not_finite, "eskf: zero-update correction not finite");
    if constexpr (std::is_same_v<Policy, dense_covariance>) {
      cov_t Pn;
      filter::detail::joseph_dense<S, N, 3>(s.P, K, H, var * K, Pn);
      s.P = Pn;
    } else {
      // Joseph form, expanded, written in place as the pose update does.
      filter::detail::joseph_expanded<S, N, 3>(s.P, PHt, K, Sm, s.P);
    }
    // A non-finite P+ leaves `s` unusable, which the callers discard (see `advance`).
    if (!finite(s.P)) return status(errc::not_finite, "eskf: zero-update correction not finite");
    inject(s.x, dx);
    ++(velocity ? s.stats.zero_velocity_accepted : s.stats.zero_rate_accepted);
    if (recovered) ++s.stats.zero_velocity_recovered;
    if (velocity) s.zero_velocity_rejections_in_row = 0;
    outcome = pose_outcome::accepted;  // as a pose's recovery: counted, and applied
    return status::success();
  }

  /// `out` = `in` propagated to `t_ns` (>= in.t_ns) on the held input. Out of line, shared by
  /// `advance` and `state_at`, so both run the same machine code (bit-identical results).
#if defined(__GNUC__)
  __attribute__((noinline))
#endif
  status predict(const filter_state& in, filter_state& out, std::int64_t t_ns) const noexcept {
    const S dt = static_cast<S>(static_cast<double>(t_ns - in.t_ns) * 1e-9);
    if (dt > S(0)) {
      // Everything but P is copied; P is written once, from in.P (saves a 15x15 copy per step).
      copy_all_but_covariance(in, out);
      propagate(in, out, dt);
    } else {
      out = in;
    }
    out.t_ns = t_ns;
    if (!finite(out.x.p) || !finite(out.x.v) || !finite(out.P))
      return status(errc::not_finite, "eskf: propagation not finite");
    return status::success();
  }

  /// True when every coefficient is finite: x * 0 is 0 for a finite x and NaN otherwise, so the
  /// sum is 0 exactly when all are finite. A vectorised reduction without branches (Eigen's
  /// allFinite compiles to a scalar compare-and-branch loop: 17 % of a push_imu, perf).
  template <class Derived>
  static bool finite(const Eigen::MatrixBase<Derived>& m) noexcept {
    return (m.array() * S(0)).sum() == S(0);
  }

  void add_noise(cov_t& P, S dt) const noexcept {
    const S qv = params_.imu.velocity_variance(dt) + params_.vibration_accel_psd * dt;
    const S qt = params_.imu.angle_variance(dt);
    const S qa = params_.imu.accel_bias_variance(dt);
    const S qg = params_.imu.gyro_bias_variance(dt);
    for (int i = 0; i < 3; ++i) {
      P(3 + i, 3 + i) += qv;
      P(6 + i, 6 + i) += qt;
      P(9 + i, 9 + i) += qa;
      P(12 + i, 12 + i) += qg;
    }
  }

  /// What one propagation step needs, computed once per step: the bias-corrected inputs, the
  /// midpoint attitude R_mid = R Exp(w dt / 2), the Jacobian blocks W = d(R_mid a)/d(-dtheta)
  /// = R_mid [a]x Exp(w dt / 2)^T and C = Exp(w dt)^T, and the end rotation Exp(w dt).
  struct step_terms {
    vec3 a, w;
    mat3 Rmid, W, C;
    quat dq;
  };
  static step_terms terms_of(const filter_state& s, S dt) noexcept {
    step_terms t;
    t.a = s.held_accel - s.x.ba;
    t.w = s.held_gyro - s.x.bg;
    const quat half = so3_exp<S>(vec3(S(0.5) * dt * t.w));
    t.dq = half * half;  // Exp(w dt) = Exp(w dt / 2)^2: one sin/cos per step instead of two
    t.Rmid = (s.x.q * half).toRotationMatrix();
    t.W.noalias() = t.Rmid * hat<S>(t.a) * half.toRotationMatrix().transpose();
    t.C = t.dq.toRotationMatrix().transpose();
    return t;
  }

  /// Every member of eskf_state except P (keep in step with eskf_state).
  static void copy_all_but_covariance(const filter_state& in, filter_state& out) noexcept {
    out.t_ns = in.t_ns;
    out.x = in.x;
    out.held_gyro = in.held_gyro;
    out.held_accel = in.held_accel;
    out.world_T_map = in.world_T_map;
    out.anchored = in.anchored;
    out.reset_requested = in.reset_requested;
    out.last_accepted_ns = in.last_accepted_ns;
    out.adaptive_var_p = in.adaptive_var_p;
    out.adaptive_var_r = in.adaptive_var_r;
    out.rejections_in_row = in.rejections_in_row;
    out.accepted_since_anchor = in.accepted_since_anchor;
    out.last_candidate = in.last_candidate;
    out.vote_candidate = in.vote_candidate;
    out.votes = in.votes;
    out.poses_since_good = in.poses_since_good;
    out.last_good_ns = in.last_good_ns;
    out.have_confirmed_anchor = in.have_confirmed_anchor;
    out.confirmed_anchor = in.confirmed_anchor;
    for (int i = 0; i < 2; ++i) {
      out.rejected_map_p[i] = in.rejected_map_p[i];
      out.rejected_ns[i] = in.rejected_ns[i];
    }
    out.zero_velocity_rejections_in_row = in.zero_velocity_rejections_in_row;
    out.stats = in.stats;
  }

  /// `s` (all but P already copied from `in`) propagated over dt; P from in.P into s.P.
  void propagate(const filter_state& in, filter_state& s, S dt) const noexcept {
    const step_terms t = terms_of(in, dt);
    propagate_cov(t, dt, in.P, s.P, Policy{});
    // Nominal state (after the covariance, which linearises at the start of the interval).
    const vec3 acc_w = t.Rmid * t.a + vec3(S(0), S(0), -params_.gravity);
    s.x.p += s.x.v * dt + S(0.5) * dt * dt * acc_w;
    s.x.v += acc_w * dt;
    s.x.q = (s.x.q * t.dq).normalized();
  }

  void fill_transition(const step_terms& t, S dt, cov_t& F) const noexcept {
    F.setIdentity();
    F.template block<3, 3>(0, 3) = mat3::Identity() * dt;
    F.template block<3, 3>(0, 6) = -S(0.5) * dt * dt * t.W;
    F.template block<3, 3>(0, 9) = -S(0.5) * dt * dt * t.Rmid;
    F.template block<3, 3>(3, 6) = -dt * t.W;
    F.template block<3, 3>(3, 9) = -dt * t.Rmid;
    F.template block<3, 3>(6, 6) = t.C;
    F.template block<3, 3>(6, 12) = -mat3::Identity() * dt;
  }

  // Block-wise F P F^T + Q: F differs from I only in the blocks (p,v), (p,th), (p,ba), (v,th),
  // (v,ba), (th,th), (th,bg) (see `transition`), and its bias rows are the identity. With
  // P = [[A, B], [B^T, D]] (navigation 9, biases 6) and F = [[Fn, Fb], [0, I]]:
  // M = [Fn Fb] P (9 x 15), P+ = [[M [Fn Fb]^T, M_b], [M_b^T, D]] + Q with M_b = M's bias
  // columns, so the bias block is untouched and only the top 9 rows are computed.
  void propagate_cov(const step_terms& t, S dt, const cov_t& P, cov_t& Po, structured_covariance) const noexcept {
    const mat3& W = t.W;
    const mat3& R = t.Rmid;
    const mat3& C = t.C;
    const S h = S(0.5) * dt * dt;
    Eigen::Matrix<S, 9, N> M;
    // Rows: M = (F P) rows 0..8.
    Eigen::Matrix<S, 3, N> T;
    T.noalias() = W * P.template middleRows<3>(6);
    T.noalias() += R * P.template middleRows<3>(9);
    M.template middleRows<3>(0) = P.template middleRows<3>(0) + dt * P.template middleRows<3>(3) - h * T;
    M.template middleRows<3>(3) = P.template middleRows<3>(3) - dt * T;
    M.template middleRows<3>(6).noalias() = C * P.template middleRows<3>(6);
    M.template middleRows<3>(6) -= dt * P.template middleRows<3>(12);
    // Columns of M F^T, only the block upper triangle of the 9x9 navigation part (session 4):
    // (p, p), (p..v, v), (p..th, th); the lower blocks are their transposes (P+ is symmetric),
    // the diagonal blocks are symmetrised. Columns 9..14 of M F^T are M's own.
    Eigen::Matrix<S, 6, 3> U;
    U.noalias() = M.template block<6, 3>(0, 6) * W.transpose();
    U.noalias() += M.template block<6, 3>(0, 9) * R.transpose();
    Po.template block<3, 3>(0, 0) = M.template block<3, 3>(0, 0) + dt * M.template block<3, 3>(0, 3) -
                                    h * U.template topRows<3>();
    Po.template block<6, 3>(0, 3) = M.template block<6, 3>(0, 3) - dt * U;
    Po.template block<9, 3>(0, 6).noalias() = M.template middleCols<3>(6) * C.transpose();
    Po.template block<9, 3>(0, 6) -= dt * M.template middleCols<3>(12);
    Po.template block<3, 3>(3, 0) = Po.template block<3, 3>(0, 3).transpose();
    Po.template block<3, 6>(6, 0) = Po.template block<6, 3>(0, 6).transpose();
    for (int b = 0; b < 9; b += 3) {
      const mat3 D = Po.template block<3, 3>(b, b);
      Po.template block<3, 3>(b, b) = S(0.5) * (D + D.transpose());
    }
    Po.template block<9, 6>(0, 9) = M.template middleCols<6>(9);
    Po.template block<6, 9>(9, 0) = Po.template block<9, 6>(0, 9).transpose();
    Po.template block<6, 6>(9, 9) = P.template block<6, 6>(9, 9);
    add_noise(Po, dt);
  }

  void propagate_cov(const step_terms& t, S dt, const cov_t& P, cov_t& Po, dense_covariance) const noexcept {
    cov_t F;
    fill_transition(t, dt, F);
    cov_t Pn;
    Pn.noalias() = F * P * F.transpose();
    add_noise(Pn, dt);
    Po = S(0.5) * (Pn + Pn.transpose());
  }

  /// Records a gated-out pose for the divergence watch.
  static void watch_rejection(filter_state& s, const vec3& map_p) noexcept {
    ++s.poses_since_good;
    s.rejected_map_p[0] = s.rejected_map_p[1];
    s.rejected_ns[0] = s.rejected_ns[1];
    s.rejected_map_p[1] = map_p;
    s.rejected_ns[1] = s.t_ns;
  }

  /// True if the pose at `map_p` (now being gated out) ends a run-away stretch: see
  /// eskf_params::reset_after.
  bool diverged(const filter_state& s, const vec3& map_p) const noexcept {
    if (!(params_.reset_after > S(0)) || s.poses_since_good + 1 < params_.reset_min_poses) return false;
    if (static_cast<double>(s.t_ns - s.last_good_ns) * 1e-9 < static_cast<double>(params_.reset_after)) return false;
    const S dt1 = static_cast<S>(static_cast<double>(s.rejected_ns[1] - s.rejected_ns[0]) * 1e-9);
    const S dt2 = static_cast<S>(static_cast<double>(s.t_ns - s.rejected_ns[1]) * 1e-9);
    if (!(dt1 > S(0)) || !(dt2 > S(0)) || dt1 > S(0.5) || dt2 > S(0.5)) return false;
    const vec3 v1 = (s.rejected_map_p[1] - s.rejected_map_p[0]) / dt1;
    const vec3 v2 = (map_p - s.rejected_map_p[1]) / dt2;
    return (v2 - v1).norm() / (S(0.5) * (dt1 + dt2)) < params_.reset_max_accel;
  }

  /// Re-initialises `s` from the pose (position, attitude) and the previous gated-out pose
  /// (velocity), under the last confirmed anchor; keeps the biases and their covariance.
  void reset_from_pose(filter_state& s, const rigid<S>& map_T_cam, S vp, S vr) const noexcept {
    // Re-anchoring on a run-away estimate moves the anchor with it: back to the last confirmed.
    s.world_T_map = s.confirmed_anchor;
    s.accepted_since_anchor = params_.reanchor_after;
    const rigid<S> world_T_imu = s.world_T_map * map_T_cam * params_.imu_T_cam.inverse();
    const S dt = static_cast<S>(static_cast<double>(s.t_ns - s.rejected_ns[1]) * 1e-9);
    // The IMU's velocity from the camera positions (the lever arm's rotation rate is ignored:
    // the velocity's variance below is far larger).
    const vec3 v = s.world_T_map.q * ((map_T_cam.p - s.rejected_map_p[1]) / dt);
    s.x.p = world_T_imu.p;
    s.x.q = world_T_imu.q.normalized();
    s.x.v = v;
    const Eigen::Matrix<S, 6, 6> Pb = s.P.template block<6, 6>(9, 9);
    s.P.setZero();
    const S var_v = S(2) * vp / (dt * dt) + S(0.01);  // difference of two poses, plus 0.1 m/s
    for (int i = 0; i < 3; ++i) {
      s.P(i, i) = S(4) * vp;
      s.P(3 + i, 3 + i) = var_v;
      s.P(6 + i, 6 + i) = S(4) * vr;
    }
    s.P.template block<6, 6>(9, 9) = Pb;
    s.adaptive_var_p = params_.pose_position_sigma * params_.pose_position_sigma;
    s.adaptive_var_r = params_.pose_rotation_sigma * params_.pose_rotation_sigma;
    s.rejections_in_row = 0;
    s.poses_since_good = 0;
    s.last_good_ns = s.t_ns;
    s.last_accepted_ns = s.t_ns;
  }

  /// True when the camera pose `map_T_cam`, mapped into the world through an earlier pose's
  /// implied `anchor`, lands on the estimated camera pose `world_T_cam_hat` within the re-anchor
  /// tolerances: two poses agree on the anchor, judged at the camera (free of the map origin's
  /// lever arm). Used by the first anchor's vote and by the re-anchor rule.
  bool agrees_at_camera(const rigid<S>& anchor, const rigid<S>& map_T_cam,
                        const rigid<S>& world_T_cam_hat) const noexcept {
    const rigid<S> via = anchor * map_T_cam;
    return (via.p - world_T_cam_hat.p).norm() < params_.reanchor_position_tolerance &&
           so3_log<S>(via.q.conjugate() * world_T_cam_hat.q).norm() < params_.reanchor_rotation_tolerance;
  }

  /// The visual update on `s` (already at the pose's time).
  status update_pose(filter_state& s, const rigid<S>& map_T_cam, const mat6* map_cov,
                     pose_outcome& outcome) const noexcept {
    const rigid<S>& ic = params_.imu_T_cam;
    rigid<S> world_T_imu;
    world_T_imu.q = s.x.q;
    world_T_imu.p = s.x.p;
    const rigid<S> world_T_cam_hat = world_T_imu * ic;
    const rigid<S> candidate = world_T_cam_hat * map_T_cam.inverse();  // anchor it implies
    if (!s.anchored && params_.anchor_votes > 1) {
      // The vote for the first anchor: agreement judged at the camera, as for a re-anchor.
      const bool agrees = s.votes > 0 && agrees_at_camera(s.vote_candidate, map_T_cam, world_T_cam_hat);
      const int votes = agrees ? s.votes + 1 : 1;
      if (votes < params_.anchor_votes) {
        s.votes = votes;
        s.vote_candidate = candidate;
        ++s.stats.poses_voting;
        outcome = pose_outcome::voting;
        return status::success();
      }
    }
    if (!s.anchored || s.reset_requested) {
      const bool re = s.anchored;
      s.world_T_map = candidate;
      s.anchored = true;
      s.reset_requested = false;
      s.rejections_in_row = 0;
      s.accepted_since_anchor = 0;
      s.votes = 0;
      s.poses_since_good = 0;
      s.last_good_ns = s.t_ns;
      if (re) s.have_confirmed_anchor = false;  // a new map: the old anchor is not its
      s.last_accepted_ns = s.t_ns;
      if (re) ++s.stats.reanchors;
      outcome = re ? pose_outcome::reanchored : pose_outcome::anchored;
      return status::success();
    }
    const rigid<S> world_T_cam = s.world_T_map * map_T_cam;
    const mat3 R = s.x.q.toRotationMatrix();
    const mat3 Ric = ic.q.toRotationMatrix();
    vec6 r;
    r.template head<3>() = world_T_cam.p - world_T_cam_hat.p;
    r.template tail<3>() = so3_log<S>(world_T_cam_hat.q.conjugate() * world_T_cam.q);
    const mat3 Hpt = -R * hat<S>(ic.p);  // d p_cam / d dtheta
    const mat3 Htt = Ric.transpose();    // d theta_cam / d dtheta
    mat6 Rm = mat6::Zero();
    S vp, vr;
    if (map_cov != nullptr) {
      // The pose's own covariance: position rows from the map into the world frame.
      mat6 B = mat6::Identity();
      B.template topLeftCorner<3, 3>() = s.world_T_map.q.toRotationMatrix();
      Rm.noalias() = B * (*map_cov) * B.transpose();
      Rm = S(0.5) * (Rm + Rm.transpose()).eval();
      vp = Rm.template topLeftCorner<3, 3>().trace() / S(3);
      vr = Rm.template bottomRightCorner<3, 3>().trace() / S(3);
    } else {
      vp = params_.adaptive_noise ? s.adaptive_var_p : params_.pose_position_sigma * params_.pose_position_sigma;
      vr = params_.adaptive_noise ? s.adaptive_var_r : params_.pose_rotation_sigma * params_.pose_rotation_sigma;
      Rm.diagonal() << vp, vp, vp, vr, vr, vr;
    }

    // Seconds since the last accepted pose (the coast of a dropout; the rules below read it).
    const S coasted = static_cast<S>(static_cast<double>(s.t_ns - s.last_accepted_ns) * 1e-9);
    // Transactional: nothing in `s` changes unless the pose is accepted, gated out (only the
    // bookkeeping below) or re-anchors; but for a non-finite P+, which is written in place.
    const cov_t* P = &s.P;
    cov_t P_wide;  // the widened covariance of a recovery (rare)
    eskf_stats stats = s.stats;
    Eigen::Matrix<S, N, 6> PHt;
    mat6 Sm;
    Eigen::Matrix<S, 6, N> H;
    Eigen::LDLT<mat6> ldlt;
    for (int pass = 0;; ++pass) {
      compute_PHt(*P, Hpt, Htt, PHt, H, Policy{});
      compute_S(PHt, Hpt, Htt, H, Sm, Policy{});
      Sm += Rm;
      Sm = S(0.5) * (Sm + Sm.transpose()).eval();
      ldlt.compute(Sm);
      if (!filter::detail::ldlt_positive_definite<S, 6>(ldlt))
        return status(errc::not_positive_definite, "eskf: innovation covariance not PD");
      const S nis = r.dot(ldlt.solve(r));
      last_nis_ = nis;
      if (nis <= gate_ || pass > 0) break;
      // Gated out. Consecutive rejections that agree with each other are not noise: either the
      // filter's own estimate is off (after coasting through a dropout, or an overconfident P),
      // or the VO's frame changed (map reset, a relocalisation into another map). Agreement is
      // judged at the camera: the pose mapped through the previous rejected pose's anchor must
      // land on the current estimate (free of the map origin's lever arm).
      const bool consistent =
          s.rejections_in_row > 0 && agrees_at_camera(s.last_candidate, map_T_cam, world_T_cam_hat);
      // Until `reanchor_after` poses have confirmed the anchor, the anchoring pose itself is the
      // suspect: rejections count whether or not they agree (an anchor tilted by an outlier
      // makes the estimate run away while coasting, so agreement through it is never reached),
      // and enough of them re-anchor.
      const bool confirmed = s.accepted_since_anchor >= params_.reanchor_after;
      const int in_row = (consistent || !confirmed) ? s.rejections_in_row + 1 : 1;
      // A dropout's return (see eskf_params::recover_after_coast).
      const bool returning = s.rejections_in_row == 0 && params_.recover_after_coast > S(0) &&
                             coasted >= params_.recover_after_coast;
      ++stats.poses_rejected;
      if (!returning && s.have_confirmed_anchor &&
          r.template head<3>().norm() > params_.reset_min_error &&
          diverged(s, map_T_cam.p)) {
        // (before the re-anchor rule: re-anchoring on a run-away estimate is what it breaks)
        reset_from_pose(s, map_T_cam, vp, vr);
        ++stats.divergence_resets;
        s.stats = stats;
        outcome = pose_outcome::reset;
        return status::success();
      }
      watch_rejection(s, map_T_cam.p);
      if (in_row < params_.reanchor_after && !returning) {
        s.rejections_in_row = in_row;
        s.last_candidate = candidate;
        s.stats = stats;
        outcome = pose_outcome::rejected;
        return status(errc::rejected_by_gate, "eskf: pose outside the gate");
      }
      const S jump_p = r.template head<3>().norm(), jump_r = r.template tail<3>().norm();
      const S limit_p = params_.reanchor_min_jump_position + S(0.5) * params_.reanchor_coast_accel * coasted * coasted;
      if (in_row >= params_.reanchor_after &&
          (!confirmed || jump_p > limit_p || jump_r > params_.reanchor_min_jump_rotation)) {
        // A large, self-consistent jump: a new map. Keep the state, take the new anchor.
        s.world_T_map = candidate;
        if (consistent) {
          // A real change of the VO's frame (the rejections agreed with each other): the old
          // confirmed anchor is not this map's, and the divergence watch starts again.
          s.have_confirmed_anchor = false;
          s.poses_since_good = 0;
          s.last_good_ns = s.t_ns;
        }
        s.rejections_in_row = 0;
        s.accepted_since_anchor = 0;
        s.last_candidate = candidate;
        ++stats.reanchors;
        s.stats = stats;
        outcome = pose_outcome::reanchored;
        return status::success();
      }
      // Recovery: widen position, velocity and attitude by the disagreement, then update. The
      // velocity gets the disagreement per 0.5 s (a coasted error builds up over the dropout).
      // The attitude is widened about the world vertical (yaw, which the IMU cannot see) by the
      // rotation disagreement's vertical part, and in tilt only by `recover_tilt` times its
      // horizontal part (eskf_params::recover_tilt: gravity keeps the IMU's tilt honest).
      const S add_p = jump_p * jump_p / S(3) + vp;
      const vec3 u = R.transpose() * vec3::UnitZ();  // the world vertical in dtheta's (body) frame
      const vec3 r_body = Ric * r.template tail<3>();  // the rotation disagreement, body frame
      const S r_yaw = u.dot(r_body);
      const S r_tilt2 = (r_body - r_yaw * u).squaredNorm();
      const mat3 Pu = u * u.transpose();
      const mat3 widen = (r_yaw * r_yaw + vr) * Pu +
                         params_.recover_tilt * (r_tilt2 / S(2) + vr) * (mat3::Identity() - Pu);
      P_wide = s.P;
      for (int i = 0; i < 3; ++i) {
        P_wide(i, i) += add_p;
        P_wide(3 + i, 3 + i) += S(4) * add_p;
      }
      P_wide.template block<3, 3>(6, 6) += widen;
      P = &P_wide;
      ++stats.recoveries;
    }
    const Eigen::Matrix<S, N, 6> K = filter::detail::gain_small<S, N, 6>(PHt, ldlt);
    const vec15 dx = K * r;
    if (!finite(dx)) return status(errc::not_finite, "eskf: correction not finite");
    if constexpr (std::is_same_v<Policy, dense_covariance>) {
      // The textbook dense Joseph form (the baseline).
      cov_t Pn;
      filter::detail::joseph_dense<S, N, 6>(*P, K, H, Eigen::Matrix<S, N, 6>(K * Rm), Pn);
      s.P = Pn;
    } else {
      // The same Joseph form expanded at O(n^2 m) (see filter::detail::joseph_expanded),
      // written in place (it may alias its input; no 15x15 temporary and copy).
      filter::detail::joseph_expanded<S, N, 6>(*P, PHt, K, Sm, s.P);
    }
    // A non-finite P+ leaves `s` unusable, which the callers discard (see `advance`).
    if (!finite(s.P)) return status(errc::not_finite, "eskf: correction not finite");
    // The innovation-based estimate below holds only where P is the filter's own settled
    // prediction: not on a recovery (P widened by the disagreement), not under an anchor that
    // accepted poses have yet to confirm (the first updates after anchoring, a re-anchor, a
    // reset) and not on the first pose after coasting for `recover_after_coast` (P grown by
    // the dark stretch). There H P H^T dwarfs r r^T, the sample is far below zero and one
    // update drives R to its floor; a floored R gates out the good poses, recoveries widen P
    // and floor it again, and after a dropout the filter re-anchors on its own coasted state
    // (docs/fusion.md, session 7: 2700x the visual error on one EuRoC run).
    const bool adapt_here =
        params_.adaptive_noise && stats.recoveries == s.stats.recoveries &&
        s.accepted_since_anchor >= params_.reanchor_after &&
        !(params_.recover_after_coast > S(0) && coasted >= params_.recover_after_coast);
    if (adapt_here) {
      // Innovation-based estimate of R (Mehra 1972; Sage-Husa form): E[r r^T] = H P H^T + R.
      const mat6 HPHt = Sm - Rm;
      const S a = params_.adaptive_forgetting;
      const S ep = (r.template head<3>().squaredNorm() - HPHt.template topLeftCorner<3, 3>().trace()) / S(3);
      const S er = (r.template tail<3>().squaredNorm() - HPHt.template bottomRightCorner<3, 3>().trace()) / S(3);
      const S lo = params_.adaptive_min_sigma * params_.adaptive_min_sigma;
      const S hi = params_.adaptive_max_sigma * params_.adaptive_max_sigma;
      s.adaptive_var_p = std::min(hi, std::max(lo, (S(1) - a) * s.adaptive_var_p + a * ep));
      s.adaptive_var_r = std::min(hi, std::max(lo, (S(1) - a) * s.adaptive_var_r + a * er));
    }
    inject(s.x, dx);
    if (stats.recoveries != s.stats.recoveries) s.last_candidate = candidate;
    s.rejections_in_row = 0;
    if (s.accepted_since_anchor >= params_.reanchor_after && stats.recoveries == s.stats.recoveries) {
      // A good pose: confirmed anchor, no recovery needed.
      s.have_confirmed_anchor = true;
      s.confirmed_anchor = s.world_T_map;
      s.poses_since_good = 0;
      s.last_good_ns = s.t_ns;
    } else {
      ++s.poses_since_good;
    }
    if (s.accepted_since_anchor < params_.reanchor_after) ++s.accepted_since_anchor;
    s.last_accepted_ns = s.t_ns;
    ++stats.poses_accepted;
    s.stats = stats;
    outcome = pose_outcome::accepted;
    return status::success();
  }

  // P H^T with H = [[I, 0, Hpt, 0, 0], [0, 0, Htt, 0, 0]].
  static void compute_PHt(const cov_t& P, const mat3& Hpt, const mat3& Htt,
                          Eigen::Matrix<S, N, 6>& PHt, Eigen::Matrix<S, 6, N>&,
                          structured_covariance) noexcept {
    PHt.template leftCols<3>() = P.template middleCols<3>(0);
    PHt.template leftCols<3>().noalias() += P.template middleCols<3>(6).lazyProduct(Hpt.transpose());
    PHt.template rightCols<3>().noalias() = P.template middleCols<3>(6).lazyProduct(Htt.transpose());
  }
  static void compute_S(const Eigen::Matrix<S, N, 6>& PHt, const mat3& Hpt, const mat3& Htt,
                        const Eigen::Matrix<S, 6, N>&, mat6& Sm, structured_covariance) noexcept {
    Sm.template topRows<3>() = PHt.template middleRows<3>(0);
    Sm.template topRows<3>().noalias() += Hpt.lazyProduct(PHt.template middleRows<3>(6));
    Sm.template bottomRows<3>().noalias() = Htt.lazyProduct(PHt.template middleRows<3>(6));
  }
  static void compute_PHt(const cov_t& P, const mat3& Hpt, const mat3& Htt,
                          Eigen::Matrix<S, N, 6>& PHt, Eigen::Matrix<S, 6, N>& H,
                          dense_covariance) noexcept {
    H.setZero();
    H.template block<3, 3>(0, 0).setIdentity();
    H.template block<3, 3>(0, 6) = Hpt;
    H.template block<3, 3>(3, 6) = Htt;
    PHt.noalias() = P * H.transpose();
  }
  static void compute_S(const Eigen::Matrix<S, N, 6>& PHt, const mat3&, const mat3&,
                        const Eigen::Matrix<S, 6, N>& H, mat6& Sm, dense_covariance) noexcept {
    Sm.noalias() = H * PHt;
  }

 public:
  /// The NIS of the most recent update attempt (diagnostics; mutable bookkeeping).
  S last_nis() const noexcept { return last_nis_; }

 private:
  eskf_params<S> params_{};
  S gate_ = S(0);
  S gate3_ = S(0);
  event ring_[Slots];
  std::size_t head_ = 0, count_ = 0;
  bool initialized_ = false;
  mutable S last_nis_ = S(0);
};

}  // namespace quadnav::fusion
