/// @file
/// Offline fusion of a recorded IMU stream with a recorded visual pose stream (what `quadnav
/// fuse` and the real-data tests run): static initialisation from the first still window,
/// noise inflation from that window's measured spread, poses delivered at their arrival times
/// (late by the VO's latency), and one fused IMU pose per IMU timestamp, expressed in the VO
/// map frame of the first accepted pose.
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
#include "quadnav/fusion/eskf.hpp"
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
  double init_window = 1.0;          ///< s of IMU used for the static initialisation
  bool measure_noise = true;         ///< raise the white-noise densities to the window's spread
  double dropout_threshold = 0.5;    ///< s between poses counted as a dropout
};

struct offline_summary {
  std::size_t imu_samples = 0;      ///< fused outputs (one per accepted IMU sample)
  std::size_t imu_rejected = 0;     ///< IMU samples refused by the filter
  std::size_t imu_gaps_bridged = 0;
  std::size_t poses = 0;
  std::size_t poses_accepted = 0;
  std::size_t poses_rejected = 0;   ///< gated out
  std::size_t poses_voting = 0;     ///< spent agreeing on the first anchor (eskf_params::anchor_votes)
  std::size_t divergence_resets = 0;  ///< run-away estimates re-initialised (eskf_params::reset_after)
  std::size_t poses_refused = 0;    ///< bad input or too old
  std::size_t reanchors = 0;
  std::size_t recoveries = 0;       ///< consistent disagreements taken after widening P
  std::size_t dropouts = 0;
  bool static_init = false;         ///< the first window was still
  double accel_density = 0.0;       ///< white densities used [m/s^2/sqrt(Hz)], [rad/s/sqrt(Hz)]
  double gyro_density = 0.0;
};

/// The IMU densities quadnav uses for the EuRoC ADIS16448 on a flying MAV: its Kalibr
/// densities with the white noise x12 and the bias walks x4, chosen by measurement on training
/// seeds (docs/fusion.md: lower inflation smooths more without dropouts but coasts worse
/// through 2-s dropouts; higher only adds jitter).
inline imu::noise_densities<double> euroc_effective_noise() noexcept {
  return imu::noise_densities<double>{}.scaled(12.0, 4.0);
}

