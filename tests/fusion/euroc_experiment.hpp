// Test-local driver of the real-data experiment: real EuRoC IMU, visual poses made from the
// ground truth by the sim's visual pose error model, fused by run_offline, scored at the
// visual timestamps (position RMSE and jitter = RMS of the error's second difference).
#pragma once

#include <Eigen/Geometry>
#include <algorithm>
#include <cstdint>
#include <cmath>
#include <string>
#include <vector>

#include "quadnav/fusion/offline.hpp"
#include "quadnav/imu/euroc_reader.hpp"
#include "quadnav/metrics/alignment.hpp"
#include "quadnav/metrics/stream_error.hpp"
#include "quadnav/metrics/trajectory_io.hpp"
#include "quadnav/sim/visual_pose_model.hpp"

namespace qn_euroc {

using quadnav::fusion::rigid;

/// RMSE raw (in the VO's frame), ATE (after an SE(3) alignment to the ground truth) and jitter
/// (RMS of the error's second difference over consecutive frames) of one estimate.
struct figures {
  double rmse = 0, ate = 0, jitter = 0;
};

struct scores {
  // The three comparisons, each "estimate vs reference" at the visual frames:
  //   causal:   the filter's real-time output at t_k vs the visual pose exposed at t_k (which
  //             exists only t_k + latency later; the figures below, kept as they were);
  //   equal:    the filter's estimate at t_k given every pose exposed by t_k (eskf::state_at,
  //             read when the pose of t_k arrives) vs the same visual pose: equal information;
  //   realtime: the causal output vs the last visual pose that has ARRIVED by t_k (what a
  //             controller holds), at every frame time, dark ones included.
  figures visual_exposure, fused_causal, fused_equal;  // valid frames
  figures visual_realtime, fused_realtime;             // every frame time
  double rmse_visual = 0, rmse_fused = 0, jitter_visual = 0, jitter_fused = 0;
  double rmse_fused_all = 0;  // including the dropout stretches (fused only)
  // After an SE(3) (Umeyama) alignment of each estimate to the ground truth, as evo / rpg and
  // the paper's Table 1 score a trajectory (ATE); the raw figures above are in the VO's frame.
  double ate_visual = 0, ate_fused = 0;
  std::size_t frames = 0, imu = 0, fused = 0;
  quadnav::fusion::offline_summary summary;
  double rmse_ratio() const { return rmse_fused / rmse_visual; }
  double jitter_ratio() const { return jitter_fused / jitter_visual; }
  double ate_ratio() const { return ate_fused / ate_visual; }
  double equal_rmse_ratio() const { return fused_equal.rmse / visual_exposure.rmse; }
  double equal_ate_ratio() const { return fused_equal.ate / visual_exposure.ate; }
  double equal_jitter_ratio() const { return fused_equal.jitter / visual_exposure.jitter; }
  double realtime_rmse_ratio() const { return fused_realtime.rmse / visual_realtime.rmse; }
  double realtime_ate_ratio() const { return fused_realtime.ate / visual_realtime.ate; }
  double realtime_jitter_ratio() const { return fused_realtime.jitter / visual_realtime.jitter; }
};

/// RMSE raw, ATE and jitter of estimates `est` against `truth` at times `t` (jitter:
/// metrics::error_jitter of the raw errors over consecutive 20-Hz frames, spacings <= 75 ms).
inline figures figures_of(const std::vector<double>& t, const std::vector<Eigen::Vector3d>& est,
                          const std::vector<Eigen::Vector3d>& truth) {
  figures f;
  if (est.size() < 3) return f;
  double s2 = 0;
  for (std::size_t i = 0; i < est.size(); ++i) s2 += (est[i] - truth[i]).squaredNorm();
  f.rmse = std::sqrt(s2 / static_cast<double>(est.size()));
  const auto j = quadnav::metrics::error_jitter(
      t, [&](std::size_t i) -> Eigen::Vector3d { return est[i] - truth[i]; }, 0.075);
  f.jitter = j.terms > 0 ? j.jitter : std::nan("");
  const auto a =
      quadnav::metrics::align(est, truth, {}, {}, quadnav::metrics::alignment_method::se3);
  if (a.has_value()) {
    double a2 = 0;
    for (std::size_t i = 0; i < est.size(); ++i) a2 += (a->apply(est[i]) - truth[i]).squaredNorm();
    f.ate = std::sqrt(a2 / static_cast<double>(est.size()));
  } else {
    f.ate = std::nan("");
  }
  return f;
}

inline rigid<double> imu_T_cam0() {
  Eigen::Matrix3d R;
  R << 0.0148655429818, -0.999880929698, 0.00414029679422, 0.999557249008, 0.0149672133247,
      0.025715529948, -0.0257744366974, 0.00375618835797, 0.999660727178;
  rigid<double> t;
  t.q = Eigen::Quaterniond(R).normalized();
  t.p = Eigen::Vector3d(-0.0216401454975, -0.064676986768, 0.00981073058949);
  return t;
}

/// The visual error model used for the experiment: the sim defaults (white 3 mm / 2.5 mrad,
/// OU drift, 60 ms latency, rare outliers, 2-s dropouts about once a minute, relocalisation
/// jumps) plus gait-locked vibration of 5 mm amplitude (1 cm peak to peak, paper fig. 3) at 2 Hz,
/// and one forced 2-s dropout in the middle of the run.
inline quadnav::sim::visual_pose_params visual_params(double t_mid) {
  quadnav::sim::visual_pose_params v;
  v.vibration_position = 0.005;
  v.vibration_rotation = 0.003;
  const bool room = v.dark_intervals.push_back({t_mid, t_mid + 2.0});
  static_cast<void>(room);
  return v;
}

/// Default filter settings for EuRoC: Kalibr densities inflated x`white` (white noise) and
/// x`walk` (bias walks); pose noise as given.
inline quadnav::fusion::eskf_params<double> filter_params(double white, double walk, double sigma_p,
                                                          double sigma_r) {
  quadnav::fusion::eskf_params<double> p;
  p.imu = quadnav::imu::noise_densities<double>{}.scaled(white, walk);
  p.imu_T_cam = imu_T_cam0();
  p.pose_position_sigma = sigma_p;
  p.pose_rotation_sigma = sigma_r;
  return p;
}

inline Eigen::Vector3d interp(const std::vector<quadnav::fusion::fused_sample>& f, double t) {
  const auto t_ns = static_cast<std::int64_t>(std::llround(t * 1e9));
  auto it = std::lower_bound(
      f.begin(), f.end(), t_ns,
      [](const quadnav::fusion::fused_sample& s, std::int64_t x) { return s.t_ns < x; });
  if (it == f.begin()) return it->p;
  if (it == f.end()) return f.back().p;
  const auto& b = *it;
  const auto& a = *(it - 1);
  const double u = static_cast<double>(t_ns - a.t_ns) / static_cast<double>(b.t_ns - a.t_ns);
  return (1 - u) * a.p + u * b.p;
}

/// One run. `gt` is world_T_imu ground truth; poses are generated at 20 Hz from gt * imu_T_cam.
inline scores run(const std::vector<quadnav::imu::imu_sample<double>>& imu,
                  const quadnav::metrics::trajectory& gt,
                  const quadnav::sim::visual_pose_params& vis, std::uint64_t seed,
                  const quadnav::fusion::eskf_params<double>& params,
                  const quadnav::fusion::offline_options& opt = {}, double settle = 3.0,
                  double gait_hz = 2.0) {
  scores sc;
  const rigid<double> ic = imu_T_cam0();
  quadnav::metrics::trajectory cam;
  std::vector<double> phases;
  const double t_first_imu = imu.front().t();
  for (const auto& g : gt.poses) {
    if (g.t < t_first_imu) continue;
    rigid<double> w;
    w.q = g.q;
    w.p = g.p;
    const rigid<double> c = w * ic;
    quadnav::metrics::stamped_pose s;
    s.t = g.t;
    s.p = c.p;
    s.q = c.q;
    cam.poses.push_back(s);
    phases.push_back(2.0 * 3.14159265358979 * gait_hz * g.t);
  }
  auto meas = quadnav::sim::simulate_visual_poses(cam, vis, seed, 20.0, &phases);
  if (!meas.has_value()) return sc;
  std::vector<quadnav::fusion::timed_pose> poses;
  std::vector<std::size_t> pose_of_frame(meas->size(), SIZE_MAX);
  for (std::size_t i = 0; i < meas->size(); ++i) {
    const auto& m = (*meas)[i];
    if (!m.valid) continue;
    pose_of_frame[i] = poses.size();
    quadnav::fusion::timed_pose z;
    z.t_meas = m.t_meas;
    z.t_arrival = m.t_arrival;
    z.q = m.q;
    z.p = m.p;
    poses.push_back(z);
  }
  std::vector<quadnav::fusion::fused_sample> fused, equal;
  if (!quadnav::fusion::run_offline(imu, poses, params, opt, fused, sc.summary, &equal).ok())
    return sc;
  sc.imu = imu.size();
  sc.fused = fused.size();
  // Score at the visual timestamps.
  const double t_begin = cam.poses.front().t + settle;
  const double t_end = imu.back().t();
  const rigid<double> ci = ic.inverse();
  std::vector<double> tv, ta;
  std::vector<Eigen::Vector3d> ev, ef, pv, pf, pt, pe, pr, pc, pta;
  double sum_all = 0;
  std::size_t n_all = 0;
  std::size_t gi = 0;
  std::size_t arrived = 0;  // poses (in arrival order = frame order) arrived by the frame time
  bool equal_complete = true;
  for (std::size_t i = 0; i < meas->size(); ++i) {
    const auto& m = (*meas)[i];
    if (m.t_meas < t_begin || m.t_meas > t_end) continue;
    while (gi < gt.poses.size() && gt.poses[gi].t < m.t_meas - 1e-6) ++gi;
    if (gi >= gt.poses.size()) break;
    const Eigen::Vector3d p_true = gt.poses[gi].p;
    const Eigen::Vector3d e_f = interp(fused, m.t_meas) - p_true;
    sum_all += e_f.squaredNorm();
    ++n_all;
    // Real-time vision: the newest pose that has arrived by t_meas (arrivals do not overtake).
    while (arrived < poses.size() && poses[arrived].t_arrival <= m.t_meas) ++arrived;
    if (arrived > 0) {
      rigid<double> z;
      z.q = poses[arrived - 1].q;
      z.p = poses[arrived - 1].p;
      ta.push_back(m.t_meas);
      pr.push_back((z * ci).p);
      pc.push_back(e_f + p_true);
      pta.push_back(p_true);
    }
    if (!m.valid) continue;
    const auto& eq = equal[pose_of_frame[i]];
    if (eq.t_ns < 0) {
      equal_complete = false;
      continue;
    }
    rigid<double> z;
    z.q = m.q;
    z.p = m.p;
    const Eigen::Vector3d p_vis = (z * ci).p;
    pe.push_back(eq.p);
    tv.push_back(m.t_meas);
    pv.push_back(p_vis);
    pf.push_back(e_f + p_true);
    pt.push_back(p_true);
    ev.push_back(p_vis - p_true);
    ef.push_back(e_f);
  }
  double sv = 0, sf = 0, jv = 0, jf = 0;
  std::size_t nj = 0;
  for (std::size_t i = 0; i < ev.size(); ++i) {
    sv += ev[i].squaredNorm();
    sf += ef[i].squaredNorm();
    if (i >= 2 && tv[i] - tv[i - 2] < 0.12) {
      jv += (ev[i] - 2 * ev[i - 1] + ev[i - 2]).squaredNorm();
      jf += (ef[i] - 2 * ef[i - 1] + ef[i - 2]).squaredNorm();
      ++nj;
    }
  }
  sc.frames = ev.size();
  if (ev.empty() || nj == 0) return sc;
  sc.rmse_visual = std::sqrt(sv / static_cast<double>(ev.size()));
  sc.rmse_fused = std::sqrt(sf / static_cast<double>(ev.size()));
  sc.jitter_visual = std::sqrt(jv / static_cast<double>(nj));
  sc.jitter_fused = std::sqrt(jf / static_cast<double>(nj));
  sc.rmse_fused_all = std::sqrt(sum_all / static_cast<double>(n_all));
  auto ate = [&](const std::vector<Eigen::Vector3d>& est) {
    const auto a =
        quadnav::metrics::align(est, pt, {}, {}, quadnav::metrics::alignment_method::se3);
    if (!a.has_value()) return std::nan("");
    double s2 = 0;
    for (std::size_t i = 0; i < est.size(); ++i) s2 += (a->apply(est[i]) - pt[i]).squaredNorm();
    return std::sqrt(s2 / static_cast<double>(est.size()));
  };
  sc.ate_visual = ate(pv);
  sc.ate_fused = ate(pf);
  sc.visual_exposure = figures_of(tv, pv, pt);
  sc.fused_causal = figures_of(tv, pf, pt);
  sc.fused_equal = equal_complete ? figures_of(tv, pe, pt) : figures{};
  sc.visual_realtime = figures_of(ta, pr, pta);
  sc.fused_realtime = figures_of(ta, pc, pta);
  return sc;
}

}  // namespace qn_euroc
