/// @file
/// Visual pose streams from a ground-truth trajectory, by a family of error models.
///
/// `make_pose_stream` turns a `world_T_imu` truth (real, e.g. EuRoC ground truth, or simulated)
/// into the stream of `map_T_frame` poses a visual odometry would publish (frame = the IMU or
/// cam0), with one draw of the error family applied. `pose_error_family::draw` samples one
/// model from ranges, so a fusion filter can be scored over many different, seeded streams
/// instead of one tuned error model. docs/simulator.md ("Pose stream families") states the terms
/// and the scoring protocol (metrics/stream_error.hpp).
///
/// The measured pose, with T = map_T_world * world_T_frame_true(t) the true pose in the map:
///   p_meas = p_T + drift(t) + white_p + vibration_p(t) + outlier_p       (map frame)
///   R_meas = R_T * Exp(white_r + vibration_r(t)) * Exp(outlier_r)       (right-multiplied)
/// - white: i.i.d. Gaussian per pose and axis;
/// - vibration: A sin(2 pi f (t - t_0) + phi_axis) per axis, one random phase per axis (an error
///   of the pose, not a motion of the body; t_0 = the truth's first time);
/// - drift: a random walk on the position error, drift(first pose) = 0, increments
///   N(0, density^2 / rate) per axis and pose;
/// - outliers: Bernoulli per pose; the offset has a norm uniform in [outlier_min, outlier_max]
///   along a uniformly random direction, the rotation an angle uniform in [0, 5 deg] about a
///   uniformly random axis; the pose is flagged;
/// - dropouts: `dropouts` dark stretches with lengths uniform in [dropout_min, dropout_max],
///   placed uniformly at random without overlap inside [first pose + 2 s, last pose - 1 s];
///   no pose is published in [begin, end);
/// - latency: t_arrival = t_meas + latency.
///
/// Reproducibility: every term draws from its own `sim::rng` stream of the seed, and a fixed
/// number of draws per pose of the time grid (also for poses that fall in a dark stretch), so
/// changing one term's parameters (or switching it off) leaves the realisations of the others,
/// pose for pose, unchanged. The same seed and inputs give a bit-identical stream on one
/// platform.
///
/// This is evaluation tooling: it allocates the stream (not a per-frame path).
#pragma once

#include <algorithm>
#include <cmath>
#include <cstddef>
#include <cstdint>
#include <vector>

#include <Eigen/Core>
#include <Eigen/Geometry>

#include "quadnav/core/status.hpp"
#include "quadnav/metrics/stream_error.hpp"
#include "quadnav/metrics/trajectory_io.hpp"
#include "quadnav/sim/random.hpp"
#include "quadnav/sim/visual_pose_model.hpp"  // sim::time_interval only

