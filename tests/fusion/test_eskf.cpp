// Tests of the 15-state error-state EKF on synthetic data with an exact truth: Monte-Carlo
// NEES/NIS consistency, the gate's rejection rate, late == in order, dropouts, re-anchoring,
// bad inputs, no allocation, float vs double, structured == dense.
#if defined(__GNUC__) && !defined(__clang__)
#pragma GCC diagnostic ignored \
    "-Wmaybe-uninitialized"  // GCC 12 false positive in AVX-512 intrinsics
#endif
#include <doctest/doctest.h>

#include <algorithm>
#include <cmath>
#include <cstring>
#include <limits>
#include <memory>
#include <random>
#include <vector>

#include "quadnav/filter/chi_square.hpp"
#include "quadnav/fusion/eskf.hpp"
#include "synthetic.hpp"
#include "test_support.hpp"

using namespace quadnav;
using namespace quadnav::fusion;

namespace {

template <class S, class Policy = structured_covariance>
using filter_t = eskf<S, 256, Policy>;

template <class S, class Policy = structured_covariance>
std::unique_ptr<filter_t<S, Policy>> start(const qn_synth::dataset& d, const qn_synth::options& o,
                                           std::uint64_t seed, bool perturb = true,
                                           bool gate = true) {
  auto prm = qn_synth::params_for<S>(o, d.imu_T_cam);
  if (!gate) prm.gate_probability = S(1);  // no gate: decisions cannot differ between variants
  auto f = std::make_unique<filter_t<S, Policy>>(prm);
  nominal_state<S> x0;
  if (perturb) {
    x0 = qn_synth::perturbed_start<S>(d.truth[0], seed);
  } else {
    x0.p = d.truth[0].p.cast<S>();
    x0.v = d.truth[0].v.cast<S>();
    x0.q = d.truth[0].q.cast<S>();
    x0.ba = d.truth[0].ba.cast<S>();
    x0.bg = d.truth[0].bg.cast<S>();
  }
  REQUIRE(f->initialize(qn_synth::cast_sample<S>(d.imu[0]), x0, qn_synth::initial_cov().cast<S>())
              .ok());
  REQUIRE(f->set_anchor(rigid<S>{}).ok());  // the synthetic map frame is the world frame
  return f;
}

template <class F>
bool same_state(const F& a, const F& b) {
  const auto& x = a.current();
  const auto& y = b.current();
  return x.t_ns == y.t_ns && x.x.p == y.x.p && x.x.v == y.x.v && x.x.q.coeffs() == y.x.q.coeffs() &&
         x.x.ba == y.x.ba && x.x.bg == y.x.bg && x.P == y.P &&
         x.stats.poses_accepted == y.stats.poses_accepted && a.history_size() == b.history_size();
}

}  // namespace

template class quadnav::fusion::eskf<double, 16>;
template class quadnav::fusion::eskf<float, 16>;
template class quadnav::fusion::eskf<double, 16, quadnav::fusion::dense_covariance>;