/// Runs the filter over the whole recording. `params.imu` holds the (already inflated)
/// densities; with `measure_noise` each white density becomes max(params, measured in the still
/// window). Fails with `empty_input` (too little IMU data) or a filter status on
/// initialisation; bad samples and poses later on are counted, not fatal.
///
/// `out` is the causal output: at each IMU timestamp, what the filter knew then. With
/// `at_exposure` non-null it also receives one sample per input pose (same index as `poses`):
/// the estimate at that pose's exposure time t_meas given every pose with exposure <= t_meas,
/// read with `eskf::state_at` right after the pose was delivered (at its arrival; the
/// estimate at equal latency with the VO, whose own pose of t_meas also exists only then).
/// A pose the filter refused (bad input, too old) gets t_ns = -1 and a NaN position.
inline status run_offline(const std::vector<imu::imu_sample<double>>& imu,
                          const std::vector<timed_pose>& poses, eskf_params<double> params,
                          const offline_options& opt, std::vector<fused_sample>& out,
                          offline_summary& summary, std::vector<fused_sample>* at_exposure = nullptr) {
  summary = offline_summary{};
  if (at_exposure != nullptr) {
    fused_sample none;
    none.t_ns = -1;
    none.p.setConstant(std::nan(""));
    at_exposure->assign(poses.size(), none);
  }
  if (imu.size() < 50) return status(errc::empty_input, "run_offline: fewer than 50 IMU samples");
  // 1. The initial window.
  std::size_t n_init = 0;
  const std::int64_t t0 = imu.front().t_ns;
  while (n_init < imu.size() &&
         static_cast<double>(imu[n_init].t_ns - t0) * 1e-9 < opt.init_window)
    ++n_init;
  n_init = std::max<std::size_t>(n_init, 20);
  const span<const imu::imu_sample<double>> window(imu.data(), n_init);
  auto init = initialize_static<double>(window);
  summary.static_init = init.has_value();
  if (!init.has_value()) {
    // Not still: take the mean direction anyway, with a wide initial covariance.
    init = initialize_static<double>(window, 1e9, 1e9);
    if (!init.has_value()) return init.error();
  }
  if (opt.measure_noise) {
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
    // Per-sample sigma -> density: sigma_c = sigma_d sqrt(dt). Only while still (otherwise
    // the spread is motion, not noise).
    if (summary.static_init) {
      const double sa = std::sqrt(va / (3.0 * static_cast<double>(n_init))) * std::sqrt(dt);
      const double sg = std::sqrt(vg / (3.0 * static_cast<double>(n_init))) * std::sqrt(dt);
      params.imu.accel_noise_density = std::max(params.imu.accel_noise_density, sa);
      params.imu.gyro_noise_density = std::max(params.imu.gyro_noise_density, sg);
    }
  }
  summary.accel_density = params.imu.accel_noise_density;
  summary.gyro_density = params.imu.gyro_noise_density;

  auto f = std::make_unique<eskf<double, 512>>();
  QUADNAV_TRY(f->set_params(params));
  nominal_state<double> x0;
  x0.q = init->q;
  x0.bg = init->gyro_bias;
  Eigen::Matrix<double, 15, 1> sd;
  const double sv = summary.static_init ? 0.05 : 0.5, st = summary.static_init ? 0.01 : 0.05,
               sbg = summary.static_init ? 0.003 : 0.02;
  sd << 0.01, 0.01, 0.01, sv, sv, sv, st, st, st, 0.1, 0.1, 0.1, sbg, sbg, sbg;
  const Eigen::Matrix<double, 15, 15> P0 = sd.array().square().matrix().asDiagonal();
  QUADNAV_TRY(f->initialize(imu.front(), x0, P0));

  // 2. Deliver in arrival order, interleaved with the IMU.
  std::vector<std::size_t> order(poses.size());
  for (std::size_t i = 0; i < order.size(); ++i) order[i] = i;
  std::stable_sort(order.begin(), order.end(), [&](std::size_t a, std::size_t b) {
    return poses[a].t_arrival < poses[b].t_arrival;
  });
  out.clear();
  out.reserve(imu.size());
  // World-frame outputs, mapped into the first anchor's map frame at the end.
  auto record = [&]() {
    fused_sample o;
    o.t_ns = f->time_ns();
    o.p = f->state().p;
    o.q = f->state().q;
    o.position_sigma = std::sqrt(f->covariance().topLeftCorner<3, 3>().trace() / 3.0);
    out.push_back(o);
  };
  bool have_anchor = false, provisional_set = false;
  rigid<double> first_anchor{}, provisional{};
  std::uint32_t anchor_reanchors = 0, anchor_accepted = 0;
  constexpr std::uint32_t confirm = 3;
  record();
  std::size_t next = 0;
  double last_pose_t = -1.0;
  auto deliver_until = [&](double t_now) {
    while (next < order.size() && poses[order[next]].t_arrival <= t_now) {
      const std::size_t index = order[next++];
      const timed_pose& z = poses[index];
      ++summary.poses;
      if (last_pose_t >= 0.0 && z.t_meas - last_pose_t > opt.dropout_threshold) ++summary.dropouts;
      last_pose_t = std::max(last_pose_t, z.t_meas);
      const auto t_ns = static_cast<std::int64_t>(std::llround(z.t_meas * 1e9));
      const status s = f->push_pose(t_ns, z.q, z.p);
      // The output frame is the first anchor that `confirm` poses accepted under it confirm:
      // an outlier as the very first pose would otherwise set the frame of the whole run.
      if (!have_anchor && f->anchored()) {
        const eskf_stats now = f->stats();
        if (!provisional_set || now.reanchors != anchor_reanchors) {
          provisional_set = true;
          anchor_reanchors = now.reanchors;
          anchor_accepted = now.poses_accepted;
          provisional = f->world_T_map();
        }
        if (now.poses_accepted - anchor_accepted >= confirm) {
          have_anchor = true;
          first_anchor = provisional;
        }
      }
      if (!s.ok() && s != errc::rejected_by_gate) {
        ++summary.poses_refused;
        continue;
      }
      if (at_exposure != nullptr) {
        eskf_state<double> x;
        if (f->state_at(t_ns, x).ok()) {
          fused_sample& o = (*at_exposure)[index];
          o.t_ns = t_ns;
          o.p = x.x.p;
          o.q = x.x.q;
          o.position_sigma = std::sqrt(x.P.topLeftCorner<3, 3>().trace() / 3.0);
        }
      }
    }
  };
  for (std::size_t k = 1; k < imu.size(); ++k) {
    deliver_until(imu[k - 1].t());
    status s = f->push_imu(imu[k]);
    if (s == errc::time_gap) {
      s = f->bridge_gap(imu[k]);
      if (s.ok()) ++summary.imu_gaps_bridged;
    }
    if (!s.ok()) {
      ++summary.imu_rejected;
      continue;
    }
    record();
  }
  deliver_until(imu.back().t() + 1e9);
  const eskf_stats st_final = f->stats();
  summary.poses_accepted = st_final.poses_accepted;
  summary.poses_rejected = st_final.poses_rejected;
  summary.poses_voting = st_final.poses_voting;
  summary.divergence_resets = st_final.divergence_resets;
  summary.reanchors = st_final.reanchors;
  summary.recoveries = st_final.recoveries;
  if (!have_anchor && provisional_set) first_anchor = provisional;  // never confirmed: the last one
  // 3. Into the first anchor's map frame: map_T_imu = (world_T_map)^-1 world_T_imu.
  const rigid<double> map_T_world = first_anchor.inverse();
  auto to_map = [&](fused_sample& o) {
    rigid<double> w;
    w.q = o.q;
    w.p = o.p;
    const rigid<double> m = map_T_world * w;
    o.p = m.p;
    o.q = m.q;
  };
  for (auto& o : out) to_map(o);
  if (at_exposure != nullptr)
    for (auto& o : *at_exposure)
      if (o.t_ns >= 0) to_map(o);
  summary.imu_samples = out.size();
  return status::success();
}

}  // namespace quadnav::fusion