namespace quadnav::sim {

namespace detail {
constexpr double k_stream_pi = 3.14159265358979323846;
constexpr double k_outlier_rotation_max = 5.0 * k_stream_pi / 180.0;  ///< rad
/// Truth samples further apart than this (s) are a gap: the poses between them are omitted.
constexpr double k_truth_max_gap = 0.1;

/// The random stream of each error term (`rng(seed, stream)`).
enum pose_stream_rng : std::uint64_t {
  rng_white_position = 0x51,
  rng_white_rotation = 0x52,
  rng_vibration = 0x53,
  rng_drift = 0x54,
  rng_outlier_flag = 0x55,
  rng_outlier_shape = 0x56,
  rng_dropouts = 0x57,
  rng_family = 0x58,
};

inline bool finite_nonneg(double x) noexcept { return std::isfinite(x) && x >= 0.0; }

/// exp of a rotation vector as a unit quaternion (exactly the identity for w = 0).
inline Eigen::Quaterniond exp_rotation(const Eigen::Vector3d& w) noexcept {
  const double a = w.norm();
  if (!(a > 0.0)) return Eigen::Quaterniond::Identity();
  return Eigen::Quaterniond(Eigen::AngleAxisd(a, w / a));
}

/// A uniformly random unit vector (normalised Gaussian triple; draws exactly 3 normals).
inline Eigen::Vector3d random_direction(rng& r) noexcept {
  Eigen::Vector3d v(r.normal(), r.normal(), r.normal());
  const double n = v.norm();
  return n > 0.0 ? Eigen::Vector3d(v / n) : Eigen::Vector3d::UnitX();
}
}  // namespace detail

/// One draw of the error family: the parameters of one pose stream. Per-axis 1-sigma unless
/// said. Defaults: a mid-range stereo VO at 20 Hz with vibration, no drift, outliers, dropouts or
/// latency, poses of the IMU frame over the whole truth.
struct pose_error_model {
  double white_position = 0.005;      ///< m
  double white_rotation = 0.0035;     ///< rad
  double vibration_hz = 2.0;          ///< Hz, in (0, rate / 2]: a sinusoidal error on the pose
  double vibration_position = 0.003;  ///< m, amplitude per axis, random phase per axis
  double vibration_rotation = 0.003;  ///< rad, amplitude per axis, random phase per axis
  double drift_density = 0.0;         ///< m/sqrt(s) per axis: random walk on the position error
  double outlier_share = 0.0;         ///< probability that a pose is an outlier, in [0, 0.2]
  double outlier_min = 0.05;          ///< m, smallest outlier offset norm
  double outlier_max = 0.5;           ///< m, largest outlier offset norm (>= outlier_min)
  int dropouts = 0;                   ///< number of dark stretches (no poses), in [0, 1000]
  double dropout_min = 0.5;           ///< s, shortest dark stretch (> 0)
  double dropout_max = 3.0;           ///< s, longest dark stretch (>= dropout_min)
  double latency = 0.0;               ///< s: t_arrival = t_meas + latency
  bool camera_frame = false;          ///< true: poses of cam0 (world_T_imu * imu_T_cam)
  double rate = 20.0;                 ///< Hz, pose rate (> 0)
  double start = 0.0;                 ///< s after the truth's first sample: the first pose
  double duration = 0.0;              ///< s of poses, 0 = to the truth's end

