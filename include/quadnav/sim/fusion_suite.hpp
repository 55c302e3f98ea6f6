/// @file
/// The fusion robustness suite: a real IMU stream and its ground truth, a visual pose stream
/// made from that ground truth by one draw of an error family (`sim/pose_stream.hpp`), fused
/// by `fusion::run_offline` with given settings, and scored by one fixed protocol
/// (docs/fusion.md, "Robustness suite"):
///
///  - vision: the non-outlier poses (none fall in dropouts), as IMU-frame positions (a cam0
///    pose goes through the known extrinsic), against the ground truth interpolated at their
///    exposure times; fused at equal latency: the filter's estimate at each of those times
///    given every pose exposed by then (`run_offline`'s `at_exposure`), at the same poses. Each
///    trajectory is SE(3)-aligned to the ground truth on its own; RMSE is the RMS aligned error
///    and jitter the RMS second difference over consecutive poses (`metrics::aligned_error`).
///  - causal: the filter's real-time output at every IMU timestamp after the start at which no
///    dropout lies between the newest pose that has arrived and the sample (the filter is not
///    coasting through a dark stretch), SE(3)-aligned the same way: what a tracker steers on,
///    sampled anywhere between poses.
///  - smoothed (with `smooth`): `run_offline`'s smoothed trajectory (every pose of the
///    recording used), interpolated at the vision's scored times and aligned the same way: the
///    offline estimate a recording supports.
///  - acceptance: the share of non-outlier poses the filter took (accepted, or used by the
///    start's alignment); the start delay from the first pose; non-finite outputs; whether the
///    causal output has exactly one sample per IMU timestamp from the start on.
///
/// A harness for tests, the CLI and scripts: it allocates.
#pragma once

#include <Eigen/Geometry>
#include <cmath>
#include <cstdint>
#include <string>
#include <utility>
#include <vector>

#include "quadnav/core/status.hpp"
#include "quadnav/fusion/calibration.hpp"
#include "quadnav/fusion/offline.hpp"
#include "quadnav/imu/euroc_reader.hpp"
#include "quadnav/imu/imu_model.hpp"
#include "quadnav/metrics/stream_error.hpp"
#include "quadnav/metrics/trajectory_io.hpp"
#include "quadnav/sim/pose_stream.hpp"

namespace quadnav::sim {

/// The scores of one run of the suite.
struct suite_result {
  pose_error_model model{};
  std::size_t poses = 0;       ///< poses in the stream
  std::size_t eligible = 0;    ///< non-outlier poses
  std::size_t taken = 0;       ///< eligible poses the filter accepted or aligned on
  double start_delay = -1;     ///< s from the first pose to the start's state (-1: never)
  std::size_t non_finite = 0;  ///< non-finite fused outputs
  bool one_per_imu = false;    ///< one causal output per IMU timestamp from the start on
  metrics::stream_figures vision{}, fused{};  ///< equal latency, at the same poses
  metrics::stream_figures causal{};           ///< IMU-rate, between poses
  metrics::stream_figures smoothed{};         ///< with `smooth`: at the vision's scored times
  bool has_smoothed = false;
  fusion::offline_summary summary{};
  /// Per scored pose: exposure time and the aligned error norms of vision and of the fused
  /// estimate at equal latency [m] (for plots and diagnosis).
  std::vector<double> t, vision_error, fused_error;
  /// Per scored causal sample: its time and aligned error norm [m].
  std::vector<double> causal_t, causal_error;
  /// Per stream pose (the stream's order): its outcome and whether it was an outlier.
  std::vector<fusion::pose_outcome> outcomes;
  std::vector<bool> outlier;
  std::vector<double> pose_t;

