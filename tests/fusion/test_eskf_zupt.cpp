// Tests of the zero-motion updates of fusion::eskf (push_zero_velocity, push_zero_rate): a
// standing robot without vision stays put with them and runs away quadratically without them,
// the velocity NEES is consistent, a moving robot is gated out with the state untouched, late
// events replay bit for bit, bad input, no allocation, float and double, structured == dense,
// and the real EuRoC IMU at rest (V1_01_easy's first seconds) when ../shared/data is present.
#if defined(__GNUC__) && !defined(__clang__)
#pragma GCC diagnostic ignored \
    "-Wmaybe-uninitialized"  // GCC 12 false positive in AVX-512 intrinsics
#endif
#include <doctest/doctest.h>

#include <algorithm>
#include <cmath>
#include <limits>
#include <memory>
#include <random>
#include <string>
#include <type_traits>
#include <vector>

#include "quadnav/filter/chi_square.hpp"
#include "quadnav/fusion/eskf.hpp"
#include "quadnav/imu/euroc_reader.hpp"
#include "synthetic.hpp"
#include "test_support.hpp"

using namespace quadnav;
using namespace quadnav::fusion;

namespace {

template <class S, class Policy = structured_covariance>
using filter_t = eskf<S, 256, Policy>;

constexpr double imu_rate = 200.0;
constexpr int zupt_every = 20;  // samples: 10 Hz

/// A robot standing on its legs: attitude fixed (zero body rate), the velocity sways. The
/// truth velocity at every ZUPT instant t_k = k * 0.1 s is an independent N(0, sway^2 I) draw
/// c_k and the acceleration is constant over [t_k, t_k+1) (c_k+1 - c_k) / 0.1 s, so that
/// "v(t_k) = 0 with sigma = sway" is exactly the measurement model y = v + n of the filter
/// (n = -c_k independent of the filter's prior error, which only depends on c_0..c_k-1 and the
/// IMU noise). sway = 0 is a robot at perfect rest. The IMU is eq. 13 (seeded noise, walking
/// biases), the truth integrated with the filter's own discrete equations (as synthetic.hpp).
struct still_data {
  std::vector<imu::imu_sample<double>> imu;
  std::vector<qn_synth::truth_sample> truth;  // one per IMU sample
  std::vector<Eigen::Vector3d> accel_w;       // truth world acceleration held after each sample
};

struct still_options {
  double duration = 100.0;
  double sway = 0.0;  // m/s per axis at the ZUPT instants
  imu::noise_densities<double> noise{};
  Eigen::Vector3d ba0 = Eigen::Vector3d(0.05, -0.03, 0.08);
  Eigen::Vector3d bg0 = Eigen::Vector3d(0.004, -0.006, 0.005);
};

still_data make_still(const still_options& o, std::uint64_t seed) {
  still_data d;
  imu::noise_generator<double> gen(o.noise, seed);
  gen.set_biases(o.ba0, o.bg0);
  std::mt19937_64 rng(seed * 31 + 7);
  std::normal_distribution<double> n01(0.0, 1.0);
  const double dt = 1.0 / imu_rate;
  const auto steps = static_cast<std::size_t>(o.duration * imu_rate);
  const Eigen::Vector3d g(0, 0, -9.81);
  auto draw = [&] {
    return Eigen::Vector3d(o.sway * n01(rng), o.sway * n01(rng), o.sway * n01(rng));
  };
  qn_synth::truth_sample x;
  x.t_ns = 1000000000LL;
  x.p = Eigen::Vector3d(0.3, -0.2, 0.45);
  x.q = Eigen::Quaterniond(Eigen::AngleAxisd(0.7, Eigen::Vector3d::UnitZ()) *
                           Eigen::AngleAxisd(0.04, Eigen::Vector3d::UnitX()) *
                           Eigen::AngleAxisd(-0.03, Eigen::Vector3d::UnitY()));
  Eigen::Vector3d c_now = draw(), c_next = draw();
  x.v = c_now;
  const double window = static_cast<double>(zupt_every) * dt;
  for (std::size_t k = 0; k <= steps; ++k) {
    if (k % zupt_every == 0 && k > 0) {
      x.v = c_next;  // removes the rounding of the held acceleration: v(t_k) = c_k exactly
      c_now = c_next;
      c_next = draw();
    }
    const Eigen::Vector3d a_w = (c_next - c_now) / window;
    const Eigen::Vector3d f_true = x.q.conjugate() * (a_w - g);
    imu::imu_sample<double> s;
    s.t_ns = x.t_ns;
    gen.corrupt(dt, f_true, Eigen::Vector3d::Zero(), s.accel, s.gyro);
    x.ba = gen.accel_bias();
    x.bg = gen.gyro_bias();
    d.imu.push_back(s);
    d.truth.push_back(x);
    d.accel_w.push_back(a_w);
    x.p += x.v * dt + 0.5 * a_w * dt * dt;
    x.v += a_w * dt;
    x.t_ns += static_cast<std::int64_t>(std::llround(dt * 1e9));
  }
  return d;
}

/// A filter started at the true pose and velocity with UNKNOWN biases (zero estimate, the
/// synthetic prior initial_cov: 0.1 m/s^2 and 0.01 rad/s), or (perturb_seed != 0) at a state
/// drawn from initial_cov around the truth (for NEES).
template <class S, class Policy = structured_covariance>
std::unique_ptr<filter_t<S, Policy>> start_still(const still_data& d, const still_options& o,
                                                 bool gate = true, std::uint64_t perturb_seed = 0) {
  qn_synth::options so;
  so.noise = o.noise;
  auto prm = qn_synth::params_for<S>(so, qn_synth::euroc_imu_T_cam());
  if (!gate) prm.gate_probability = S(1);
  auto f = std::make_unique<filter_t<S, Policy>>(prm);
  nominal_state<S> x0;
  x0.p = d.truth[0].p.cast<S>();
  x0.v = d.truth[0].v.cast<S>();
  x0.q = d.truth[0].q.cast<S>();
  if (perturb_seed != 0) x0 = qn_synth::perturbed_start<S>(d.truth[0], perturb_seed);
  REQUIRE(f->initialize(qn_synth::cast_sample<S>(d.imu[0]), x0, qn_synth::initial_cov().cast<S>())
              .ok());
  REQUIRE(f->set_anchor(rigid<S>{}).ok());
  return f;
}

/// Noisy camera pose of the still data at IMU sample k + `offset_s` (map = world).
struct cam_pose {
  std::int64_t t_ns;
  Eigen::Quaterniond q;
  Eigen::Vector3d p;
};
cam_pose pose_of(const still_data& d, std::size_t k, double offset_s, std::mt19937_64& rng,
                 double sigma) {
  std::normal_distribution<double> n01(0.0, 1.0);
  const auto& x = d.truth[k];
  rigid<double> wi;
  wi.q = x.q;
  wi.p = x.p + x.v * offset_s + 0.5 * d.accel_w[k] * offset_s * offset_s;
  const rigid<double> wc = wi * qn_synth::euroc_imu_T_cam();
  cam_pose m;
  m.t_ns = x.t_ns + static_cast<std::int64_t>(std::llround(offset_s * 1e9));
  m.p = wc.p + sigma * Eigen::Vector3d(n01(rng), n01(rng), n01(rng));
  m.q =
      (wc.q * so3_exp<double>(sigma * Eigen::Vector3d(n01(rng), n01(rng), n01(rng)))).normalized();
  return m;
}

template <class F>
bool same_estimate(const F& a, const F& b) {
  const auto& x = a.current();
  const auto& y = b.current();
  return x.t_ns == y.t_ns && x.x.p == y.x.p && x.x.v == y.x.v && x.x.q.coeffs() == y.x.q.coeffs() &&
         x.x.ba == y.x.ba && x.x.bg == y.x.bg && x.P == y.P;
}

template <class F>
bool same_state(const F& a, const F& b) {
  const auto& x = a.stats();
  const auto& y = b.stats();
  return same_estimate(a, b) && x.poses_accepted == y.poses_accepted &&
         x.poses_rejected == y.poses_rejected &&
         x.zero_velocity_accepted == y.zero_velocity_accepted &&
         x.zero_velocity_rejected == y.zero_velocity_rejected &&
         x.zero_rate_accepted == y.zero_rate_accepted &&
         x.zero_rate_rejected == y.zero_rate_rejected && a.history_size() == b.history_size();
}

/// The position error bound of a robot at rest under ZUPTs every `period` s with sigma `sv`,
/// after `T` s, per axis (1 sigma). Position is unobserved; the filter's best estimate of it is
/// in effect the integral of the ZUPT velocities (a double integrator with velocity
/// measurements: the accelerometer's part of the position error is stationary, the part of
/// the measurement noise grows), so its error variance grows at the measurement noise's
/// continuous-time density sv^2 period per second: var(T) = var(0) + sv^2 period T. That is
/// what the filter's P believes; at perfect rest the real measurement noise is zero, so the
/// real error is below it (it keeps only the stationary accelerometer part, millimetres).
double predicted_position_sigma(double sv, double period, double T, double sigma0) {
  return std::sqrt(sigma0 * sigma0 + sv * sv * period * T);
}

}  // namespace

