/// @file
/// Offline fusion of a recorded IMU stream with a recorded visual pose stream (what `quadnav
/// fuse` and the real-data tests run) through `fusion::estimator`: the start from a
/// visual-inertial alignment of the first poses, noise inflation from the IMU's first window
/// when it is still, poses delivered at their arrival times (late by the VO's latency), and one
/// fused IMU pose per IMU timestamp from the start on, in the VO map frame.
///
/// Allocates (the output vector and the filter object); meant for tools and tests, not for a
/// per-sample path (there, use `eskf` directly).
#pragma once

#include <Eigen/Core>
#include <Eigen/Geometry>
#include <algorithm>
#include <cmath>
#include <cstdint>
#include <memory>
#include <vector>

#include "quadnav/core/span.hpp"
#include "quadnav/core/status.hpp"
#include "quadnav/fusion/alignment.hpp"
#include "quadnav/fusion/eskf.hpp"
#include "quadnav/fusion/estimator.hpp"
#include "quadnav/fusion/smoother.hpp"
#include "quadnav/imu/imu_model.hpp"

namespace quadnav::fusion {

/// A recorded camera pose map_T_cam, with its exposure time and the time it reached the
/// filter (set t_arrival = t_meas when unknown: then it is applied as soon as the IMU passes it).
struct timed_pose {
  double t_meas = 0.0;
  double t_arrival = 0.0;
  Eigen::Quaterniond q = Eigen::Quaterniond::Identity();
  Eigen::Vector3d p = Eigen::Vector3d::Zero();
};

/// One fused output: map_T_imu at an IMU timestamp, and the position sigma (sqrt trace / 3).
struct fused_sample {
  std::int64_t t_ns = 0;
  Eigen::Vector3d p = Eigen::Vector3d::Zero();
  Eigen::Quaterniond q = Eigen::Quaterniond::Identity();
  double position_sigma = 0.0;
};

struct offline_options {
  double init_window = 1.0;        ///< s of IMU at the start used to measure the noise (when still)
  bool measure_noise = true;       ///< raise the white-noise densities to that window's spread
  double dropout_threshold = 0.5;  ///< s between poses counted as a dropout
  alignment_params alignment{};    ///< the start's visual-inertial alignment
  double window = 1.0;             ///< s of poses a (re)start aligns (estimator_params::window)
  double reinit_after = 1.0;       ///< s of refused poses before a restart (estimator_params)
  bool estimate_pose_noise = true;  ///< the visual noise from the poses (estimator_params)
  double noise_inflation = 1.5;     ///< estimator_params::noise_inflation
};

struct offline_summary {
  std::size_t imu_samples = 0;   ///< fused outputs (one per IMU sample from the start on)
  std::size_t imu_rejected = 0;  ///< IMU samples refused by the filter
  std::size_t imu_gaps_bridged = 0;
  std::size_t imu_before_start = 0;  ///< IMU samples before the filter started (no output)
  std::size_t poses = 0;
  std::size_t poses_accepted = 0;
  std::size_t poses_rejected = 0;       ///< gated out
  std::size_t poses_voting = 0;         ///< held by the filter's first-anchor vote
  std::size_t poses_waiting = 0;        ///< arrived before the first start (kept for the alignment)
  std::size_t poses_aligned = 0;        ///< used by a start or a restart
  std::size_t start_poses_dropped = 0;  ///< outliers the first start's alignment left out
  std::size_t divergence_resets =
      0;  ///< run-away estimates re-initialised (eskf_params::reset_after)
  std::size_t reinitialisations = 0;  ///< restarts from poses refused for reinit_after seconds
  std::size_t poses_refused = 0;      ///< bad input or too old
  std::size_t reanchors = 0;
  std::size_t recoveries = 0;  ///< consistent disagreements taken after widening P
  std::size_t return_vetoes =
      0;  ///< dropout returns taken back by the next pose (eskf_params::return_vetoes)
  std::size_t dropouts = 0;
  std::size_t smoother_restarts =
      0;                     ///< with a smoothed output: where its pass restarted (rts_smooth)
  bool static_init = false;  ///< the first window was still (its spread measured the noise)
  double start_time = -1.0;  ///< s: time of the first start's state (-1: never started)
  double pose_sigma_position = 0.0;  ///< visual noise in use at the end [m] (estimated or fixed)
  double pose_sigma_rotation = 0.0;  ///< [rad]
  double accel_density = 0.0;        ///< white densities used [m/s^2/sqrt(Hz)], [rad/s/sqrt(Hz)]
  double gyro_density = 0.0;
};

/// The IMU densities quadnav uses for the EuRoC ADIS16448 on a flying MAV: its Kalibr
/// densities with the white noise x12 and the bias walks x4, chosen by measurement on training
/// seeds (docs/fusion.md: lower inflation smooths more without dropouts but coasts worse
/// through 2-s dropouts; higher only adds jitter).
inline imu::noise_densities<double> euroc_effective_noise() noexcept {
  return imu::noise_densities<double>{}.scaled(12.0, 4.0);
}

/// Runs the filter over the whole recording through `fusion::estimator` (the start from a
/// visual-inertial alignment, the restart rule). `params.imu` holds the (already inflated)
/// densities; with `measure_noise`, when the IMU's first `init_window` seconds are still, each
/// white density becomes max(params, the spread measured there). Fails with `empty_input` (too
/// little IMU data) or `invalid_argument` (settings); bad samples and poses later on are
/// counted, not fatal.
///
/// `out` is the causal output, map_T_imu in the VO map frame of the current anchor: one sample
/// per IMU timestamp from the first start on (what the filter knew then). With `at_exposure`
/// non-null it also receives one sample per input pose (same index as `poses`): the estimate at
/// that pose's exposure time t_meas given every pose with exposure <= t_meas, read with
/// `state_at` right after the pose was delivered (at its arrival; the estimate at equal latency
/// with the VO). A pose with no such estimate (before the start, refused input) gets t_ns = -1
/// and a NaN position. With `outcomes` non-null it receives each pose's outcome (same index;
/// `voting` before the start, `anchored` for the pose that started it, `reset` for a restart).
/// With `smoothed` non-null it also receives the fixed-interval smoothed trajectory (same
/// timestamps as `out`; `fusion::rts_smooth` over the filter's state at every output, each
/// state holding every pose with exposure at or before its time): an offline estimate that
/// uses the poses after each time too. It keeps one filter state (about 2.3 KB) per IMU sample.
inline status run_offline(const std::vector<imu::imu_sample<double>>& imu,
                          const std::vector<timed_pose>& poses, eskf_params<double> params,
                          const offline_options& opt, std::vector<fused_sample>& out,
                          offline_summary& summary,
                          std::vector<fused_sample>* at_exposure = nullptr,
                          std::vector<pose_outcome>* outcomes = nullptr,
                          std::vector<fused_sample>* smoothed = nullptr) {
  summary = offline_summary{};
  if (at_exposure != nullptr) {
    fused_sample none;
    none.t_ns = -1;
    none.p.setConstant(std::nan(""));
    at_exposure->assign(poses.size(), none);
  }
  if (outcomes != nullptr) outcomes->assign(poses.size(), pose_outcome::rejected);
  if (imu.size() < 50) return status(errc::empty_input, "run_offline: fewer than 50 IMU samples");
  // 1. The noise, measured on the first window when it is still.
  std::size_t n_init = 0;
  const std::int64_t t0 = imu.front().t_ns;
  while (n_init < imu.size() && static_cast<double>(imu[n_init].t_ns - t0) * 1e-9 < opt.init_window)
    ++n_init;
  n_init = std::max<std::size_t>(n_init, 20);
  const span<const imu::imu_sample<double>> window(imu.data(), n_init);
  summary.static_init = initialize_static<double>(window).has_value();
  if (opt.measure_noise && summary.static_init) {
    Eigen::Vector3d ma = Eigen::Vector3d::Zero(), mg = Eigen::Vector3d::Zero();
    for (const auto& s : window) {
      ma += s.accel;
      mg += s.gyro;
    }
    ma /= static_cast<double>(n_init);
    mg /= static_cast<double>(n_init);
    double va = 0, vg = 0;
    for (const auto& s : window) {
      va += (s.accel - ma).squaredNorm();
      vg += (s.gyro - mg).squaredNorm();
    }
    const double dt = static_cast<double>(window[n_init - 1].t_ns - window[0].t_ns) * 1e-9 /
                      static_cast<double>(n_init - 1);
    // Per-sample sigma -> density: sigma_c = sigma_d sqrt(dt).
    const double sa = std::sqrt(va / (3.0 * static_cast<double>(n_init))) * std::sqrt(dt);
    const double sg = std::sqrt(vg / (3.0 * static_cast<double>(n_init))) * std::sqrt(dt);
    params.imu.accel_noise_density = std::max(params.imu.accel_noise_density, sa);
    params.imu.gyro_noise_density = std::max(params.imu.gyro_noise_density, sg);
  }
  summary.accel_density = params.imu.accel_noise_density;
  summary.gyro_density = params.imu.gyro_noise_density;

  estimator_params<double> ep;
  ep.filter = params;
  ep.alignment = opt.alignment;
  ep.alignment.gravity = params.gravity;
  ep.window = opt.window;
  ep.reinit_after = opt.reinit_after;
  ep.estimate_pose_noise =
      opt.estimate_pose_noise && !params.adaptive_noise;  // one estimate of R at a time
  ep.noise_inflation = opt.noise_inflation;
  QUADNAV_TRY(ep.validate());
  auto f = std::make_unique<estimator<double, 512>>();
  QUADNAV_TRY(f->set_params(ep));

  // 2. Deliver in arrival order, interleaved with the IMU.
  std::vector<std::size_t> order(poses.size());
  for (std::size_t i = 0; i < order.size(); ++i) order[i] = i;
  std::stable_sort(order.begin(), order.end(), [&](std::size_t a, std::size_t b) {
    return poses[a].t_arrival < poses[b].t_arrival;
  });
  out.clear();
  out.reserve(imu.size());
  std::vector<eskf_state<double>> states;  // with `smoothed`: the state behind each output
  if (smoothed != nullptr) {
    smoothed->clear();
    states.reserve(imu.size());
  }
  auto to_map = [&](const rigid<double>& anchor, fused_sample& o) {
    rigid<double> w;
    w.q = o.q;
    w.p = o.p;
    const rigid<double> m = anchor.inverse() * w;
    o.p = m.p;
    o.q = m.q;
  };
  auto record = [&]() {
    fused_sample o;
    o.t_ns = f->filter().time_ns();
    o.p = f->state().p;
    o.q = f->state().q;
    o.position_sigma = std::sqrt(f->filter().covariance().topLeftCorner<3, 3>().trace() / 3.0);
    to_map(f->world_T_map(), o);
    out.push_back(o);
    if (smoothed != nullptr) {
      eskf_state<double> x;
      if (!f->filter().state_at(o.t_ns, x).ok()) x = eskf_state<double>{};  // never: the newest
      states.push_back(x);
    }
  };
  std::size_t next = 0;
  double last_pose_t = -1.0;
  // Arrival compared in integer ns with the IMU's stamps (as the filter compares times): a pose
  // is delivered once the IMU sample at or after its arrival has been pushed.
  auto ns_of = [](double t) { return static_cast<std::int64_t>(std::llround(t * 1e9)); };
  auto deliver_until = [&](std::int64_t t_now_ns) {
    std::int64_t oldest_delivered = t_now_ns + 1;
    while (next < order.size() && std::max(ns_of(poses[order[next]].t_arrival),
                                           ns_of(poses[order[next]].t_meas)) <= t_now_ns) {
      const std::size_t index = order[next++];
      const timed_pose& z = poses[index];
      ++summary.poses;
      if (last_pose_t >= 0.0 && z.t_meas - last_pose_t > opt.dropout_threshold) ++summary.dropouts;
      last_pose_t = std::max(last_pose_t, z.t_meas);
      const auto t_ns = static_cast<std::int64_t>(std::llround(z.t_meas * 1e9));
      pose_outcome oc = pose_outcome::rejected;
      const status s = f->push_pose(t_ns, z.q, z.p, &oc);
      if (!s.ok() && s != errc::rejected_by_gate) {
        ++summary.poses_refused;
        continue;
      }
      oldest_delivered = std::min(oldest_delivered, t_ns);
      if (outcomes != nullptr) (*outcomes)[index] = oc;
      if (at_exposure != nullptr && f->started()) {
        eskf_state<double> x;
        if (f->state_at(t_ns, x).ok()) {
          fused_sample& o = (*at_exposure)[index];
          o.t_ns = t_ns;
          o.p = x.x.p;
          o.q = x.x.q;
          o.position_sigma = std::sqrt(x.P.topLeftCorner<3, 3>().trace() / 3.0);
          to_map(x.world_T_map, o);
        }
      }
    }
    // A late pose changed the states from its exposure on: read them again (those the history
    // still holds; a restart's states before it fail and are kept).
    if (smoothed != nullptr && f->started())
      for (std::size_t j = states.size(); j-- > 0 && states[j].t_ns >= oldest_delivered;) {
        eskf_state<double> x;
        if (f->filter().state_at(states[j].t_ns, x).ok()) states[j] = x;
      }
  };
  // Each IMU sample, then every pose that has arrived by its time, then the output: the sample
  // at t holds every pose that arrived by t (a running system applies a pose as it arrives).
  for (std::size_t k = 0; k < imu.size(); ++k) {
    const status s = f->push_imu(imu[k]);
    if (!s.ok()) {
      ++summary.imu_rejected;
      continue;
    }
    deliver_until(imu[k].t_ns);
    if (f->started())
      record();
    else
      ++summary.imu_before_start;
  }
  deliver_until(imu.back().t_ns + 1000000000);
  const eskf_stats st_final = f->filter_stats();
  const estimator_stats& es = f->stats();
  summary.poses_accepted = st_final.poses_accepted;
  summary.poses_rejected = st_final.poses_rejected;
  summary.poses_voting = st_final.poses_voting;
  summary.poses_waiting = es.poses_waiting;
  summary.poses_aligned = es.poses_aligned;
  summary.start_poses_dropped = static_cast<std::size_t>(es.first_start_dropped);
  summary.divergence_resets = st_final.divergence_resets;
  summary.reinitialisations = es.reinitialisations;
  summary.reanchors = st_final.reanchors;
  summary.recoveries = st_final.recoveries;
  summary.return_vetoes = st_final.return_vetoes;
  summary.imu_gaps_bridged = f->gaps_bridged();
  summary.start_time =
      es.first_start_ns >= 0 ? static_cast<double>(es.first_start_ns) * 1e-9 : -1.0;
  summary.pose_sigma_position = f->pose_position_sigma();
  summary.pose_sigma_rotation = f->pose_rotation_sigma();
  summary.imu_samples = out.size();
  if (smoothed != nullptr) {
    smoother_stats sst;
    QUADNAV_TRY(rts_smooth(f->filter(), states, &sst));
    summary.smoother_restarts = sst.restarts;
    smoothed->resize(out.size());
    for (std::size_t k = 0; k < out.size(); ++k) {
      fused_sample o;
      o.t_ns = out[k].t_ns;
      o.p = states[k].x.p;
      o.q = states[k].x.q;
      o.position_sigma = std::sqrt(states[k].P.topLeftCorner<3, 3>().trace() / 3.0);
      to_map(states[k].world_T_map, o);
      (*smoothed)[k] = o;
    }
  }
  return status::success();
}

}  // namespace quadnav::fusion