  /// Success when every field is finite and in its documented range; otherwise
  /// invalid_argument with a message naming the first bad field.
  status validate() const noexcept {
    using detail::finite_nonneg;
    const auto bad = [](const char* m) { return status(errc::invalid_argument, m); };
    if (!finite_nonneg(white_position)) {
      return bad("pose_error_model: white_position must be finite and >= 0");
    }
    if (!finite_nonneg(white_rotation)) {
      return bad("pose_error_model: white_rotation must be finite and >= 0");
    }
    if (!std::isfinite(rate) || !(rate > 0.0)) {
      return bad("pose_error_model: rate must be finite and > 0");
    }
    if (!std::isfinite(vibration_hz) || !(vibration_hz > 0.0) || vibration_hz > 0.5 * rate) {
      return bad("pose_error_model: vibration_hz must be in (0, rate / 2]");
    }
    if (!finite_nonneg(vibration_position)) {
      return bad("pose_error_model: vibration_position must be finite and >= 0");
    }
    if (!finite_nonneg(vibration_rotation)) {
      return bad("pose_error_model: vibration_rotation must be finite and >= 0");
    }
    if (!finite_nonneg(drift_density)) {
      return bad("pose_error_model: drift_density must be finite and >= 0");
    }
    if (!(outlier_share >= 0.0 && outlier_share <= 0.2)) {
      return bad("pose_error_model: outlier_share must be in [0, 0.2]");
    }
    if (!finite_nonneg(outlier_min)) {
      return bad("pose_error_model: outlier_min must be finite and >= 0");
    }
    if (!std::isfinite(outlier_max) || !(outlier_max >= outlier_min)) {
      return bad("pose_error_model: outlier_max must be finite and >= outlier_min");
    }
    if (dropouts < 0 || dropouts > 1000) {
      return bad("pose_error_model: dropouts must be in [0, 1000]");
    }
    if (!std::isfinite(dropout_min) || !(dropout_min > 0.0)) {
      return bad("pose_error_model: dropout_min must be finite and > 0");
    }
    if (!std::isfinite(dropout_max) || !(dropout_max >= dropout_min)) {
      return bad("pose_error_model: dropout_max must be finite and >= dropout_min");
    }
    if (!finite_nonneg(latency)) return bad("pose_error_model: latency must be finite and >= 0");
    if (!finite_nonneg(start)) return bad("pose_error_model: start must be finite and >= 0");
    if (!finite_nonneg(duration)) {
      return bad("pose_error_model: duration must be finite and >= 0");
    }
    return status::success();
  }
};

/// A closed range [lo, hi] that a family draw samples uniformly.
struct range {
  double lo = 0, hi = 0;
  /// lo + u (hi - lo) for u in [0, 1).
  double at(double u) const noexcept { return lo + u * (hi - lo); }
  bool contains(double x) const noexcept { return x >= lo && x <= hi; }
};

/// The family of error models: the ranges each draw samples uniformly. `outlier_size` and
/// `dropout_length` are copied into the model's [outlier_min, outlier_max] and
/// [dropout_min, dropout_max] (each outlier and each dark stretch then samples them).
struct pose_error_family {
  range white_position{0.002, 0.010};                                                      ///< m
  range white_rotation{0.1 * detail::k_stream_pi / 180, 0.5 * detail::k_stream_pi / 180};  ///< rad
  range vibration_hz{1, 8};                                                                ///< Hz
  range vibration_position{0.001, 0.008};                                                  ///< m
  range vibration_rotation{0.1 * detail::k_stream_pi / 180,
                           0.6 * detail::k_stream_pi / 180};  ///< rad
  range drift_density{0, 0.001};                              ///< m/sqrt(s)
  range outlier_share{0, 0.03};                               ///< per pose
  range outlier_size{0.05, 0.5};    ///< m, copied to [outlier_min, outlier_max]
  int max_dropouts = 3;             ///< the count is a uniform integer in [0, max_dropouts]
  range dropout_length{0.5, 3.0};   ///< s, copied to [dropout_min, dropout_max]
  range latency{0, 0.1};            ///< s
  double camera_frame_share = 0.5;  ///< probability of camera_frame

  /// Success when every range is finite with 0 <= lo <= hi and the draws can only give valid
  /// models (vibration_hz.lo > 0, outlier_share.hi <= 0.2, dropout_length.lo > 0,
  /// max_dropouts in [0, 1000], camera_frame_share in [0, 1]); otherwise invalid_argument
  /// naming the field. (vibration_hz.hi must also be <= rate / 2 of the model, 10 Hz at 20 Hz.)
  status validate() const noexcept {
    const auto ok = [](const range& r) {
      return std::isfinite(r.lo) && std::isfinite(r.hi) && r.lo >= 0.0 && r.lo <= r.hi;
    };
    const auto bad = [](const char* m) { return status(errc::invalid_argument, m); };
    if (!ok(white_position)) return bad("pose_error_family: white_position needs 0 <= lo <= hi");
    if (!ok(white_rotation)) return bad("pose_error_family: white_rotation needs 0 <= lo <= hi");
    if (!ok(vibration_hz) || !(vibration_hz.lo > 0.0)) {
      return bad("pose_error_family: vibration_hz needs 0 < lo <= hi");
    }
    if (!ok(vibration_position)) {
      return bad("pose_error_family: vibration_position needs 0 <= lo <= hi");
    }
    if (!ok(vibration_rotation)) {
      return bad("pose_error_family: vibration_rotation needs 0 <= lo <= hi");
    }
    if (!ok(drift_density)) return bad("pose_error_family: drift_density needs 0 <= lo <= hi");
    if (!ok(outlier_share) || outlier_share.hi > 0.2) {
      return bad("pose_error_family: outlier_share needs 0 <= lo <= hi <= 0.2");
    }
    if (!ok(outlier_size)) return bad("pose_error_family: outlier_size needs 0 <= lo <= hi");
    if (max_dropouts < 0 || max_dropouts > 1000) {
      return bad("pose_error_family: max_dropouts must be in [0, 1000]");
    }
    if (!ok(dropout_length) || !(dropout_length.lo > 0.0)) {
      return bad("pose_error_family: dropout_length needs 0 < lo <= hi");
    }
    if (!ok(latency)) return bad("pose_error_family: latency needs 0 <= lo <= hi");
    if (!(camera_frame_share >= 0.0 && camera_frame_share <= 1.0)) {
      return bad("pose_error_family: camera_frame_share must be in [0, 1]");
    }
    return status::success();
  }