template class quadnav::fusion::eskf<float, 16, quadnav::fusion::dense_covariance>;

TEST_SUITE("fusion/eskf_zupt") {
  TEST_CASE_TEMPLATE(
      "standing 100 s without vision: ZUPT keeps the position within cm, without it it runs away",
      S, float, double) {
    still_options o;  // at perfect rest, the datasheet IMU with biases 0.1 m/s^2, 8 mrad/s
    const double sv = 0.01;
    // Per axis 1 sigma (derivation at predicted_position_sigma): 0.01 m/s sqrt(0.1 s 100 s)
    // = 3.2 cm after 100 s (the start is the true position). The bound: 4 sigma on the norm of
    // the 3 axes (chi(3) exceeds 4 with probability 1e-3), 12.6 cm. At perfect rest the real
    // error is far below it (measured about 1 mm): asserted below against a tenth of it too,
    // a "few cm" that a filter whose ZUPT did not also correct position (through P_pv) misses.
    const double sp = predicted_position_sigma(sv, 0.1, o.duration, 0.0);
    const double bound = 4.0 * sp;
    double worst = 0;
    for (std::uint64_t seed : {11u, 12u, 13u}) {
      const auto d = make_still(o, seed);
      auto with = start_still<S>(d, o);
      auto without = start_still<S>(d, o);
      double err_with = 0, err_without_half = 0, err_without = 0;
      for (std::size_t k = 1; k < d.imu.size(); ++k) {
        const auto s = qn_synth::cast_sample<S>(d.imu[k]);
        REQUIRE(with->push_imu(s).ok());
        REQUIRE(without->push_imu(s).ok());
        if (k % zupt_every == 0) REQUIRE(with->push_zero_velocity(s.t_ns, S(sv)).ok());
        err_with =
            std::max(err_with, (with->state().p.template cast<double>() - d.truth[k].p).norm());
        if (k == d.imu.size() / 2)
          err_without_half = (without->state().p.template cast<double>() - d.truth[k].p).norm();
      }
      err_without = (without->state().p.template cast<double>() - d.truth.back().p).norm();
      MESSAGE("seed "
              << seed << ": worst position error with ZUPT " << err_with << " m (bound " << bound
              << ", filter sigma "
              << std::sqrt(
                     with->covariance().template block<3, 3>(0, 0).template cast<double>().trace() /
                     3.0)
              << "), without: " << err_without_half << " m at 50 s, " << err_without
              << " m at 100 s");
      CHECK(err_with < bound);
      CHECK(err_with < 0.1 * bound);
      // The filter's own position sigma is the derived one (to 20 %; it adds the stationary
      // accelerometer part): its P is honest.
      const double sp_f = std::sqrt(
          with->covariance().template block<3, 3>(0, 0).template cast<double>().trace() / 3.0);
      CHECK(sp_f > 0.8 * std::sqrt(sp * sp + 0.02 * 0.02));
      CHECK(sp_f < 1.2 * std::sqrt(sp * sp + 0.02 * 0.02));
      CHECK(with->stats().zero_velocity_accepted >= 495);  // of 500; a 0.999 gate
      // Dead reckoning with a 0.1 m/s^2 bias error: 0.5 b t^2 = 500 m; quadratic: x4 for x2 time.
      CHECK(err_without > 100.0);
      CHECK(err_without > 3.0 * err_without_half);
      // The velocity stays bounded too (its steady-state sigma is ~2.5 mm/s).
      CHECK((with->state().v.template cast<double>() - d.truth.back().v).norm() < 0.02);
      worst = std::max(worst, err_with);
    }
    CHECK(worst > 0);  // the data does drift: the bound is not vacuous
  }

  TEST_CASE(
      "the velocity and position NEES stay consistent under ZUPT (Monte-Carlo, swaying stance)") {
    still_options o;
    o.duration = 30;
    o.sway = 0.01;
    o.noise = o.noise.scaled(3.0, 2.0);
    const int runs = 25;
    std::vector<double> nees_v, nees_p;  // per check time, summed over runs
    double nees_v_all = 0, nees_all = 0, nees_att = 0, nees_ba = 0, nees_bg = 0;
    long n_all = 0;
    for (int r = 0; r < runs; ++r) {
      const auto d = make_still(o, 500 + static_cast<std::uint64_t>(r));
      auto f = start_still<double>(d, o, true, 900 + static_cast<std::uint64_t>(r));
      std::size_t check = 0;
      for (std::size_t k = 1; k < d.imu.size(); ++k) {
        REQUIRE(f->push_imu(d.imu[k]).ok());
        if (k % zupt_every != 0) continue;
        const status st = f->push_zero_velocity(d.imu[k].t_ns, o.sway);
        CHECK((st.ok() || st == errc::rejected_by_gate));
        if (k % 200 == 0 && k >= 1000) {  // every 1 s after 5 s
          const auto e = qn_synth::error_state(d.truth[k], f->state());
          const Eigen::Vector3d ev = e.segment<3>(3), ep = e.segment<3>(0);
          const double nv = ev.dot(f->covariance().block<3, 3>(3, 3).ldlt().solve(ev));
          const double np = ep.dot(f->covariance().block<3, 3>(0, 0).ldlt().solve(ep));
          if (nees_v.size() <= check) {
            nees_v.push_back(0);
            nees_p.push_back(0);
          }
          nees_v[check] += nv;
          nees_p[check++] += np;
          nees_v_all += nv;
          nees_all += e.dot(f->covariance().ldlt().solve(e));
          auto block_nees = [&](int i) {
            const Eigen::Vector3d eb = e.segment<3>(i);
            return eb.dot(f->covariance().block<3, 3>(i, i).ldlt().solve(eb));
          };
          nees_att += block_nees(6);
          nees_ba += block_nees(9);
          nees_bg += block_nees(12);
          ++n_all;
        }
      }
    }
    const auto b3 = filter::average_chi_square_bounds(0.99, 3, runs);
    int out_v = 0, out_p = 0;
    for (std::size_t i = 0; i < nees_v.size(); ++i) {
      const double av = nees_v[i] / runs, ap = nees_p[i] / runs;
      if (av < b3.lo || av > b3.hi) ++out_v;
      if (ap < b3.lo || ap > b3.hi) ++out_p;
    }
    const double mean_v = nees_v_all / static_cast<double>(n_all);
    const double mean_15 = nees_all / static_cast<double>(n_all);
    const auto b15 = filter::average_chi_square_bounds(0.99, 15, runs);
    MESSAGE("velocity NEES: mean " << mean_v << ", " << out_v << " of " << nees_v.size()
                                   << " times outside [" << b3.lo << ", " << b3.hi << "]; position "
                                   << out_p << " outside; 15-state mean " << mean_15 << " in ["
                                   << b15.lo << ", " << b15.hi << "]; attitude "
                                   << nees_att / static_cast<double>(n_all) << ", b_a "
                                   << nees_ba / static_cast<double>(n_all) << ", b_g "
                                   << nees_bg / static_cast<double>(n_all));
    CHECK(out_v <= static_cast<int>(nees_v.size()) / 10);
    CHECK(out_p <= static_cast<int>(nees_p.size()) / 10);
    CHECK(mean_v > b3.lo);
    CHECK(mean_v < b3.hi);
    // The whole state is NOT asserted consistent: under ZUPT alone yaw and the vertical gyro
    // bias are only weakly observable (through the rotating residual of the horizontal
    // accelerometer bias) and the EKF, linearised at its own estimate, takes spurious
    // information about them: the known inconsistency of EKFs in unobservable directions
    // (Huang, Mourikis, Roumeliotis, "Observability-based rules for designing consistent EKF
    // SLAM estimators", IJRR 2010). Measured 15-state mean 22 against [12.3, 18.0]; bounded
    // here at twice the upper limit so that a real regression still fails.
    CHECK(mean_15 > b15.lo);
    CHECK(mean_15 < 2.0 * b15.hi);
  }

  TEST_CASE("zero-rate updates learn the yaw gyro bias that ZUPT alone cannot") {
    still_options o;
    o.duration = 30;
    // Per-sample gyro white noise: 1.7e-4 rad/s/sqrt(Hz) * sqrt(200 Hz) = 2.4e-3 rad/s.
    const double sr = o.noise.gyro_noise_density * std::sqrt(imu_rate) * 1.2;
    const auto d = make_still(o, 77);
    auto zv = start_still<double>(d, o);
    auto zr = start_still<double>(d, o);
    for (std::size_t k = 1; k < d.imu.size(); ++k) {
      REQUIRE(zv->push_imu(d.imu[k]).ok());
      REQUIRE(zr->push_imu(d.imu[k]).ok());
      if (k % zupt_every != 0) continue;
      REQUIRE(zv->push_zero_velocity(d.imu[k].t_ns, 0.01).ok());
      REQUIRE(zr->push_zero_velocity(d.imu[k].t_ns, 0.01).ok());
      REQUIRE(zr->push_zero_rate(d.imu[k].t_ns, sr).ok());
    }
    const auto e_zv = qn_synth::error_state(d.truth.back(), zv->state());
    const auto e_zr = qn_synth::error_state(d.truth.back(), zr->state());
    // The bias estimate is the mean of 300 readings of 2.4e-3 rad/s noise: 1.4e-4 rad/s;
    // 5 sigma allowed. Without the rate update the yaw bias (5e-3) is unobservable.
    MESSAGE("gyro bias z error: ZUPT " << e_zv(14) << ", ZUPT + zero rate " << e_zr(14)
                                       << " rad/s; yaw error " << e_zv(8) << " vs " << e_zr(8)
                                       << " rad");
    CHECK(std::abs(e_zr(14)) < 7e-4);
    // Without: the bias along the world vertical (in the body frame R^T e_z) is only weakly
    // observable (a yaw drift rotates the residual horizontal accelerometer bias) and keeps a
    // large part of its initial error (the truth's 5e-3 rad/s, mostly about body z): measured
    // 1.8e-3 after 30 s, against 3e-4 with the zero-rate update.
    const Eigen::Vector3d up_b = d.truth.back().q.conjugate() * Eigen::Vector3d::UnitZ();
    const double vert_zv = up_b.dot(e_zv.segment<3>(12)), vert_zr = up_b.dot(e_zr.segment<3>(12));
    MESSAGE("vertical gyro bias error: ZUPT " << vert_zv << ", with zero rate " << vert_zr);
    CHECK(std::abs(vert_zv) > 1e-3);
    CHECK(std::abs(vert_zr) < 7e-4);
    CHECK(std::abs(vert_zr) < 0.3 * std::abs(vert_zv));
    CHECK(e_zr.segment<3>(12).norm() < 1e-3);
    CHECK(std::abs(e_zr(8)) < 0.3 * std::abs(e_zv(8)));
    CHECK(zr->covariance()(14, 14) < 0.01 * zv->covariance()(14, 14));
    CHECK(zr->stats().zero_rate_accepted >= 295);
  }

  TEST_CASE("a moving robot is gated out: rejected_by_gate, the estimate untouched") {
    qn_synth::options o;
    o.duration = 20;
    const auto d = qn_synth::make(o, 4);
    auto prm = qn_synth::params_for<double>(o, d.imu_T_cam);
    auto f = std::make_unique<filter_t<double>>(prm);
    REQUIRE(f->initialize(d.imu[0], qn_synth::perturbed_start<double>(d.truth[0], 4),
                          qn_synth::initial_cov())
                .ok());
    REQUIRE(f->set_anchor(rigid<double>{}).ok());
    std::size_t next = 0;
    int tried = 0, rejected = 0;
    for (std::size_t k = 1; k < d.imu.size(); ++k) {
      REQUIRE(f->push_imu(d.imu[k]).ok());
      while (next < d.poses.size() && d.poses[next].imu_index == k) {
        const auto& m = d.poses[next++];
        const status s = f->push_pose(m.t_ns, m.q, m.p);
        REQUIRE((s.ok() || s == errc::rejected_by_gate));
      }
      // After 3 s of vision, every 0.5 s while the truth moves faster than 0.2 m/s.
      if (k >= 600 && k % 100 == 0 && d.truth[k].v.norm() > 0.2) {
        auto before = std::make_unique<filter_t<double>>(*f);
        pose_outcome out = pose_outcome::accepted;
        const status s = f->push_zero_velocity(d.imu[k].t_ns, 0.02, &out);
        ++tried;
        if (s == errc::rejected_by_gate) {
          ++rejected;
          CHECK(out == pose_outcome::rejected);
          CHECK(same_estimate(*f, *before));
          CHECK(f->stats().zero_velocity_rejected == before->stats().zero_velocity_rejected + 1);
          CHECK(f->stats().zero_velocity_accepted == before->stats().zero_velocity_accepted);
        }
        // The same for the rate: the body turns at >= 0.05 rad/s most of the time.
        const Eigen::Vector3d w = d.imu[k].gyro - d.truth[k].bg;
        if (w.norm() > 0.05) {
          auto before_r = std::make_unique<filter_t<double>>(*f);
          CHECK(f->push_zero_rate(d.imu[k].t_ns, 0.003) == errc::rejected_by_gate);
          CHECK(same_estimate(*f, *before_r));
          CHECK(f->stats().zero_rate_rejected == before_r->stats().zero_rate_rejected + 1);
        }
      }
    }
    MESSAGE("moving: " << rejected << " of " << tried << " zero-velocity updates rejected");
    CHECK(tried >= 15);
    CHECK(rejected == tried);
    CHECK(f->stats().poses_rejected <= 2);  // the pose stream did not notice
  }

  TEST_CASE(
      "a known stand recovers a velocity that left its covariance (zero_velocity_recover_after)") {
    // A robot at rest whose filter believes it moves at 1.5 m/s with a 1-sigma of 5 cm/s (a
    // velocity coasted outside its covariance through a long VO loss). The chi-square(3) gate
    // refuses every zero-velocity update, and the estimate runs away; with the recovery (the
    // caller knows the robot stands) the fourth is applied after widening P, and the rest
    // hold the estimate.
    still_options o;
    o.duration = 30;
    const auto d = make_still(o, 21);
    auto run = [&](int recover_after, double& final_error, std::size_t& accepted,
                   std::size_t& recovered, std::size_t& first_accept) {
      qn_synth::options so;
      so.noise = o.noise;
      auto prm = qn_synth::params_for<double>(so, qn_synth::euroc_imu_T_cam());
      prm.zero_velocity_recover_after = recover_after;
      auto f = std::make_unique<filter_t<double>>(prm);
      nominal_state<double> x0;
      x0.p = d.truth[0].p;
      x0.v = d.truth[0].v + Eigen::Vector3d(1.5, -0.4, 0.0);
      x0.q = d.truth[0].q;
      Eigen::Matrix<double, 15, 15> P0 = qn_synth::initial_cov();
      P0.block<3, 3>(3, 3) = 0.05 * 0.05 * Eigen::Matrix3d::Identity();
      REQUIRE(f->initialize(d.imu[0], x0, P0).ok());
      REQUIRE(f->set_anchor(rigid<double>{}).ok());
      int calls = 0;
      first_accept = 0;
      for (std::size_t k = 1; k < d.imu.size(); ++k) {
        REQUIRE(f->push_imu(d.imu[k]).ok());
        if (k % zupt_every != 0) continue;
        ++calls;
        const std::uint32_t before = f->stats().zero_velocity_rejected;
        const status st = f->push_zero_velocity(d.imu[k].t_ns, 0.02);
        REQUIRE((st.ok() || st == errc::rejected_by_gate));
        if (!st.ok()) CHECK(f->stats().zero_velocity_rejected == before + 1);
        if (st.ok() && first_accept == 0) first_accept = static_cast<std::size_t>(calls);
      }
      final_error = (f->state().p - d.truth.back().p).norm();
      accepted = f->stats().zero_velocity_accepted;
      recovered = f->stats().zero_velocity_recovered;
    };
    double err_off = 0, err_on = 0;
    std::size_t acc_off = 0, acc_on = 0, rec_off = 0, rec_on = 0, first_off = 0, first_on = 0;
    run(0, err_off, acc_off, rec_off, first_off);
    run(3, err_on, acc_on, rec_on, first_on);
    MESSAGE("off: " << acc_off << " accepted, error " << err_off << " m after 30 s; on: " << acc_on
                    << " accepted (" << rec_on << " recovered, the first at call " << first_on
                    << "), error " << err_on << " m");
    CHECK(acc_off < 10);  // a few, late, once the run-away velocity's P has grown
    CHECK(rec_off == 0);
    CHECK(err_off > 40.0);  // 1.5 m/s for 30 s
    CHECK(first_on == 4);   // three gated out, the fourth recovers
    CHECK(rec_on >= 1);
    CHECK(acc_on >= 290);  // of 300
    // Position is not observed by a ZUPT: what the wrong velocity covered before the recovery
    // stays (the 3 gated-out calls' 0.3-0.4 s at 1.55 m/s, about 0.5 m), nothing after it.
    CHECK(err_on < 0.8);
    CHECK(err_on < err_off / 100.0);
    // Bad setting: negative is refused.
    qn_synth::options so;
    auto prm = qn_synth::params_for<double>(so, qn_synth::euroc_imu_T_cam());
    prm.zero_velocity_recover_after = -1;
    filter_t<double> g(qn_synth::params_for<double>(so, qn_synth::euroc_imu_T_cam()));
    CHECK(g.set_params(prm) == errc::invalid_argument);
  }

  TEST_CASE("late poses after ZUPTs, and late ZUPTs, equal the in-order run bit for bit") {
    still_options o;
    o.duration = 20;
    o.sway = 0.005;
    const auto d = make_still(o, 909);
    std::mt19937_64 rng(3);
    std::vector<std::pair<std::size_t, cam_pose>> poses;  // (IMU index at or before it, pose)
    for (std::size_t k = 10; k + 1 < d.imu.size(); k += 10)
      poses.push_back({k, pose_of(d, k, 0.0023, rng, 0.005)});
    auto in_order = start_still<double>(d, o);
    auto late_pose = start_still<double>(d, o);  // poses 80 ms (16 samples) late: after 1-2 ZUPTs
    auto late_zupt = start_still<double>(d, o);  // ZUPTs 45 ms (9 samples) late: after poses
    auto ok_or_gated = [](const status& st) { return st.ok() || st == errc::rejected_by_gate; };
    std::size_t n_in = 0, n_lp = 0;
    for (std::size_t k = 1; k < d.imu.size(); ++k) {
      REQUIRE(in_order->push_imu(d.imu[k]).ok());
      REQUIRE(late_pose->push_imu(d.imu[k]).ok());
      REQUIRE(late_zupt->push_imu(d.imu[k]).ok());
      if (k % zupt_every == 0) {  // a 0.1 % gate-out is legitimate (seen under qemu-aarch64)
        REQUIRE(ok_or_gated(in_order->push_zero_velocity(d.imu[k].t_ns, 0.005)));
        REQUIRE(ok_or_gated(in_order->push_zero_rate(d.imu[k].t_ns, 0.003)));
        REQUIRE(ok_or_gated(late_pose->push_zero_velocity(d.imu[k].t_ns, 0.005)));
        REQUIRE(ok_or_gated(late_pose->push_zero_rate(d.imu[k].t_ns, 0.003)));
      }
      if (k > 9 && (k - 9) % zupt_every == 0) {
        const status a = late_zupt->push_zero_velocity(d.imu[k - 9].t_ns, 0.005);
        REQUIRE((a.ok() || a == errc::rejected_by_gate));
        const status b = late_zupt->push_zero_rate(d.imu[k - 9].t_ns, 0.003);
        REQUIRE((b.ok() || b == errc::rejected_by_gate));
      }
      while (n_in < poses.size() && poses[n_in].first + 1 == k) {
        const auto& m = poses[n_in++].second;
        const status s = in_order->push_pose(m.t_ns, m.q, m.p);
        REQUIRE((s.ok() || s == errc::rejected_by_gate));
        const status s2 = late_zupt->push_pose(m.t_ns, m.q, m.p);
        REQUIRE((s2.ok() || s2 == errc::rejected_by_gate));
      }
      while (n_lp < poses.size() && poses[n_lp].first + 17 == k) {
        const auto& m = poses[n_lp++].second;
        const status s = late_pose->push_pose(m.t_ns, m.q, m.p);
        REQUIRE((s.ok() || s == errc::rejected_by_gate));
      }
    }
    // Finish: the late streams' last events arrive after the last IMU sample.
    while (n_lp < poses.size()) {
      const auto& m = poses[n_lp++].second;
      REQUIRE(ok_or_gated(late_pose->push_pose(m.t_ns, m.q, m.p)));
    }
    for (std::size_t k = d.imu.size() - 9; k < d.imu.size(); ++k)
      if (k % zupt_every == 0) {
        REQUIRE(ok_or_gated(late_zupt->push_zero_velocity(d.imu[k].t_ns, 0.005)));
        REQUIRE(ok_or_gated(late_zupt->push_zero_rate(d.imu[k].t_ns, 0.003)));
      }
    CHECK(in_order->stats().poses_accepted >= poses.size() - 3);
    CHECK(in_order->stats().zero_velocity_accepted + in_order->stats().zero_velocity_rejected ==
          (d.imu.size() - 1) / zupt_every);
    CHECK(same_state(*in_order, *late_pose));
    CHECK(same_state(*in_order, *late_zupt));
    // state_at agrees too (the history holds the ZUPT events).
    filter_t<double>::filter_state a, b;
    const std::int64_t t_q = d.imu[d.imu.size() - 30].t_ns + 1000000;
    REQUIRE(in_order->state_at(t_q, a).ok());
    REQUIRE(late_pose->state_at(t_q, b).ok());
    CHECK(a.x.p == b.x.p);
    CHECK(a.P == b.P);
  }

  TEST_CASE("structured == dense for the zero-motion updates") {
    still_options o;
    o.duration = 10;
    o.sway = 0.005;
    const auto d = make_still(o, 31);
    std::mt19937_64 rng(8);
    auto a = start_still<double>(d, o, false);
    auto b = start_still<double, dense_covariance>(d, o, false);
    for (std::size_t k = 1; k < d.imu.size(); ++k) {
      REQUIRE(a->push_imu(d.imu[k]).ok());
      REQUIRE(b->push_imu(d.imu[k]).ok());
      if (k % zupt_every == 0) {
        REQUIRE(a->push_zero_velocity(d.imu[k].t_ns, 0.005).ok());
        REQUIRE(b->push_zero_velocity(d.imu[k].t_ns, 0.005).ok());
        REQUIRE(a->push_zero_rate(d.imu[k].t_ns, 0.003).ok());
        REQUIRE(b->push_zero_rate(d.imu[k].t_ns, 0.003).ok());
      }
      if (k % 40 == 7) {
        const auto m = pose_of(d, k - 5, 0.001, rng, 0.005);
        REQUIRE(a->push_pose(m.t_ns, m.q, m.p).ok());
        REQUIRE(b->push_pose(m.t_ns, m.q, m.p).ok());
      }
    }
    CHECK((a->state().p - b->state().p).norm() < 1e-9);
    CHECK((a->state().bg - b->state().bg).norm() < 1e-12);
    CHECK((a->covariance() - b->covariance()).cwiseAbs().maxCoeff() <
          1e-9 * a->covariance().cwiseAbs().maxCoeff());
    // And the single update against a long-double Kalman reference on a random P.
    auto one = start_still<double>(d, o, false);
    Eigen::Matrix<long double, 15, 15> P = one->covariance().cast<long double>();
    const Eigen::Matrix<long double, 3, 1> v = one->state().v.cast<long double>();
    const long double var = 0.005L * 0.005L;
    Eigen::Matrix<long double, 15, 3> PHt = P.middleCols<3>(3);
    Eigen::Matrix<long double, 3, 3> Sl = P.block<3, 3>(3, 3);
    Sl.diagonal().array() += var;
    const Eigen::Matrix<long double, 15, 3> K = PHt * Sl.inverse();
    const Eigen::Matrix<long double, 15, 15> Pl = P - K * PHt.transpose();
    const Eigen::Matrix<long double, 15, 1> dx = K * (-v);
    REQUIRE(one->push_zero_velocity(one->time_ns(), 0.005).ok());
    const double scale = static_cast<double>(P.cwiseAbs().maxCoeff());
    CHECK(static_cast<double>((one->covariance().cast<long double>() - Pl).cwiseAbs().maxCoeff()) <
          1e-12 * scale);
    CHECK(static_cast<double>(
              (one->state().v.cast<long double>() - (v + dx.segment<3>(3))).norm()) < 1e-12);
  }

  TEST_CASE_TEMPLATE(
      "bad zero-motion input is rejected with a status and the filter stays as it was", S, float,
      double) {
    still_options o;
    o.duration = 2;
    const auto d = make_still(o, 8);
    auto f = start_still<S>(d, o);
    for (std::size_t k = 1; k < 200; ++k)
      REQUIRE(f->push_imu(qn_synth::cast_sample<S>(d.imu[k])).ok());
    auto ref = std::make_unique<filter_t<S>>(*f);
    const std::int64_t t = d.imu[199].t_ns;
    const S nan = std::numeric_limits<S>::quiet_NaN(), inf = std::numeric_limits<S>::infinity();
    CHECK(f->push_zero_velocity(t, nan) == errc::not_finite);
    CHECK(f->push_zero_velocity(t, inf) == errc::not_finite);
    CHECK(f->push_zero_velocity(t, S(0)) == errc::invalid_argument);
    CHECK(f->push_zero_velocity(t, S(-0.01)) == errc::invalid_argument);
    CHECK(f->push_zero_velocity(d.imu[0].t_ns - 1, S(0.01)) == errc::too_old);
    CHECK(f->push_zero_velocity(t + 500000000, S(0.01)) == errc::time_gap);
    CHECK(f->push_zero_rate(t, nan) == errc::not_finite);
    CHECK(f->push_zero_rate(t, S(0)) == errc::invalid_argument);
    CHECK(f->push_zero_rate(d.imu[0].t_ns - 1, S(0.01)) == errc::too_old);
    CHECK(f->push_zero_rate(t + 500000000, S(0.01)) == errc::time_gap);
    CHECK(same_state(*f, *ref));
    filter_t<S> fresh;
    CHECK(fresh.push_zero_velocity(t, S(0.01)) == errc::not_initialized);
    CHECK(fresh.push_zero_rate(t, S(0.01)) == errc::not_initialized);
    // A valid one between IMU samples (a partial interval) and one at an old time inside the
    // history both work.
    CHECK(f->push_zero_velocity(t + 1000000, S(0.01)).ok());
    CHECK(f->push_zero_velocity(d.imu[150].t_ns, S(0.01)).ok());
    CHECK(f->stats().zero_velocity_accepted == 2);
  }

  TEST_CASE("no heap allocation per ZUPT, per zero-rate update, per late pose or ZUPT") {
    still_options o;
    o.duration = 5;
    o.sway = 0.005;
    const auto d = make_still(o, 21);
    std::mt19937_64 rng(2);
    std::vector<cam_pose> poses;
    for (std::size_t k = 10; k + 1 < d.imu.size(); k += 10)
      poses.push_back(pose_of(d, k, 0.0, rng, 0.005));
    auto f = start_still<double>(d, o);
    std::size_t next = 0;
    quadnav_test::alloc_counter allocs;
    for (std::size_t k = 1; k < d.imu.size(); ++k) {
      CHECK(f->push_imu(d.imu[k]).ok());
      if (k % zupt_every == 0) {
        CHECK(f->push_zero_velocity(d.imu[k].t_ns, 0.005).ok());
        CHECK(f->push_zero_rate(d.imu[k - 3].t_ns, 0.003).ok());  // 15 ms late
      }
      while (next < poses.size() && (next + 1) * 10 + 12 == k) {  // 60 ms late
        const auto& m = poses[next++];
        CHECK(f->push_pose(m.t_ns, m.q, m.p).ok());
      }
    }
    CHECK(allocs.count() == 0);
    CHECK(f->stats().zero_velocity_accepted > 20);
    CHECK(f->stats().poses_accepted > 40);
  }

  TEST_CASE_TEMPLATE("gain_small (hand-written LDLT substitutions) equals Eigen's LDLT solve", S,
                     float, double) {
    std::mt19937 rng(17);
    std::normal_distribution<double> n01(0, 1);
    const double eps = static_cast<double>(std::numeric_limits<S>::epsilon());
    for (int trial = 0; trial < 50; ++trial) {
      Eigen::Matrix<S, 6, 6> A;
      for (int i = 0; i < 36; ++i) A(i) = static_cast<S>(n01(rng));
      // Unevenly scaled (pivoting matters): diagonal scales 0.1 .. 10.
      Eigen::Matrix<S, 6, 1> sc;
      for (int i = 0; i < 6; ++i)
        sc(i) = static_cast<S>(std::pow(10.0, -1.0 + static_cast<double>((trial + i) % 3)));
      const Eigen::Matrix<S, 6, 6> Sm = sc.asDiagonal() *
                                        (A * A.transpose() + Eigen::Matrix<S, 6, 6>::Identity()) *
                                        sc.asDiagonal();
      Eigen::Matrix<S, 15, 6> PHt;
      for (int i = 0; i < 90; ++i) PHt(i) = static_cast<S>(n01(rng));
      const Eigen::LDLT<Eigen::Matrix<S, 6, 6>> ldlt(Sm);
      REQUIRE(filter::detail::ldlt_positive_definite<S, 6>(ldlt));
      const Eigen::Matrix<S, 15, 6> K1 = filter::detail::gain<S, 15, 6>(PHt, ldlt);
      const Eigen::Matrix<S, 15, 6> K2 = filter::detail::gain_small<S, 15, 6>(PHt, ldlt);
      // Backward error in long double: |K S - PHt| <= c eps |K| |S| for a stable solve.
      const Eigen::Matrix<long double, 15, 6> res =
          K2.template cast<long double>() * Sm.template cast<long double>() -
          PHt.template cast<long double>();
      const double ks = static_cast<double>(K1.cwiseAbs().maxCoeff()) *
                        static_cast<double>(Sm.cwiseAbs().maxCoeff());
      CHECK(static_cast<double>(res.cwiseAbs().maxCoeff()) <= 600.0 * eps * ks);
      // And against Eigen's own solve with the same factors (the cond(S) factor allowed).
      const double cond =
          static_cast<double>(ldlt.vectorD().maxCoeff() / ldlt.vectorD().minCoeff());
      CHECK(static_cast<double>((K1 - K2).cwiseAbs().maxCoeff()) <=
            100.0 * eps * cond * static_cast<double>(K1.cwiseAbs().maxCoeff()));
      const Eigen::Matrix<S, 15, 3> P3 = PHt.template leftCols<3>();
      const Eigen::Matrix<S, 3, 3> S3 = Sm.template topLeftCorner<3, 3>();
      const Eigen::LDLT<Eigen::Matrix<S, 3, 3>> l3(S3);
      const Eigen::Matrix<S, 15, 3> K3 = filter::detail::gain<S, 15, 3>(P3, l3);
      const Eigen::Matrix<S, 15, 3> K4 = filter::detail::gain_small<S, 15, 3>(P3, l3);
      const double cond3 = static_cast<double>(l3.vectorD().maxCoeff() / l3.vectorD().minCoeff());
      CHECK(static_cast<double>((K3 - K4).cwiseAbs().maxCoeff()) <=
            100.0 * eps * cond3 * static_cast<double>(K3.cwiseAbs().maxCoeff()));
    }
  }

  TEST_CASE("real IMU at rest: EuRoC V1_01_easy's first seconds (../shared/data)") {
    const std::string path = quadnav_test::shared_data("euroc/V1_01_easy_micro/mav0/imu0/data.csv");
    QUADNAV_REQUIRE_DATA(path);
    std::vector<imu::imu_sample<double>> imu;
    REQUIRE(imu::read_euroc_imu_csv(path.c_str(), imu).ok());
    REQUIRE(imu.size() > 1000);
    // The platform stands for the first ~5 s (the ground truth moves by 3 mm until IMU time
    // 5.0 s), with its rotors' vibration (|a| spread 0.2-0.3 m/s^2, gyro 0.01-0.04 rad/s):
    // static initialisation on [1, 2) s (thresholds for the vibration), then 2.5 s with ZUPT
    // at 10 Hz or without.
    const auto init = initialize_static<double>(
        span<const imu::imu_sample<double>>(imu.data() + 200, 200), 0.4, 0.06);
    REQUIRE(init.has_value());
    eskf_params<double> prm;
    prm.imu = imu::noise_densities<double>{}.scaled(12.0, 4.0);  // docs/fusion.md's EuRoC inflation
    nominal_state<double> x0;
    x0.q = init->q;
    x0.bg = init->gyro_bias;
    Eigen::Matrix<double, 15, 1> sd;
    sd << 1e-3, 1e-3, 1e-3, 0.01, 0.01, 0.01, 0.01, 0.01, 0.01, 0.1, 0.1, 0.1, 1e-3, 1e-3, 1e-3;
    const Eigen::Matrix<double, 15, 15> P0 = sd.array().square().matrix().asDiagonal();
    auto with = std::make_unique<filter_t<double>>(prm);
    auto without = std::make_unique<filter_t<double>>(prm);
    REQUIRE(with->initialize(imu[399], x0, P0).ok());
    REQUIRE(without->initialize(imu[399], x0, P0).ok());
    const double t0 = imu[399].t();
    for (std::size_t k = 400; k < imu.size() && imu[k].t() - t0 < 2.5; ++k) {
      REQUIRE(with->push_imu(imu[k]).ok());
      REQUIRE(without->push_imu(imu[k]).ok());
      if ((k - 399) % zupt_every == 0) {
        const status s = with->push_zero_velocity(imu[k].t_ns, 0.01);
        CHECK((s.ok() || s == errc::rejected_by_gate));
      }
    }
    const double d_with = with->state().p.norm(), d_without = without->state().p.norm();
    MESSAGE("EuRoC V1_01 at rest, 2.5 s: displacement with ZUPT "
            << d_with << " m, without " << d_without << " m; ZUPTs accepted "
            << with->stats().zero_velocity_accepted << ", rejected "
            << with->stats().zero_velocity_rejected);
    // The platform moved by 3 mm (ground truth); the bound is that plus 4 sigma of the derived
    // growth 0.01 m/s sqrt(0.1 s 2.5 s) = 5 mm per axis, 2 cm (the vibration is not a sway).
    CHECK(d_with < 0.003 + 4.0 * predicted_position_sigma(0.01, 0.1, 2.5, 0.0));
    CHECK(d_without > 4.0 * d_with);
    CHECK(with->stats().zero_velocity_accepted >= 20);
  }
}