TEST_SUITE("fusion/eskf") {
  TEST_CASE("Monte-Carlo NEES and NIS lie inside their chi-square bounds (30 runs x 60 s)") {
    qn_synth::options o;
    o.noise = o.noise.scaled(5.0, 2.0);  // a noisier IMU than the datasheet, like the real one
    const int runs = 30;
    std::vector<double> nees_sum;  // per check time, summed over runs
    double nis_sum = 0, nees_all = 0;
    long nis_n = 0, nees_n = 0, rejected = 0;
    for (int r = 0; r < runs; ++r) {
      const auto seed = static_cast<std::uint64_t>(1000 + r);
      const auto d = qn_synth::make(o, seed);
      auto f = start<double>(d, o, seed);
      std::size_t next_pose = 0;
      std::size_t check = 0;
      for (std::size_t k = 1; k < d.imu.size(); ++k) {
        REQUIRE(f->push_imu(d.imu[k]).ok());
        while (next_pose < d.poses.size() && d.poses[next_pose].imu_index == k) {
          const auto& m = d.poses[next_pose++];
          const status s = f->push_pose(m.t_ns, m.q, m.p);
          CHECK((s.ok() || s == errc::rejected_by_gate));
          if (s == errc::rejected_by_gate) ++rejected;
          nis_sum += f->last_nis();
          ++nis_n;
        }
        if (k % 400 == 0 && k >= 1000) {  // every 2 s after 5 s
          const auto e = qn_synth::error_state(d.truth[k], f->state());
          const double nees = e.dot(f->covariance().ldlt().solve(e));
          if (nees_sum.size() <= check) nees_sum.push_back(0);
          nees_sum[check++] += nees;
          nees_all += nees;
          ++nees_n;
        }
      }
    }
    // NEES: the average over runs at each check time, against the two-sided 99 % interval of
    // an average of `runs` chi-square(15) draws; at most 10 % of the check times outside.
    const auto b = filter::average_chi_square_bounds(0.99, 15, runs);
    int outside = 0;
    for (double s : nees_sum) {
      const double avg = s / runs;
      if (avg < b.lo || avg > b.hi) ++outside;
    }
    MESSAGE("NEES per time: bounds [" << b.lo << ", " << b.hi << "], " << outside << " of "
                                      << nees_sum.size() << " outside; overall mean "
                                      << nees_all / static_cast<double>(nees_n));
    CHECK(outside <= static_cast<int>(nees_sum.size()) / 10);
    // Overall average NEES: time points are correlated, so use the bounds of `runs` draws.
    const double nees_mean = nees_all / static_cast<double>(nees_n);
    CHECK(nees_mean > b.lo);
    CHECK(nees_mean < b.hi);
    // NIS: innovations of a consistent filter are white, so all updates count.
    const auto bn = filter::average_chi_square_bounds(0.999, 6, static_cast<double>(nis_n));
    const double nis_mean = nis_sum / static_cast<double>(nis_n);
    MESSAGE("NIS mean " << nis_mean << " in [" << bn.lo << ", " << bn.hi << "] over " << nis_n);
    CHECK(nis_mean > bn.lo);
    CHECK(nis_mean < bn.hi);
    // The 0.999 gate rejects about 0.1 % (binomial 4.5-sigma band).
    const double rate = static_cast<double>(rejected) / static_cast<double>(nis_n);
    CHECK(rate < 0.001 + 4.5 * std::sqrt(0.001 * 0.999 / static_cast<double>(nis_n)));
  }

  TEST_CASE("the gate rejects at the rate its threshold promises (95 % gate)") {
    qn_synth::options o;
    o.duration = 30;
    long rejected = 0, total = 0;
    for (int r = 0; r < 10; ++r) {
      const auto d = qn_synth::make(o, 77 + static_cast<std::uint64_t>(r));
      auto p = qn_synth::params_for<double>(o, d.imu_T_cam);
      p.gate_probability = 0.95;
      filter_t<double> f(p);
      nominal_state<double> x0 = qn_synth::perturbed_start<double>(d.truth[0], 5);
      REQUIRE(f.initialize(d.imu[0], x0, qn_synth::initial_cov()).ok());
      REQUIRE(f.set_anchor(rigid<double>{}).ok());
      std::size_t next = 0;
      for (std::size_t k = 1; k < d.imu.size(); ++k) {
        REQUIRE(f.push_imu(d.imu[k]).ok());
        while (next < d.poses.size() && d.poses[next].imu_index == k) {
          const auto& m = d.poses[next++];
          const status s = f.push_pose(m.t_ns, m.q, m.p);
          if (k > 1000) {
            ++total;
            if (s == errc::rejected_by_gate) ++rejected;
          }
        }
      }
      CHECK(f.stats().reanchors == 0);
    }
    const double rate = static_cast<double>(rejected) / static_cast<double>(total);
    const double sigma = std::sqrt(0.05 * 0.95 / static_cast<double>(total));
    MESSAGE("rejected " << rate * 100 << " % of " << total << " (expected 5 % +- "
                        << 4 * sigma * 100 << ")");
    CHECK(std::abs(rate - 0.05) < 4 * sigma);
  }

  TEST_CASE("a late pose equals the same pose in order, out-of-order arrivals included") {
    qn_synth::options o;
    o.duration = 20;
    o.pose_offset_s = 0.0023;  // between IMU samples: partial propagation
    const auto d = qn_synth::make(o, 4242);
    auto in_order = start<double>(d, o, 1);
    auto late = start<double>(d, o, 1);
    // in_order: each pose right after the first IMU sample at or after its time;
    // late: each pose 80 ms (16 samples) after that, and every 5th pair swapped.
    std::vector<std::pair<std::size_t, std::size_t>> arrivals;  // (imu index of arrival, pose)
    for (std::size_t i = 0; i < d.poses.size(); ++i)
      arrivals.push_back({d.poses[i].imu_index + 1 + 16, i});
    for (std::size_t i = 0; i + 1 < arrivals.size(); i += 5)
      std::swap(arrivals[i].second, arrivals[i + 1].second);
    std::size_t next_in = 0, next_late = 0;
    for (std::size_t k = 1; k < d.imu.size(); ++k) {
      REQUIRE(in_order->push_imu(d.imu[k]).ok());
      REQUIRE(late->push_imu(d.imu[k]).ok());
      while (next_in < d.poses.size() && d.poses[next_in].imu_index + 1 == k) {
        const auto& m = d.poses[next_in++];
        const status st = in_order->push_pose(m.t_ns, m.q, m.p);
        REQUIRE((st.ok() || st == errc::rejected_by_gate));
      }
      while (next_late < arrivals.size() && arrivals[next_late].first == k) {
        const auto& m = d.poses[arrivals[next_late++].second];
        const status st = late->push_pose(m.t_ns, m.q, m.p);
        REQUIRE((st.ok() || st == errc::rejected_by_gate));
      }
    }
    while (next_in < d.poses.size()) {
      const auto& m = d.poses[next_in++];
      const status st = in_order->push_pose(m.t_ns, m.q, m.p);
      REQUIRE((st.ok() || st == errc::rejected_by_gate));
    }
    while (next_late < arrivals.size()) {  // the last ones arrive after the last IMU sample
      const auto& m = d.poses[arrivals[next_late++].second];
      const status st = late->push_pose(m.t_ns, m.q, m.p);
      REQUIRE((st.ok() || st == errc::rejected_by_gate));
    }
    CHECK(in_order->stats().poses_accepted + in_order->stats().poses_rejected == d.poses.size());
    CHECK(in_order->stats().poses_rejected <= 3);
    CHECK(same_state(*in_order, *late));
    // A pose older than the history is refused with too_old and changes nothing.
    auto before = late->current();
    CHECK(late->push_pose(d.imu[d.imu.size() - 300].t_ns, d.poses[0].q, d.poses[0].p) ==
          errc::too_old);
    CHECK(late->current().P == before.P);
  }

  TEST_CASE("structured propagation and update equal the dense ones") {
    // One step on random states and covariances.
    std::mt19937 rng(5);
    std::normal_distribution<double> n01(0, 1);
    filter_t<double> sf;
    filter_t<double, dense_covariance> df;
    for (int trial = 0; trial < 20; ++trial) {
      filter_t<double>::filter_state s;
      s.x.q = so3_exp<double>(Eigen::Vector3d(n01(rng), n01(rng), n01(rng)));
      s.x.ba = 0.1 * Eigen::Vector3d(n01(rng), n01(rng), n01(rng));
      s.x.bg = 0.01 * Eigen::Vector3d(n01(rng), n01(rng), n01(rng));
      s.held_accel = Eigen::Vector3d(n01(rng), n01(rng), 9.81 + n01(rng));
      s.held_gyro = Eigen::Vector3d(n01(rng), n01(rng), n01(rng));
      Eigen::Matrix<double, 15, 15> A;
      for (int i = 0; i < 225; ++i) A(i) = n01(rng);
      const Eigen::Matrix<double, 15, 15> P0 =
          A * A.transpose() + Eigen::Matrix<double, 15, 15>::Identity();
      Eigen::Matrix<double, 15, 15> P1 = P0, P2 = P0;
      const double dt = 0.001 + 0.01 * std::abs(n01(rng));
      sf.propagate_covariance(s, dt, P1);
      df.propagate_covariance(s, dt, P2);
      // The plain F P F^T + Q from the exposed F, in long double, as a third reference.
      Eigen::Matrix<double, 15, 15> F, Q;
      sf.transition(s, dt, F, Q);
      const Eigen::Matrix<long double, 15, 15> Fl = F.cast<long double>();
      const Eigen::Matrix<long double, 15, 15> Pl =
          Fl * P0.cast<long double>() * Fl.transpose() + Q.cast<long double>();
      const double scale = P0.cwiseAbs().maxCoeff();
      CHECK((P1 - P2).cwiseAbs().maxCoeff() < 1e-12 * scale);
      CHECK((P1.cast<long double>() - Pl).cwiseAbs().maxCoeff() <
            1e-12L * static_cast<long double>(scale));
    }
    // A whole run with updates and late poses: both policies give the same trajectory.
    qn_synth::options o;
    o.duration = 10;
    const auto d = qn_synth::make(o, 99);
    auto a = start<double>(d, o, 3, true, false);
    auto b = start<double, dense_covariance>(d, o, 3, true, false);
    std::size_t next = 0;
    for (std::size_t k = 1; k < d.imu.size(); ++k) {
      REQUIRE(a->push_imu(d.imu[k]).ok());
      REQUIRE(b->push_imu(d.imu[k]).ok());
      while (next < d.poses.size() && d.poses[next].imu_index + 8 == k) {
        const auto& m = d.poses[next++];
        REQUIRE(a->push_pose(m.t_ns, m.q, m.p).ok());
        REQUIRE(b->push_pose(m.t_ns, m.q, m.p).ok());
      }
    }
    CHECK((a->state().p - b->state().p).norm() < 1e-9);
    CHECK((a->covariance() - b->covariance()).cwiseAbs().maxCoeff() <
          1e-9 * a->covariance().cwiseAbs().maxCoeff());
  }

  TEST_CASE(
      "dropouts: coasting grows the covariance honestly and vision resumes without a re-anchor") {
    qn_synth::options o;
    o.duration = 30;
    o.noise = o.noise.scaled(5.0, 2.0);
    const int runs = 30;
    double nees_end = 0, nees_pos_end = 0;
    for (int r = 0; r < runs; ++r) {
      const auto d = qn_synth::make(o, 300 + static_cast<std::uint64_t>(r));
      auto f = start<double>(d, o, 300 + static_cast<std::uint64_t>(r));
      std::size_t next = 0;
      double prev_trace = 0;
      const std::int64_t dark_begin = d.imu[0].t_ns + 20000000000LL,
                         dark_end = dark_begin + 2000000000LL;
      for (std::size_t k = 1; k < d.imu.size(); ++k) {
        REQUIRE(f->push_imu(d.imu[k]).ok());
        const double tr = f->covariance().topLeftCorner<3, 3>().trace();
        if (d.imu[k].t_ns > dark_begin && d.imu[k].t_ns < dark_end) {
          CHECK(tr >= prev_trace);  // grows monotonically while coasting
        }
        if (d.imu[k].t_ns >= dark_end && d.imu[k - 1].t_ns < dark_end) {
          const auto e = qn_synth::error_state(d.truth[k], f->state());
          nees_end += e.dot(f->covariance().ldlt().solve(e));
          const Eigen::Vector3d ep = e.head<3>();
          nees_pos_end += ep.dot(f->covariance().topLeftCorner<3, 3>().ldlt().solve(ep));
          CHECK(std::sqrt(tr) > 0.01);  // it did grow: > 1 cm after 2 s
        }
        prev_trace = tr;
        while (next < d.poses.size() && d.poses[next].imu_index == k) {
          const auto& m = d.poses[next++];
          if (m.t_ns >= dark_begin && m.t_ns < dark_end) continue;
          const status s = f->push_pose(m.t_ns, m.q, m.p);
          CHECK((s.ok() || s == errc::rejected_by_gate));
        }
      }
      CHECK(f->stats().reanchors == 0);
    }
    const auto b15 = filter::average_chi_square_bounds(0.99, 15, runs);
    const auto b3 = filter::average_chi_square_bounds(0.99, 3, runs);
    MESSAGE("NEES at the end of the dropout " << nees_end / runs << " in [" << b15.lo << ", "
                                              << b15.hi << "]; position part "
                                              << nees_pos_end / runs);
    CHECK(nees_end / runs > b15.lo);
    CHECK(nees_end / runs < b15.hi);
    CHECK(nees_pos_end / runs > b3.lo);
    CHECK(nees_pos_end / runs < b3.hi);
  }

  TEST_CASE(
      "a consistent disagreement of a few cm (a relocalisation step, a coasted error) recovers, "
      "not re-anchors") {
    // From 15 s on the VO's poses are off by 8 cm and 25 mrad of yaw in the SAME map (a
    // relocalisation step of its drift, 2-4 sigma of sim::visual_pose_model's jumps). The
    // filter must follow them (recover: widen P and take the poses), not keep its old frame.
    qn_synth::options o;
    o.duration = 30;
    const auto d = qn_synth::make(o, 21);
    auto f = start<double>(d, o, 21, false);
    // The step rotates about the robot's position at 15 s (as a relocalisation in a room does,
    // the VO's origin being near), then shifts.
    const Eigen::Vector3d c = d.truth[static_cast<std::size_t>(15.0 * o.imu_rate)].p;
    rigid<double> step;
    step.q = Eigen::Quaterniond(Eigen::AngleAxisd(0.025, Eigen::Vector3d::UnitZ()));
    step.p = Eigen::Vector3d(0.06, -0.05, 0.02) + c - step.q * c;
    std::size_t next = 0;
    double end_err = 0;
    for (std::size_t k = 1; k < d.imu.size(); ++k) {
      REQUIRE(f->push_imu(d.imu[k]).ok());
      while (next < d.poses.size() && d.poses[next].imu_index == k) {
        const auto& m = d.poses[next++];
        const double t = static_cast<double>(m.t_ns - d.imu[0].t_ns) * 1e-9;
        rigid<double> z;
        z.q = m.q;
        z.p = m.p;
        if (t >= 15) z = step * z;  // world_T_cam as the stepped VO reports it
        const status s = f->push_pose(m.t_ns, z);
        CHECK((s.ok() || s == errc::rejected_by_gate));
      }
    }
    // Where the stepped VO says the IMU is at the end, against the filter.
    rigid<double> wi;
    wi.q = d.truth.back().q;
    wi.p = d.truth.back().p;
    const rigid<double> wi_stepped = step * wi;
    end_err = (f->state().p - wi_stepped.p).norm();
    MESSAGE("recoveries " << f->stats().recoveries << ", rejected " << f->stats().poses_rejected
                          << ", distance to the stepped VO at the end " << end_err << " m");
    CHECK(f->stats().reanchors == 0);
    CHECK(f->stats().recoveries >= 1);
    CHECK(f->stats().poses_rejected <= 8);
    CHECK(end_err < 0.01);  // follows the VO (the step is 8 cm)
  }

  TEST_CASE(
      "so3_exp: the small-angle series equals the long-double reference to rounding, on both sides "
      "of its bound") {
    // Rotation vectors of norm 0 .. 4x the series bound on random axes; the reference is the
    // closed form in long double. Double within 4 ulp, float within 4 ulp of 1.
    std::mt19937 rng(7);
    std::normal_distribution<double> n01;
    double worst_d = 0, worst_f = 0;
    const double bound = so3_exp_series_max<double>;
    for (int i = 0; i < 20000; ++i) {
      Eigen::Vector3d axis(n01(rng), n01(rng), n01(rng));
      axis.normalize();
      const double theta =
          (i < 100) ? bound * (1.0 + (i - 50) * 1e-9) : 4.0 * bound * (i % 1000) / 1000.0;
      const Eigen::Vector3d w = theta * axis;
      const long double t = std::sqrt(static_cast<long double>(w.squaredNorm()));
      const long double c = std::cos(t / 2), k = t > 0 ? std::sin(t / 2) / t : 0.5L;
      const long double ref[4] = {k * w.x(), k * w.y(), k * w.z(), c};
      const Eigen::Quaterniond qd = so3_exp<double>(w);
      const Eigen::Quaternionf qf = so3_exp<float>(w.cast<float>());
      for (int j = 0; j < 4; ++j) {
        worst_d = std::max(
            worst_d,
            static_cast<double>(std::abs(static_cast<long double>(qd.coeffs()[j]) - ref[j])));
        worst_f = std::max(
            worst_f,
            static_cast<double>(std::abs(static_cast<long double>(qf.coeffs()[j]) - ref[j])));
      }
    }
    MESSAGE("so3_exp worst coefficient error: double " << worst_d << ", float " << worst_f);
    CHECK(worst_d <= 4.0 * std::numeric_limits<double>::epsilon());
    CHECK(worst_f <= 4.0 * static_cast<double>(std::numeric_limits<float>::epsilon()));
  }

  TEST_CASE("propagation: the midpoint attitude integrates a rotating body's specific force") {
    // Constant body rate and body-frame specific force: closed form (long double) against the
    // filter's nominal propagation at 200 Hz over 1 s; the start-attitude zero-order hold (the
    // previous scheme), integrated here naively, is an order of magnitude worse.
    using ld = long double;
    const Eigen::Vector3d w(0.4, -0.3, 2.5);   // rad/s: a fast turn
    const Eigen::Vector3d fb(1.5, 0.8, 9.81);  // m/s^2
    eskf_params<double> prm;
    prm.gate_probability = 1;
    auto f = std::make_unique<eskf<double, 16>>(prm);
    imu::imu_sample<double> s;
    s.t_ns = 0;
    s.gyro = w;
    s.accel = fb;
    REQUIRE(
        f->initialize(s, nominal_state<double>{}, Eigen::Matrix<double, 15, 15>::Identity() * 1e-4)
            .ok());
    const int n = 200;
    const double dt = 0.005;
    Eigen::Vector3d p0 = Eigen::Vector3d::Zero(), v0 = Eigen::Vector3d::Zero();
    Eigen::Quaterniond q0 = Eigen::Quaterniond::Identity();
    const Eigen::Vector3d g(0, 0, -9.81);
    for (int k = 1; k <= n; ++k) {
      s.t_ns = static_cast<std::int64_t>(k) * 5000000;
      REQUIRE(f->push_imu(s).ok());
      const Eigen::Vector3d a0 = q0 * fb + g;  // zero-order hold with the start attitude
      p0 += v0 * dt + 0.5 * dt * dt * a0;
      v0 += a0 * dt;
      q0 = (q0 * so3_exp<double>(w * dt)).normalized();
    }
    // Closed form: R(t) = Exp(w t); v = (int_0^T Exp(w t) dt) fb + g T; p = (int_0^T (T - t) Exp(w t) dt) fb + g T^2 / 2.
    const ld T = 1.0L, th = static_cast<ld>(w.norm());
    const Eigen::Matrix<ld, 3, 3> K = hat<ld>(w.cast<ld>() / th);
    const Eigen::Matrix<ld, 3, 3> I = Eigen::Matrix<ld, 3, 3>::Identity();
    const ld x = th * T;
    const Eigen::Matrix<ld, 3, 3> G1 =
        T * I + (1 - std::cos(x)) / th * K + (T - std::sin(x) / th) * K * K;
    const Eigen::Matrix<ld, 3, 3> G2 = T * T / 2 * I + (T / th - std::sin(x) / (th * th)) * K +
                                       (T * T / 2 - (1 - std::cos(x)) / (th * th)) * K * K;
    const Eigen::Matrix<ld, 3, 1> gl = g.cast<ld>(), fl = fb.cast<ld>();
    const Eigen::Matrix<ld, 3, 1> v_true = G1 * fl + gl * T, p_true = G2 * fl + gl * (T * T / 2);
    const double ev = static_cast<double>((f->state().v.cast<ld>() - v_true).norm());
    const double ep = static_cast<double>((f->state().p.cast<ld>() - p_true).norm());
    const double ev0 = static_cast<double>((v0.cast<ld>() - v_true).norm());
    const double ep0 = static_cast<double>((p0.cast<ld>() - p_true).norm());
    MESSAGE("after 1 s at 2.5 rad/s: midpoint "
            << ev << " m/s, " << ep << " m; start-attitude hold " << ev0 << " m/s, " << ep0
            << " m");
    CHECK(ev < 0.05 * ev0);
    CHECK(ep < 0.1 * ep0);
    CHECK(ev < 1e-3);
    CHECK(ep < 1e-3);
  }

  TEST_CASE("a relocalisation jump re-anchors instead of dragging the state; reset_map too") {
    qn_synth::options o;
    o.duration = 30;
    const auto d = qn_synth::make(o, 12);
    auto f = start<double>(d, o, 12, false);
    // From 15 s on, the VO reports in a map frame shifted by 0.4 m and rotated 10 deg in yaw;
    // at 18 s a single gross outlier; at 24 s the VO resets its map (announced).
    rigid<double> jump;
    jump.q = Eigen::Quaterniond(Eigen::AngleAxisd(0.17, Eigen::Vector3d::UnitZ()));
    jump.p = Eigen::Vector3d(0.4, -0.2, 0.05);
    rigid<double> reset;
    reset.q = Eigen::Quaterniond(Eigen::AngleAxisd(-1.0, Eigen::Vector3d::UnitZ()));
    reset.p = Eigen::Vector3d(-3, 2, 0);
    std::size_t next = 0;
    double worst = 0;
    int outcomes_reanchored = 0;
    bool announced = false;
    for (std::size_t k = 1; k < d.imu.size(); ++k) {
      REQUIRE(f->push_imu(d.imu[k]).ok());
      while (next < d.poses.size() && d.poses[next].imu_index == k) {
        const auto& m = d.poses[next++];
        const double t = static_cast<double>(m.t_ns - d.imu[0].t_ns) * 1e-9;
        rigid<double> z;
        z.q = m.q;
        z.p = m.p;
        if (t >= 15) z = jump.inverse() * z;  // map_T_cam in the moved map frame
        if (t >= 24) {
          if (!announced) {
            f->reset_map();
            announced = true;
          }
          z = reset.inverse() * z;
        }
        if (std::abs(t - 18.0) < 0.026) z.p += Eigen::Vector3d(0.3, 0.3, 0);
        pose_outcome out{};
        const status s = f->push_pose(m.t_ns, z, &out);
        CHECK((s.ok() || s == errc::rejected_by_gate));
        if (out == pose_outcome::reanchored) ++outcomes_reanchored;
      }
      worst = std::max(worst, (f->state().p - d.truth[k].p).norm());
    }
    CHECK(f->stats().reanchors == 2);
    CHECK(outcomes_reanchored == 2);
    // 3 at the jump, the outlier, and a few while the new anchor (taken from one noisy pose, far
    // from the map origin after the reset) settles; measured 7.
    CHECK(f->stats().poses_rejected <= 10);
    MESSAGE("worst position error through the jump and the reset: " << worst << " m");
    // Never dragged along the 0.45 m jump; measured 0.103 m (see docs/fusion.md, known issue:
    // an anchor from a single pose carries its rotation noise times the lever arm).
    CHECK(worst < 0.15);
  }

  TEST_CASE_TEMPLATE("bad input is rejected with a status and the filter stays as it was", S, float,
                     double) {
    qn_synth::options o;
    o.duration = 2;
    const auto d = qn_synth::make(o, 8);
    auto f = start<S>(d, o, 8);
    for (std::size_t k = 1; k < 200; ++k)
      REQUIRE(f->push_imu(qn_synth::cast_sample<S>(d.imu[k])).ok());
    auto ref = std::make_unique<filter_t<S>>(*f);
    auto s = qn_synth::cast_sample<S>(d.imu[200]);
    const S nan = std::numeric_limits<S>::quiet_NaN();
    auto bad = s;
    bad.accel.x() = nan;
    CHECK(f->push_imu(bad) == errc::not_finite);
    bad = s;
    bad.gyro.z() = std::numeric_limits<S>::infinity();
    CHECK(f->push_imu(bad) == errc::not_finite);
    bad = qn_synth::cast_sample<S>(d.imu[199]);
    CHECK(f->push_imu(bad) == errc::out_of_order);  // duplicate
    bad = qn_synth::cast_sample<S>(d.imu[150]);
    CHECK(f->push_imu(bad) == errc::out_of_order);  // older
    bad = s;
    bad.t_ns += 200000000;  // 200 ms gap
    CHECK(f->push_imu(bad) == errc::time_gap);
    const auto q = d.poses[5].q.template cast<S>();
    const auto p = d.poses[5].p.template cast<S>();
    CHECK(f->push_pose(d.poses[5].t_ns, q, Eigen::Matrix<S, 3, 1>(nan, S(0), S(0))) ==
          errc::not_finite);
    Eigen::Quaternion<S> q2 = q;
    q2.coeffs() *= S(2);
    CHECK(f->push_pose(d.poses[5].t_ns, q2, p) == errc::invalid_argument);
    CHECK(f->push_pose(d.imu[199].t_ns + 500000000, q, p) == errc::time_gap);
    CHECK(f->push_pose(d.imu[0].t_ns - 1, q, p) == errc::too_old);
    CHECK(same_state(*f, *ref));
    // The not-yet-initialised filter refuses everything.
    filter_t<S> fresh;
    CHECK(fresh.push_imu(s) == errc::not_initialized);
    CHECK(fresh.push_pose(s.t_ns, q, p) == errc::not_initialized);
    // A gap can be bridged explicitly; the covariance grows by the whole gap's noise.
    bad = s;
    bad.t_ns += 200000000;
    const S before = f->covariance().template block<3, 3>(3, 3).trace();
    CHECK(f->bridge_gap(bad).ok());
    CHECK(f->covariance().template block<3, 3>(3, 3).trace() > before);
    // Invalid parameters are refused.
    auto prm = f->params();
    prm.pose_position_sigma = S(-1);
    CHECK(f->set_params(prm) == errc::invalid_argument);
  }

  TEST_CASE("no heap allocation per IMU sample, per update and per late update") {
    qn_synth::options o;
    o.duration = 5;
    const auto d = qn_synth::make(o, 21);
    auto f = start<double>(d, o, 21);
    std::size_t next = 0;
    quadnav_test::alloc_counter allocs;
    for (std::size_t k = 1; k < d.imu.size(); ++k) {
      CHECK(f->push_imu(d.imu[k]).ok());
      while (next < d.poses.size() && d.poses[next].imu_index + 12 == k) {  // 60 ms late
        const auto& m = d.poses[next++];
        CHECK(f->push_pose(m.t_ns, m.q, m.p).ok());
      }
    }
    CHECK(allocs.count() == 0);
  }

  TEST_CASE("float agrees with double: position within 2 mm, attitude within 0.5 mrad over 30 s") {
    qn_synth::options o;
    o.duration = 30;
    const auto d = qn_synth::make(o, 31);
    auto fd = start<double>(d, o, 31, true, false);
    auto ff = start<float>(d, o, 31, true, false);
    std::size_t next = 0;
    double worst_p = 0, worst_r = 0;
    for (std::size_t k = 1; k < d.imu.size(); ++k) {
      REQUIRE(fd->push_imu(d.imu[k]).ok());
      REQUIRE(ff->push_imu(qn_synth::cast_sample<float>(d.imu[k])).ok());
      while (next < d.poses.size() && d.poses[next].imu_index + 4 == k) {
        const auto& m = d.poses[next++];
        REQUIRE(fd->push_pose(m.t_ns, m.q, m.p).ok());
        REQUIRE(ff->push_pose(m.t_ns, m.q.cast<float>(), m.p.cast<float>()).ok());
      }
      worst_p = std::max(worst_p, (fd->state().p - ff->state().p.cast<double>()).norm());
      worst_r = std::max(
          worst_r,
          so3_log<double>(fd->state().q.conjugate() * ff->state().q.cast<double>()).norm());
    }
    MESSAGE("float vs double: worst position " << worst_p << " m, attitude " << worst_r << " rad");
    CHECK(worst_p < 2e-3);
    CHECK(worst_r < 5e-4);
  }

  TEST_CASE("static initialisation: gravity direction and gyro bias; motion is refused") {
    std::vector<imu::imu_sample<double>> still;
    const Eigen::Quaterniond q_true(Eigen::AngleAxisd(0.2, Eigen::Vector3d::UnitX()) *
                                    Eigen::AngleAxisd(-0.1, Eigen::Vector3d::UnitY()));
    imu::noise_generator<double> gen(imu::noise_densities<double>{}, 3);
    const Eigen::Vector3d bg(0.01, -0.02, 0.005);
    gen.set_biases(Eigen::Vector3d::Zero(), bg);
    for (int k = 0; k < 400; ++k) {
      imu::imu_sample<double> s;
      s.t_ns = 1000000000LL + 5000000LL * k;
      gen.corrupt(0.005, q_true.conjugate() * Eigen::Vector3d(0, 0, 9.81), Eigen::Vector3d::Zero(),
                  s.accel, s.gyro);
      still.push_back(s);
    }
    const auto init =
        initialize_static<double>(span<const imu::imu_sample<double>>(still.data(), still.size()));
    REQUIRE(init.has_value());
    // Same tilt: the world z axis seen in the body frame agrees.
    const Eigen::Vector3d up_true = q_true.conjugate() * Eigen::Vector3d::UnitZ();
    const Eigen::Vector3d up_est = init->q.conjugate() * Eigen::Vector3d::UnitZ();
    CHECK(std::acos(std::min(1.0, up_true.dot(up_est))) < 2e-3);
    CHECK((init->gyro_bias - bg).norm() < 1e-3);
    const Eigen::Vector3d x_w = init->q * Eigen::Vector3d::UnitX();
    CHECK(std::abs(x_w.y()) < 1e-9);  // yaw removed
    auto moving = still;
    for (std::size_t k = 0; k < moving.size(); ++k)
      moving[k].gyro.x() += 0.5 * std::sin(0.1 * static_cast<double>(k));
    CHECK(
        initialize_static<double>(span<const imu::imu_sample<double>>(moving.data(), moving.size()))
            .error() == errc::not_converged);
    CHECK(initialize_static<double>(span<const imu::imu_sample<double>>(still.data(), 5)).error() ==
          errc::empty_input);
  }

  TEST_CASE("adaptive measurement noise converges towards the true pose noise") {
    qn_synth::options o;
    o.duration = 40;
    o.sigma_p = 0.004;
    o.sigma_r = 0.003;
    const auto d = qn_synth::make(o, 55);
    auto p = qn_synth::params_for<double>(o, d.imu_T_cam);
    p.adaptive_noise = true;
    p.pose_position_sigma = 0.02;  // 5x too large to begin with
    p.pose_rotation_sigma = 0.015;
    p.adaptive_forgetting = 0.02;
    filter_t<double> f(p);
    REQUIRE(f.initialize(d.imu[0], qn_synth::perturbed_start<double>(d.truth[0], 2),
                         qn_synth::initial_cov())
                .ok());
    REQUIRE(f.set_anchor(rigid<double>{}).ok());
    std::size_t next = 0;
    for (std::size_t k = 1; k < d.imu.size(); ++k) {
      REQUIRE(f.push_imu(d.imu[k]).ok());
      while (next < d.poses.size() && d.poses[next].imu_index == k) {
        const auto& m = d.poses[next++];
        const status s = f.push_pose(m.t_ns, m.q, m.p);
        CHECK((s.ok() || s == errc::rejected_by_gate));
      }
    }
    const double sp = std::sqrt(f.current().adaptive_var_p),
                 sr = std::sqrt(f.current().adaptive_var_r);
    MESSAGE("adaptive sigma: position " << sp << " (true 0.004), rotation " << sr
                                        << " (true 0.003)");
    CHECK(sp == doctest::Approx(0.004).epsilon(0.35));
    CHECK(sr == doctest::Approx(0.003).epsilon(0.35));
  }

  TEST_CASE(
      "last_nis: the NIS kept in the state, the same after a late pose's replay as in order") {
    qn_synth::options o;
    o.duration = 4;
    const auto d = qn_synth::make(o, 17);
    auto in_order = start<double>(d, o, 17);
    auto late = start<double>(d, o, 17);
    std::size_t next_a = 0, next_b = 0;
    std::vector<double> nis_in_order;  // per pose, in order
    for (std::size_t k = 1; k < d.imu.size(); ++k) {
      REQUIRE(in_order->push_imu(d.imu[k]).ok());
      REQUIRE(late->push_imu(d.imu[k]).ok());
      while (next_a < d.poses.size() && d.poses[next_a].imu_index == k) {
        const auto& m = d.poses[next_a++];
        const status s = in_order->push_pose(m.t_ns, m.q, m.p);
        CHECK((s.ok() || s == errc::rejected_by_gate));
        nis_in_order.push_back(in_order->last_nis());
      }
      // Every pose 60 ms late, the pairs swapped (the second of a pair arrives first): each pose
      // is replayed under the events after it.
      while (next_b + 1 < d.poses.size() && d.poses[next_b + 1].imu_index + 12 == k) {
        for (std::size_t j : {next_b + 1, next_b}) {
          const auto& m = d.poses[j];
          const status s = late->push_pose(m.t_ns, m.q, m.p);
          CHECK((s.ok() || s == errc::rejected_by_gate));
        }
        // The newest update in the history is pose next_b + 1, replayed after the older one.
        CHECK(late->last_nis() == nis_in_order[next_b + 1]);
        next_b += 2;
      }
    }
    while (next_b < d.poses.size()) {
      const auto& m = d.poses[next_b++];
      const status s = late->push_pose(m.t_ns, m.q, m.p);
      CHECK((s.ok() || s == errc::rejected_by_gate));
    }
    CHECK(same_state(*late, *in_order));
    CHECK(late->last_nis() > 0.0);
    CHECK(late->last_nis() == in_order->last_nis());
    // The state after each event keeps its own: state_at gives the NIS of the newest pose by then.
    filter_t<double>::filter_state at;
    const std::size_t i = nis_in_order.size() - 5;
    REQUIRE(late->state_at(d.poses[i].t_ns, at).ok());
    CHECK(at.last_nis == nis_in_order[i]);
  }

  TEST_CASE(
      "the first anchor's vote is bounded in time: poses that never agree anchor after "
      "anchor_vote_timeout") {
    // A start in motion with a wrong velocity (1.5 m/s off, no anchor set): the voting poses are
    // not applied, the estimate dead-reckons away from them at 7.5 cm per pose, and two poses
    // never agree within the 5 cm tolerance. Without a bound the vote never ends.
    qn_synth::options o;
    o.duration = 5;
    const auto d = qn_synth::make(o, 31);
    Eigen::Matrix<double, 15, 15> P0 = qn_synth::initial_cov();
    P0.block<3, 3>(3, 3) =
        Eigen::Matrix3d::Identity();  // 1 m/s per axis: the start's velocity is a guess
    struct result {
      double anchored_after = -1;  // s from the first pose to the anchoring one
      int accepted_after = 0, poses_after = 0, accepted_last_second = 0, poses_last_second = 0;
      eskf_stats stats{};
      bool anchored = false;
      double map_error = 0;  // mean camera position error against the poses in the last second [m]
    };
    auto run = [&](double timeout) {
      auto prm = qn_synth::params_for<double>(o, d.imu_T_cam);
      prm.anchor_vote_timeout = timeout;
      auto f = std::make_unique<filter_t<double>>(prm);
      nominal_state<double> x0;
      x0.p = d.truth[0].p;
      x0.v = d.truth[0].v + Eigen::Vector3d(1.5, 0.0, 0.0);
      x0.q = d.truth[0].q;
      x0.ba = d.truth[0].ba;
      x0.bg = d.truth[0].bg;
      REQUIRE(f->initialize(d.imu[0], x0, P0).ok());
      result r;
      std::size_t next = 0;
      const double t_end = static_cast<double>(d.poses.back().t_ns - d.poses.front().t_ns) * 1e-9;
      for (std::size_t k = 1; k < d.imu.size(); ++k) {
        REQUIRE(f->push_imu(d.imu[k]).ok());
        while (next < d.poses.size() && d.poses[next].imu_index == k) {
          const auto& m = d.poses[next++];
          const double t = static_cast<double>(m.t_ns - d.poses.front().t_ns) * 1e-9;
          pose_outcome out{};
          const status s = f->push_pose(m.t_ns, m.q, m.p, &out);
          CHECK((s.ok() || s == errc::rejected_by_gate));
          if (out == pose_outcome::anchored) r.anchored_after = t;
          if (r.anchored_after >= 0 && t > r.anchored_after) {
            ++r.poses_after;
            if (out == pose_outcome::accepted) ++r.accepted_after;
            if (t > t_end - 1.0) {
              ++r.poses_last_second;
              if (out == pose_outcome::accepted) ++r.accepted_last_second;
              rigid<double> world_T_imu;
              world_T_imu.q = f->state().q;
              world_T_imu.p = f->state().p;
              const rigid<double> map_T_cam_est =
                  f->world_T_map().inverse() * world_T_imu * d.imu_T_cam;
              r.map_error += (map_T_cam_est.p - m.p).norm();
            }
          }
        }
      }
      r.stats = f->stats();
      r.anchored = f->anchored();
      if (r.poses_last_second > 0) r.map_error /= r.poses_last_second;
      return r;
    };
    const result unbounded = run(0.0);
    CHECK_FALSE(unbounded.anchored);
    CHECK(unbounded.stats.poses_voting == d.poses.size());
    CHECK(unbounded.stats.vote_timeouts == 0);
    const result bounded = run(1.0);  // the default
    MESSAGE("vote timeout: anchored "
            << bounded.anchored_after << " s after the first pose, then " << bounded.accepted_after
            << " of " << bounded.poses_after << " poses accepted (" << bounded.accepted_last_second
            << " of " << bounded.poses_last_second << " in the last second, camera "
            << bounded.map_error << " m from them), " << bounded.stats.reanchors << " re-anchors, "
            << bounded.stats.recoveries << " recoveries");
    CHECK(bounded.anchored);
    CHECK(bounded.stats.vote_timeouts == 1);
    CHECK(bounded.anchored_after >= 1.0);
    CHECK(bounded.anchored_after < 1.1);  // the first pose once the vote has lasted 1 s (20 Hz)
    CHECK(bounded.stats.poses_voting == 20);
    CHECK(bounded.poses_after > 50);
    // Then it takes the poses. Not cleanly: the anchor is the dead-reckoned estimate's, whose P
    // still ties the position to the wrong velocity, so the first updates make the velocity
    // overconfident and re-anchors and recoveries follow. Which poses are taken depends on the
    // rounding (measured: x86-64 50 of 79 accepted, 16 of 20 in the last second, 5 re-anchors;
    // aarch64 40 of 79, 14 of 20, 7 re-anchors; the camera 1.6-1.7 cm from the poses in the
    // last second on both): the bound asserted is that the filter is taking poses again.
    CHECK(3 * bounded.accepted_after > bounded.poses_after);
    CHECK(2 * bounded.accepted_last_second >= bounded.poses_last_second);
    CHECK(bounded.map_error < 0.03);
  }
}
