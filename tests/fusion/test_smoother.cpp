// fusion::rts_smooth, the fixed-interval smoother over a recorded eskf run, on synthetic data
// with an exactly known truth (tests/fusion/synthetic.hpp): it lowers the error against the
// filter, its covariance is no larger than the filter's and says how large its error is, it
// leaves a run without measurements unchanged, it does not smooth across an anchor change, it
// refuses states out of time order, and run_offline's smoothed output has one sample per causal
// output. Seeds 5101-5108 (not used by other tests).
#if defined(__GNUC__) && !defined(__clang__)
#pragma GCC diagnostic ignored \
    "-Wmaybe-uninitialized"  // GCC 12 false positive in AVX-512 intrinsics
#endif
#include <doctest/doctest.h>

#include <cmath>
#include <memory>
#include <vector>

#include "quadnav/fusion/offline.hpp"
#include "quadnav/fusion/smoother.hpp"
#include "synthetic.hpp"

using namespace quadnav;
using namespace quadnav::fusion;

namespace {

template <class S>
using filter_t = eskf<S, 256>;

template <class S>
struct recorded_run {
  std::unique_ptr<filter_t<S>> filter;
  std::vector<eskf_state<S>> states;  // the newest state after each IMU sample and its poses
};

/// Runs the filter over `d` from a perturbed start, taking every `use_pose_every`-th pose (0:
/// none), recording the state after each IMU sample.
template <class S>
recorded_run<S> run(const qn_synth::dataset& d, const qn_synth::options& o, std::uint64_t seed,
                    int use_pose_every = 1) {
  recorded_run<S> r;
  r.filter = std::make_unique<filter_t<S>>(qn_synth::params_for<S>(o, d.imu_T_cam));
  const nominal_state<S> x0 = qn_synth::perturbed_start<S>(d.truth[0], seed);
  REQUIRE(
      r.filter
          ->initialize(qn_synth::cast_sample<S>(d.imu[0]), x0, qn_synth::initial_cov().cast<S>())
          .ok());
  REQUIRE(r.filter->set_anchor(rigid<S>{}).ok());
  r.states.push_back(r.filter->current());
  std::size_t next = 0;
  for (std::size_t k = 1; k < d.imu.size(); ++k) {
    REQUIRE(r.filter->push_imu(qn_synth::cast_sample<S>(d.imu[k])).ok());
    while (next < d.poses.size() && d.poses[next].imu_index == k) {
      const auto& m = d.poses[next];
      if (use_pose_every > 0 && next % static_cast<std::size_t>(use_pose_every) == 0) {
        const status s = r.filter->push_pose(m.t_ns, m.q.cast<S>(), m.p.cast<S>());
        CHECK((s.ok() || s == errc::rejected_by_gate));
      }
      ++next;
    }
    r.states.push_back(r.filter->current());
  }
  return r;
}

struct errors {
  double p_rmse = 0, v_rmse = 0, nees = 0;  // nees: mean over the states of the 15-dim NEES
};

template <class S>
errors measure(const qn_synth::dataset& d, const std::vector<eskf_state<S>>& states,
               std::size_t from) {
  errors e;
  std::size_t n = 0;
  for (std::size_t k = from; k < states.size(); ++k) {
    const Eigen::Matrix<double, 15, 1> dx = qn_synth::error_state<S>(d.truth[k], states[k].x);
    const Eigen::Matrix<double, 15, 15> P = states[k].P.template cast<double>();
    e.p_rmse += dx.head<3>().squaredNorm();
    e.v_rmse += dx.segment<3>(3).squaredNorm();
    e.nees += dx.dot(P.ldlt().solve(dx));
    ++n;
  }
  e.p_rmse = std::sqrt(e.p_rmse / static_cast<double>(n));
  e.v_rmse = std::sqrt(e.v_rmse / static_cast<double>(n));
  e.nees /= static_cast<double>(n);
  return e;
}

}  // namespace