  double taken_share() const noexcept {
    return eligible > 0 ? static_cast<double>(taken) / static_cast<double>(eligible) : 0.0;
  }
  double rmse_ratio() const noexcept { return fused.rmse / vision.rmse; }
  double jitter_ratio() const noexcept { return fused.jitter / vision.jitter; }
  double causal_ratio() const noexcept { return causal.rmse / vision.rmse; }
  double smoothed_ratio() const noexcept { return smoothed.rmse / vision.rmse; }
};

/// One run: `imu` and `truth` (world_T_imu) of one real sequence, the error model `m` (its
/// start and duration say which part of the sequence), `imu_T_cam` (used when the model's poses
/// are of cam0), the stream's `seed`, and the fusion settings. Fails when the stream cannot be
/// made or the fusion refuses its settings. With `smooth`, the smoothed trajectory is scored too
/// (it keeps one filter state per IMU sample while it runs).
inline expected<suite_result> run_fusion_suite(
    const std::vector<imu::imu_sample<double>>& imu, const metrics::trajectory& truth,
    const pose_error_model& m, const Eigen::Isometry3d& imu_T_cam, std::uint64_t seed,
    fusion::eskf_params<double> params, const fusion::offline_options& opt = {},
    bool smooth = false) {
  auto stream = make_pose_stream(truth, m, imu_T_cam, seed);
  if (!stream.has_value()) return stream.error();
  suite_result r;
  r.model = m;
  const Eigen::Isometry3d cam_T_imu =
      m.camera_frame ? imu_T_cam.inverse() : Eigen::Isometry3d::Identity();
  if (m.camera_frame) {
    params.imu_T_cam.q = Eigen::Quaterniond(imu_T_cam.rotation()).normalized();
    params.imu_T_cam.p = imu_T_cam.translation();
  } else {
    params.imu_T_cam = fusion::rigid<double>{};
  }
  std::vector<fusion::timed_pose> poses;
  poses.reserve(stream->poses.size());
  for (const auto& s : stream->poses) {
    fusion::timed_pose z;
    z.t_meas = s.t_meas;
    z.t_arrival = s.t_arrival;
    z.q = s.q;
    z.p = s.p;
    poses.push_back(z);
  }
  std::vector<fusion::fused_sample> out, at_exposure, smoothed;
  std::vector<fusion::pose_outcome> outcomes;
  QUADNAV_TRY(fusion::run_offline(imu, poses, params, opt, out, r.summary, &at_exposure, &outcomes,
                                  smooth ? &smoothed : nullptr));
  r.poses = poses.size();
  r.outcomes = outcomes;
  for (const auto& sp : stream->poses) {
    r.outlier.push_back(sp.outlier);
    r.pose_t.push_back(sp.t_meas);
  }
  r.start_delay = r.summary.start_time >= 0 && !poses.empty()
                      ? r.summary.start_time - poses.front().t_meas
                      : -1.0;

  // The ground truth in the VO's map frame (the stream's map_T_world).
  const Eigen::Isometry3d& mTw = stream->map_T_world;
  auto truth_at = [&](double t, Eigen::Vector3d& p) {
    const auto g = metrics::interpolate(truth, t);
    if (!g.has_value()) return false;
    p = mTw * g->p;
    return true;
  };
  // Acceptance, vision and equal-latency figures.
  std::vector<double> t_eq;
  std::vector<Eigen::Vector3d> p_vis, p_eq, p_true;
  for (std::size_t i = 0; i < poses.size(); ++i) {
    if (stream->poses[i].outlier) continue;
    ++r.eligible;
    const fusion::pose_outcome o = outcomes[i];
    const bool aligned = r.summary.start_time >= 0 &&
                         poses[i].t_meas <= r.summary.start_time + 1e-9 &&
                         poses[i].t_meas >= r.summary.start_time - opt.window - 1e-9;
    if (o == fusion::pose_outcome::accepted || o == fusion::pose_outcome::anchored ||
        o == fusion::pose_outcome::reset || o == fusion::pose_outcome::reanchored || aligned)
      ++r.taken;
    const fusion::fused_sample& e = at_exposure[i];
    if (e.t_ns < 0) continue;
    if (!e.p.allFinite()) {
      ++r.non_finite;
      continue;
    }
    Eigen::Vector3d pt;
    if (!truth_at(poses[i].t_meas, pt)) continue;
    const Eigen::Isometry3d T_frame = Eigen::Translation3d(poses[i].p) * poses[i].q;
    t_eq.push_back(poses[i].t_meas);
    p_vis.push_back((T_frame * cam_T_imu).translation());
    p_eq.push_back(e.p);
    p_true.push_back(pt);
  }
  auto v = metrics::aligned_error(t_eq, p_vis, p_true);
  if (!v.has_value()) return v.error();
  auto f = metrics::aligned_error(t_eq, p_eq, p_true);
  if (!f.has_value()) return f.error();
  r.vision = *v;
  r.fused = *f;
  r.t = t_eq;
  for (std::size_t i = 0; i < t_eq.size(); ++i) {
    r.vision_error.push_back((v->alignment.apply(p_vis[i]) - p_true[i]).norm());
    r.fused_error.push_back((f->alignment.apply(p_eq[i]) - p_true[i]).norm());
  }

  // The smoothed trajectory at the same times, linear between its IMU-rate samples.
  if (smooth && !smoothed.empty()) {
    std::vector<double> t_s;
    std::vector<Eigen::Vector3d> p_s, p_st;
    std::size_t j = 0;
    for (std::size_t i = 0; i < t_eq.size(); ++i) {
      const auto t_ns = static_cast<std::int64_t>(std::llround(t_eq[i] * 1e9));
      while (j + 1 < smoothed.size() && smoothed[j + 1].t_ns <= t_ns) ++j;
      if (smoothed[j].t_ns > t_ns || j + 1 >= smoothed.size()) continue;
      const double w = static_cast<double>(t_ns - smoothed[j].t_ns) /
                       static_cast<double>(smoothed[j + 1].t_ns - smoothed[j].t_ns);
      const Eigen::Vector3d p = (1.0 - w) * smoothed[j].p + w * smoothed[j + 1].p;
      if (!p.allFinite()) continue;
      t_s.push_back(t_eq[i]);
      p_s.push_back(p);
      p_st.push_back(p_true[i]);
    }
    auto sm = metrics::aligned_error(t_s, p_s, p_st);
    if (sm.has_value()) {
      r.smoothed = *sm;
      r.has_smoothed = true;
    }
  }

  // Causal output: one per IMU timestamp from the start on, finite, scored between poses.
  r.one_per_imu = out.size() == imu.size() - r.summary.imu_before_start - r.summary.imu_rejected;
  for (std::size_t i = 1; i < out.size() && r.one_per_imu; ++i)
    r.one_per_imu = out[i].t_ns > out[i - 1].t_ns;
  // A sample at t counts when no dropout lies between the newest pose that has arrived by t
  // and t itself: the filter then has the information a running VO gives it.
  const double max_pose_gap = 1.5 / m.rate;
  std::vector<double> t_c;
  std::vector<Eigen::Vector3d> p_c, p_ct;
  std::size_t a = 0;  // one past the newest arrived pose (arrival order is exposure order)
  for (const auto& o : out) {
    if (!o.p.allFinite()) {
      ++r.non_finite;
      continue;
    }
    const double t = static_cast<double>(o.t_ns) * 1e-9;
    while (a < poses.size() && poses[a].t_arrival <= t) ++a;
    if (a == 0 || a >= poses.size()) continue;
    if (poses[a].t_meas - poses[a - 1].t_meas > max_pose_gap)
      continue;  // coasting through a dropout
    Eigen::Vector3d pt;
    if (!truth_at(t, pt)) continue;
    t_c.push_back(t);
    p_c.push_back(o.p);
    p_ct.push_back(pt);
  }
  auto c = metrics::aligned_error(t_c, p_c, p_ct, 0.0075);
  if (!c.has_value()) return c.error();
  r.causal = *c;
  for (std::size_t i = 0; i < t_c.size(); ++i) {
    r.causal_t.push_back(t_c[i]);
    r.causal_error.push_back((c->alignment.apply(p_c[i]) - p_ct[i]).norm());
  }
  return r;
}

/// One real sequence of the suite: its IMU samples, ground truth (world_T_imu) and extrinsic.
struct suite_sequence {
  const char* name = "";
  std::vector<imu::imu_sample<double>> imu;
  metrics::trajectory truth;
  Eigen::Isometry3d imu_T_cam = Eigen::Isometry3d::Identity();
};

/// The error model of run `seed` on `seq`: a draw of `family`, started at a uniformly drawn
/// time that leaves at least `min_length` seconds of poses (or half the sequence, if shorter),
/// with as many of the drawn dropouts as fit in the stream's middle.
inline pose_error_model suite_model(const suite_sequence& seq, const pose_error_family& family,
                                    std::uint64_t seed, double min_length = 20.0) {
  std::uint64_t h = seed;
  for (const char* c = seq.name; *c != 0; ++c) h = h * 131u + static_cast<unsigned char>(*c);
  pose_error_model m = family.draw(h);
  const double t0 = std::max(seq.truth.poses.front().t, seq.imu.front().t());
  const double t1 = std::min(seq.truth.poses.back().t, seq.imu.back().t());
  const double len = t1 - t0;
  const double keep = std::min(min_length, 0.5 * len);
  rng r(h, 0x5eedu);
  m.start = (t0 - seq.truth.poses.front().t) + r.uniform() * std::max(0.0, len - keep - 0.5);
  m.duration = t1 - (seq.truth.poses.front().t + m.start) - 0.2;  // poses only where the IMU is
  const double usable =
      m.duration - 3.5;  // the generator keeps 2 s at the start and 1 s at the end
  while (m.dropouts > 0 && m.dropouts * m.dropout_max > usable) --m.dropouts;
  return m;
}

/// Figures over many runs: means and worst values of the ratios (fused / vision).
struct suite_summary {
  std::size_t runs = 0, failed = 0;  ///< runs scored, runs the harness could not score
  double mean_rmse = 0, mean_jitter = 0, mean_causal = 0;
  double worst_rmse = 0, worst_jitter = 0, worst_causal = 0;
  double worst_taken = 1, worst_start_delay = 0;
  std::size_t non_finite = 0, not_one_per_imu = 0, restarts = 0;
  /// Runs scored with `smooth`, and their smoothed RMSE and jitter ratios (to vision).
  std::size_t smoothed_runs = 0;
  double mean_smoothed = 0, mean_smoothed_jitter = 0, worst_smoothed = 0;
  void add(const suite_result& x) noexcept {
    ++runs;
    if (x.has_smoothed) {
      ++smoothed_runs;
      mean_smoothed += x.smoothed_ratio();
      mean_smoothed_jitter += x.smoothed.jitter / x.vision.jitter;
      worst_smoothed = std::max(worst_smoothed, x.smoothed_ratio());
    }
    mean_rmse += x.rmse_ratio();
    mean_jitter += x.jitter_ratio();
    mean_causal += x.causal_ratio();
    worst_rmse = std::max(worst_rmse, x.rmse_ratio());
    worst_jitter = std::max(worst_jitter, x.jitter_ratio());
    worst_causal = std::max(worst_causal, x.causal_ratio());
    worst_taken = std::min(worst_taken, x.taken_share());
    worst_start_delay = std::max(worst_start_delay, x.start_delay < 0 ? 1e9 : x.start_delay);
    non_finite += x.non_finite;
    not_one_per_imu += x.one_per_imu ? 0 : 1;
    restarts += x.summary.reinitialisations;
  }
  void finish() noexcept {
    if (runs == 0) return;
    const double n = static_cast<double>(runs);
    mean_rmse /= n;
    mean_jitter /= n;
    mean_causal /= n;
    if (smoothed_runs > 0) {
      mean_smoothed /= static_cast<double>(smoothed_runs);
      mean_smoothed_jitter /= static_cast<double>(smoothed_runs);
    }
  }
};

/// Loads one sequence of the suite: an EuRoC/ASL imu csv, a ground truth (TUM, or ASL csv when
/// the name ends in .csv) and a Kalibr camchain-imucam yaml (empty: identity extrinsic). The
/// error names the file and line (the readers' messages).
inline expected<suite_sequence> load_suite_sequence(const char* name, const std::string& imu_csv,
                                                    const std::string& truth_path,
                                                    const std::string& calib_yaml,
                                                    std::string* error = nullptr) {
  suite_sequence s;
  s.name = name;
  const status si = imu::read_euroc_imu_csv(imu_csv.c_str(), s.imu);
  if (!si.ok()) {
    if (error != nullptr) *error = imu_csv + ": " + si.message();
    return si;
  }
  const bool csv =
      truth_path.size() > 4 && truth_path.compare(truth_path.size() - 4, 4, ".csv") == 0;
  metrics::error_text err;
  auto g = metrics::read_trajectory(
      truth_path, csv ? metrics::trajectory_format::euroc : metrics::trajectory_format::tum, &err);
  if (!g.has_value()) {
    if (error != nullptr) *error = err.c_str();
    return g.error();
  }
  s.truth = std::move(*g);
  if (!calib_yaml.empty()) {
    auto t = fusion::read_kalibr_T_imu_cam(calib_yaml.c_str());
    if (!t.has_value()) {
      if (error != nullptr) *error = calib_yaml + ": " + t.error().message();
      return t.error();
    }
    s.imu_T_cam = Eigen::Translation3d(t->p) * t->q;
  }
  return s;
}

}  // namespace quadnav::sim