  /// One model of the family, deterministic per seed (its own random stream, a fixed number of
  /// draws in a fixed order, so changing one range changes only that field of the draws).
  /// `rate` keeps its default (20 Hz); `start` and `duration` are left 0.
  pose_error_model draw(std::uint64_t seed) const {
    rng r(seed, detail::rng_family);
    pose_error_model m;
    m.white_position = white_position.at(r.uniform());
    m.white_rotation = white_rotation.at(r.uniform());
    m.vibration_hz = vibration_hz.at(r.uniform());
    m.vibration_position = vibration_position.at(r.uniform());
    m.vibration_rotation = vibration_rotation.at(r.uniform());
    m.drift_density = drift_density.at(r.uniform());
    m.outlier_share = outlier_share.at(r.uniform());
    m.outlier_min = outlier_size.lo;
    m.outlier_max = outlier_size.hi;
    const double ud = r.uniform();
    const int nd = max_dropouts > 0 ? static_cast<int>(ud * (max_dropouts + 1)) : 0;
    m.dropouts = std::min(nd, std::max(max_dropouts, 0));
    m.dropout_min = dropout_length.lo;
    m.dropout_max = dropout_length.hi;
    m.latency = latency.at(r.uniform());
    m.camera_frame = r.uniform() < camera_frame_share;
    m.start = 0.0;
    m.duration = 0.0;
    return m;
  }
};

/// One published pose.
struct stream_pose {
  double t_meas = 0;     ///< s, the time the pose describes (on the truth's clock)
  double t_arrival = 0;  ///< s, when the pose reaches the consumer (t_meas + latency)
  Eigen::Quaterniond q = Eigen::Quaterniond::Identity();  ///< map_R_frame
  Eigen::Vector3d p = Eigen::Vector3d::Zero();            ///< map position of the frame [m]
  bool outlier = false;  ///< the pose carries an outlier error (for analysis only)
};

/// A generated stream.
struct pose_stream {
  std::vector<stream_pose> poses;       ///< sorted by t_meas; map_T_frame (frame = imu or cam0)
  std::vector<time_interval> dropouts;  ///< the dark stretches [begin, end) in seconds, sorted
  /// The VO map frame: the true frame pose at the first pose time, inverted (so the first pose
  /// is about identity: a tilted, arbitrary-yaw map). map_T_frame_true = map_T_world *
  /// world_T_frame_true.
  Eigen::Isometry3d map_T_world = Eigen::Isometry3d::Identity();
  double t_begin = 0;               ///< s, time of the first pose of the grid (t0 + start)
  double t_end = 0;                 ///< s, time of the last pose of the grid
  std::size_t grid_poses = 0;       ///< poses of the time grid, published or not
  std::size_t truth_gap_poses = 0;  ///< grid poses omitted because the truth has a gap there
};

/// Makes a pose stream from a `world_T_imu` truth (times in s, sorted, any rate >= 20 Hz;
/// interpolated at the pose times by `metrics::interpolate`: linear position, slerp rotation).
/// Poses are at t = t0 + start + k / rate (t0 = the truth's first time) up to the truth's end
/// (or while k / rate < duration when duration > 0), omitted in the dark stretches and where
/// two truth samples are more than 0.1 s apart (counted in `truth_gap_poses`). `imu_T_cam` is
/// used only when `m.camera_frame`. The file comment gives the error terms.
/// Errors: a bad model (`invalid_argument`, naming the field); fewer than 2 truth samples or a
/// truth shorter than 1 s after start (or a duration under 1 s) (`empty_input`); a non-finite or
/// decreasing truth time (`not_finite`, `out_of_order`); dark stretches that do not fit between
/// the first 2 s and the last 1 s of the stream (`invalid_argument`); a truth gap at the first
/// pose (`time_gap`).
inline expected<pose_stream> make_pose_stream(const metrics::trajectory& world_T_imu_truth,
                                              const pose_error_model& m,
                                              const Eigen::Isometry3d& imu_T_cam,
                                              std::uint64_t seed) {
  QUADNAV_TRY(m.validate());
  const std::vector<metrics::stamped_pose>& truth = world_T_imu_truth.poses;
  if (truth.size() < 2) {
    return status(errc::empty_input, "make_pose_stream: the truth has fewer than 2 samples");
  }
  for (std::size_t i = 0; i < truth.size(); ++i) {
    if (!std::isfinite(truth[i].t)) {
      return status(errc::not_finite, "make_pose_stream: a truth time is not finite");
    }
    if (i > 0 && truth[i].t < truth[i - 1].t) {
      return status(errc::out_of_order, "make_pose_stream: the truth times decrease");
    }
  }
  const double t0 = truth.front().t;
  const double t_last = truth.back().t;
  const double span_truth = (t_last - t0) - m.start;
  const double span = m.duration > 0.0 ? std::min(m.duration, span_truth) : span_truth;
  if (!(span >= 1.0)) {
    return status(errc::empty_input,
                  "make_pose_stream: the truth (or duration) covers less than 1 s after start");
  }

  // The time grid, relative to t0 (keeps precision with epoch times).
  std::vector<double> grid;
  grid.reserve(static_cast<std::size_t>(span * m.rate) + 2);
  for (std::size_t k = 0;; ++k) {
    const double kr = static_cast<double>(k) / m.rate;
    if (m.duration > 0.0 && kr >= m.duration - 1e-9 / m.rate) break;
    const double tr = m.start + kr;
    if (t0 + tr > t_last) break;
    grid.push_back(tr);
  }

  pose_stream out;
  out.grid_poses = grid.size();
  out.t_begin = t0 + grid.front();
  out.t_end = t0 + grid.back();

  // Dark stretches inside [first + 2 s, last - 1 s], lengths then offsets from their own stream.
  if (m.dropouts > 0) {
    rng r(seed, detail::rng_dropouts);
    const std::size_t n = static_cast<std::size_t>(m.dropouts);
    std::vector<double> len(n), off(n);
    double total = 0.0;
    for (double& l : len) {
      l = m.dropout_min + r.uniform() * (m.dropout_max - m.dropout_min);
      total += l;
    }
    const double lo = out.t_begin + 2.0;
    const double hi = out.t_end - 1.0;
    const double free = (hi - lo) - total;
    if (!(free >= 0.0)) {
      return status(errc::invalid_argument,
                    "make_pose_stream: the dropouts do not fit between the first 2 s and the "
                    "last 1 s of the stream");
    }
    for (double& o : off) o = r.uniform() * free;
    std::sort(off.begin(), off.end());
    double used = 0.0;
    for (std::size_t i = 0; i < n; ++i) {
      time_interval d;
      d.begin = lo + off[i] + used;
      d.end = d.begin + len[i];
      used += len[i];
      out.dropouts.push_back(d);
    }
  }

  // The frame's true pose in the world at a time.
  const auto world_T_frame = [&](double t, Eigen::Isometry3d& T) -> status {
    expected<metrics::stamped_pose> s =
        metrics::interpolate(world_T_imu_truth, t, detail::k_truth_max_gap);
    if (!s) return s.error();
    T = Eigen::Isometry3d::Identity();
    T.linear() = s->q.toRotationMatrix();
    T.translation() = s->p;
    if (m.camera_frame) T = T * imu_T_cam;
    return status::success();
  };
  {
    Eigen::Isometry3d first;
    const status s = world_T_frame(out.t_begin, first);
    if (!s.ok()) {
      return status(errc::time_gap, "make_pose_stream: the truth has a gap at the first pose");
    }
    out.map_T_world = first.inverse();
  }

  rng r_wp(seed, detail::rng_white_position), r_wr(seed, detail::rng_white_rotation);
  rng r_vib(seed, detail::rng_vibration), r_drift(seed, detail::rng_drift);
  rng r_of(seed, detail::rng_outlier_flag), r_os(seed, detail::rng_outlier_shape);
  double phase[6];
  for (double& ph : phase) ph = 2.0 * detail::k_stream_pi * r_vib.uniform();
  const double drift_step = m.drift_density * std::sqrt(1.0 / m.rate);
  const double omega = 2.0 * detail::k_stream_pi * m.vibration_hz;
  Eigen::Vector3d drift = Eigen::Vector3d::Zero();
  std::size_t next_dark = 0;

  out.poses.reserve(grid.size());
  for (std::size_t k = 0; k < grid.size(); ++k) {
    const double tr = grid[k];
    const double t = t0 + tr;
    // Every term's draws for this grid pose, whether it is published or not.
    const Eigen::Vector3d wp(r_wp.normal(), r_wp.normal(), r_wp.normal());
    const Eigen::Vector3d wr(r_wr.normal(), r_wr.normal(), r_wr.normal());
    const Eigen::Vector3d dn(r_drift.normal(), r_drift.normal(), r_drift.normal());
    if (k > 0) drift += drift_step * dn;
    const bool is_outlier = r_of.uniform() < m.outlier_share;
    const double o_norm = m.outlier_min + r_os.uniform() * (m.outlier_max - m.outlier_min);
    const Eigen::Vector3d o_dir = detail::random_direction(r_os);
    const double o_angle = r_os.uniform() * detail::k_outlier_rotation_max;
    const Eigen::Vector3d o_axis = detail::random_direction(r_os);

    while (next_dark < out.dropouts.size() && t >= out.dropouts[next_dark].end) ++next_dark;
    if (next_dark < out.dropouts.size() && t >= out.dropouts[next_dark].begin) continue;

    Eigen::Isometry3d T;
    if (!world_T_frame(t, T).ok()) {
      ++out.truth_gap_poses;
      continue;
    }
    const Eigen::Isometry3d map_T_frame = out.map_T_world * T;

    Eigen::Vector3d vp, vr;
    for (int a = 0; a < 3; ++a) {
      vp[a] = m.vibration_position * std::sin(omega * tr + phase[a]);
      vr[a] = m.vibration_rotation * std::sin(omega * tr + phase[3 + a]);
    }
    Eigen::Vector3d p = map_T_frame.translation() + drift + m.white_position * wp + vp;
    Eigen::Quaterniond q(map_T_frame.linear());
    q = q * detail::exp_rotation(m.white_rotation * wr + vr);
    if (is_outlier) {
      p += o_norm * o_dir;
      q = q * detail::exp_rotation(o_angle * o_axis);
    }
    stream_pose sp;
    sp.t_meas = t;
    sp.t_arrival = t + m.latency;
    sp.p = p;
    sp.q = q.normalized();
    sp.outlier = is_outlier;
    out.poses.push_back(sp);
  }
  return out;
}

}  // namespace quadnav::sim