TEST_SUITE("fusion::rts_smooth") {
  TEST_CASE_TEMPLATE("lower error than the filter, a smaller covariance that is consistent", S,
                     float, double) {
    qn_synth::options o;
    o.duration = 20.0;
    double sum_f = 0, sum_s = 0, sum_vf = 0, sum_vs = 0, nees = 0;
    const int runs = 4;
    for (int r = 0; r < runs; ++r) {
      const auto d = qn_synth::make(o, 5101 + static_cast<std::uint64_t>(r));
      recorded_run<S> rec = run<S>(d, o, 5101 + static_cast<std::uint64_t>(r));
      std::vector<eskf_state<S>> sm = rec.states;
      smoother_stats st;
      REQUIRE(rts_smooth(*rec.filter, sm, &st).ok());
      CHECK(st.smoothed == sm.size() - 1);
      CHECK(st.restarts == 0);
      // The newest state has no later measurement: it stays the filter's, bit for bit.
      CHECK(sm.back().x.p == rec.states.back().x.p);
      CHECK(sm.back().P == rec.states.back().P);
      // Smoothing only adds information: no state's position variance grows.
      std::size_t larger = 0;
      for (std::size_t k = 0; k < sm.size(); ++k) {
        const S tf = rec.states[k].P.template topLeftCorner<3, 3>().trace();
        const S ts = sm[k].P.template topLeftCorner<3, 3>().trace();
        if (ts > tf * S(1.0001) + S(1e-12)) ++larger;
      }
      CHECK(larger == 0);
      // After the start's transient (2 s), against the truth.
      const errors ef = measure<S>(d, rec.states, 400);
      const errors es = measure<S>(d, sm, 400);
      sum_f += ef.p_rmse;
      sum_s += es.p_rmse;
      sum_vf += ef.v_rmse;
      sum_vs += es.v_rmse;
      nees += es.nees;
    }
    MESSAGE("position RMSE filter " << sum_f / runs * 1e3 << " mm, smoothed " << sum_s / runs * 1e3
                                    << " mm; velocity " << sum_vf / runs * 1e3 << " / "
                                    << sum_vs / runs * 1e3 << " mm/s; smoothed NEES " << nees / runs
                                    << " (15 expected)");
    CHECK(sum_s < 0.8 * sum_f);
    CHECK(sum_vs < 0.8 * sum_vf);
    // The smoothed covariance describes the smoothed error (chi-square(15) mean 15; correlated
    // over time, hence the wide band).
    CHECK(nees / runs > 15.0 / 3.0);
    CHECK(nees / runs < 15.0 * 3.0);
  }

  TEST_CASE("a run without measurements is left as the filter had it") {
    qn_synth::options o;
    o.duration = 3.0;
    const auto d = qn_synth::make(o, 5105);
    recorded_run<double> rec = run<double>(d, o, 5105, 0);
    std::vector<eskf_state<double>> sm = rec.states;
    REQUIRE(rts_smooth(*rec.filter, sm).ok());
    double worst_p = 0, worst_q = 0, worst_P = 0;
    for (std::size_t k = 0; k < sm.size(); ++k) {
      worst_p = std::max(worst_p, (sm[k].x.p - rec.states[k].x.p).norm());
      worst_q =
          std::max(worst_q, so3_log<double>(rec.states[k].x.q.conjugate() * sm[k].x.q).norm());
      worst_P = std::max(worst_P, (sm[k].P - rec.states[k].P).cwiseAbs().maxCoeff() /
                                      rec.states[k].P.cwiseAbs().maxCoeff());
    }
    CHECK(worst_p < 1e-12);
    CHECK(worst_q < 1e-12);
    CHECK(worst_P < 1e-9);
  }

  TEST_CASE("no smoothing across an anchor change") {
    qn_synth::options o;
    o.duration = 6.0;
    const auto d = qn_synth::make(o, 5106);
    recorded_run<double> rec = run<double>(d, o, 5106);
    // The states from 3 s on under another anchor (what a re-anchor leaves in the record).
    const std::size_t cut = 600;
    std::vector<eskf_state<double>> all = rec.states;
    for (std::size_t k = cut; k < all.size(); ++k) all[k].world_T_map.p.x() += 0.5;
    std::vector<eskf_state<double>> first(rec.states.begin(),
                                          rec.states.begin() + static_cast<std::ptrdiff_t>(cut));
    smoother_stats st;
    REQUIRE(rts_smooth(*rec.filter, all, &st).ok());
    REQUIRE(rts_smooth(*rec.filter, first).ok());
    CHECK(st.restarts == 1);
    bool same = true;
    for (std::size_t k = 0; k < cut; ++k)
      same = same && all[k].x.p == first[k].x.p && all[k].P == first[k].P;
    CHECK(same);
    // A divergence reset between two states cuts the same way.
    std::vector<eskf_state<double>> reset = rec.states;
    for (std::size_t k = cut; k < reset.size(); ++k) ++reset[k].stats.divergence_resets;
    REQUIRE(rts_smooth(*rec.filter, reset, &st).ok());
    CHECK(st.restarts == 1);
    CHECK(reset[cut - 1].x.p == rec.states[cut - 1].x.p);
  }

  TEST_CASE("states out of time order: invalid_argument, nothing changed") {
    qn_synth::options o;
    o.duration = 2.0;
    const auto d = qn_synth::make(o, 5107);
    recorded_run<double> rec = run<double>(d, o, 5107);
    std::vector<eskf_state<double>> sm = rec.states;
    std::swap(sm[100], sm[101]);
    const std::vector<eskf_state<double>> before = sm;
    CHECK(rts_smooth(*rec.filter, sm) == errc::invalid_argument);
    bool same = true;
    for (std::size_t k = 0; k < sm.size(); ++k) same = same && sm[k].x.p == before[k].x.p;
    CHECK(same);
    std::vector<eskf_state<double>> none;
    CHECK(rts_smooth(*rec.filter, none).ok());
  }

  TEST_CASE("run_offline: one smoothed sample per causal output, closer to the truth") {
    qn_synth::options o;
    o.duration = 30.0;
    const auto d = qn_synth::make(o, 5108);
    std::vector<timed_pose> poses;
    for (const auto& m : d.poses) {
      timed_pose z;
      z.t_meas = static_cast<double>(m.t_ns) * 1e-9;
      z.t_arrival = z.t_meas + 0.03;  // late by 30 ms: the smoother reads the replayed states
      z.q = m.q;
      z.p = m.p;
      poses.push_back(z);
    }
    auto prm = qn_synth::params_for<double>(o, d.imu_T_cam);
    std::vector<fused_sample> out, smoothed;
    offline_summary sum;
    offline_options oo;
    oo.measure_noise = false;
    REQUIRE(run_offline(d.imu, poses, prm, oo, out, sum, nullptr, nullptr, &smoothed).ok());
    REQUIRE(smoothed.size() == out.size());
    REQUIRE(out.size() > 4000);
    bool same_times = true;
    for (std::size_t k = 0; k < out.size(); ++k)
      same_times = same_times && smoothed[k].t_ns == out[k].t_ns;
    CHECK(same_times);
    CHECK(sum.smoother_restarts <= 1);
    // The output is in the VO map frame, here the world frame: compare with the truth at the
    // same IMU timestamps, from 2 s after the start on.
    double ec = 0, es = 0;
    std::size_t n = 0, j = 0;
    for (std::size_t k = 0; k < out.size(); ++k) {
      while (j < d.truth.size() && d.truth[j].t_ns < out[k].t_ns) ++j;
      if (j == d.truth.size() || d.truth[j].t_ns != out[k].t_ns) continue;
      if (static_cast<double>(out[k].t_ns - out.front().t_ns) * 1e-9 < 2.0) continue;
      ec += (out[k].p - d.truth[j].p).squaredNorm();
      es += (smoothed[k].p - d.truth[j].p).squaredNorm();
      ++n;
    }
    REQUIRE(n > 4000);
    ec = std::sqrt(ec / static_cast<double>(n));
    es = std::sqrt(es / static_cast<double>(n));
    MESSAGE("run_offline position RMSE: causal " << ec * 1e3 << " mm, smoothed " << es * 1e3
                                                 << " mm");
    CHECK(es < 0.8 * ec);
  }
}
