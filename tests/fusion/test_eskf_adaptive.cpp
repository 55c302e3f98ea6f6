// The adaptive measurement noise (eskf_params::adaptive_noise, off by default): the
// innovation-based estimate of R is fed only by updates whose prior P is the filter's own
// settled prediction. A recovery's widened P, the first updates under a new anchor and the
// first pose after a dark stretch carry an H P H^T far above r r^T; feeding them drove R to its
// floor, the gate then refused good poses and, on one EuRoC run, the filter re-anchored on its
// own coasted state after a dropout (2700x the visual error; docs/fusion.md, adaptive R).
#if defined(__GNUC__) && !defined(__clang__)
#pragma GCC diagnostic ignored \
    "-Wmaybe-uninitialized"  // GCC 12 false positive in AVX-512 intrinsics
#endif
#include <doctest/doctest.h>

#include <algorithm>
#include <cmath>
#include <string>
#include <vector>

#include "euroc_experiment.hpp"
#include "quadnav/fusion/eskf.hpp"
#include "synthetic.hpp"
#include "test_support.hpp"

using namespace quadnav;
using namespace quadnav::fusion;

namespace {

using filter_t = eskf<double, 256>;

struct sequence {
  std::vector<imu::imu_sample<double>> imu;
  metrics::trajectory gt;
};

sequence load_mh01_cut() {
  sequence s;
  REQUIRE(imu::read_euroc_imu_csv(quadnav_test::test_data("fusion/mh01_imu0_41s_71s.csv").c_str(),
                                  s.imu)
              .ok());
  auto g = metrics::read_tum(quadnav_test::test_data("fusion/mh01_groundtruth_41s_71s_20hz.txt"));
  REQUIRE(g.has_value());
  s.gt = *g;
  return s;
}

/// The experiment of test_euroc_fusion.cpp with the forced 2-s dropout (and the random ones)
/// and the visual model's slow parts scaled by `drift`.
quadnav::sim::visual_pose_params dropout_model(const sequence& seq, double drift) {
  auto vis = qn_euroc::visual_params(0.5 * (seq.imu.front().t() + seq.imu.back().t()));
  vis.scale_drift(drift);
  return vis;
}

}  // namespace

TEST_SUITE("fusion/eskf adaptive R") {
  TEST_CASE("the first pose after a 2-s dark stretch does not move the adaptive R") {
    qn_synth::options o;
    o.duration = 30;
    o.sigma_p = 0.004;
    o.sigma_r = 0.003;
    const auto d = qn_synth::make(o, 57);
    auto p = qn_synth::params_for<double>(o, d.imu_T_cam);
    p.adaptive_noise = true;
    p.adaptive_forgetting = 0.02;
    filter_t f(p);
    REQUIRE(f.initialize(d.imu[0], qn_synth::perturbed_start<double>(d.truth[0], 2),
                         qn_synth::initial_cov())
                .ok());
    REQUIRE(f.set_anchor(rigid<double>{}).ok());
    const std::int64_t dark0 = d.truth[0].t_ns + 15'000'000'000, dark1 = dark0 + 2'000'000'000;
    double before = 0, after = 0, lowest = 1;
    bool returned = false;
    std::size_t next = 0;
    for (std::size_t k = 1; k < d.imu.size(); ++k) {
      REQUIRE(f.push_imu(d.imu[k]).ok());
      while (next < d.poses.size() && d.poses[next].imu_index == k) {
        const auto& m = d.poses[next++];
        if (m.t_ns >= dark0 && m.t_ns < dark1) continue;
        const bool first_back = !returned && m.t_ns >= dark1;
        if (first_back) before = std::sqrt(f.current().adaptive_var_p);
        const status s = f.push_pose(m.t_ns, m.q, m.p);
        CHECK((s.ok() || s == errc::rejected_by_gate));
        if (first_back) {
          after = std::sqrt(f.current().adaptive_var_p);
          returned = true;
        }
        lowest = std::min(lowest, std::sqrt(f.current().adaptive_var_p));
      }
    }
    const double sp = std::sqrt(f.current().adaptive_var_p),
                 sr = std::sqrt(f.current().adaptive_var_r);
    MESSAGE("adaptive position sigma: " << before << " before the return, " << after
                                        << " after it, lowest " << lowest << ", final " << sp
                                        << " (true 0.004); rotation " << sr << " (true 0.003)");
    REQUIRE(returned);
    CHECK(after ==
          before);  // the returning pose is not a sample of R (before the fix: 3.87 -> 3.24 mm)
    CHECK(lowest > 0.002);
    CHECK(sp == doctest::Approx(0.004).epsilon(0.35));
    CHECK(sr == doctest::Approx(0.003).epsilon(0.35));
  }

  TEST_CASE("EuRoC MH_01 cut, training seed 206, drift x0.25, forced dropout: no run-away") {
    // Before the fix: R at its floor from the first update on, 440 of 547 poses gated out,
    // 37 recoveries, and after the dropout 116 re-anchors chasing the coasted state: 2700x.
    const auto seq = load_mh01_cut();
    const auto vis = dropout_model(seq, 0.25);
    auto params = qn_euroc::filter_params(12.0, 4.0, 0.006, 0.006);
    params.adaptive_noise = true;
    const auto on = qn_euroc::run(seq.imu, seq.gt, vis, 206, params);
    params.adaptive_noise = false;
    const auto off = qn_euroc::run(seq.imu, seq.gt, vis, 206, params);
    MESSAGE("equal-latency RMSE ratio: adaptive R "
            << on.equal_rmse_ratio() << " (accepted " << on.summary.poses_accepted << ", rejected "
            << on.summary.poses_rejected << ", re-anchors " << on.summary.reanchors
            << ", recoveries " << on.summary.recoveries << "), fixed R " << off.equal_rmse_ratio());
    REQUIRE(on.frames > 100);
    CHECK(on.fused ==
          on.imu - on.summary.imu_before_start);  // one per IMU sample from the start on
    CHECK(on.summary.reanchors == 0);
    CHECK(on.summary.poses_rejected < on.summary.poses_accepted / 20);
    CHECK(on.equal_rmse_ratio() < 0.6);  // 0.425 (fixed R: 0.423)
  }

  TEST_CASE("EuRoC MH_01 cut, training seeds 201-220, drift x0.25, dropouts, adaptive R") {
    const auto seq = load_mh01_cut();
    const auto vis = dropout_model(seq, 0.25);
    auto params = qn_euroc::filter_params(12.0, 4.0, 0.006, 0.006);
    params.adaptive_noise = true;
    double sum = 0, worst = 0;
    std::size_t reanchors = 0;
    int n = 0;
    for (std::uint64_t seed = 201; seed <= 220; ++seed) {
      const auto sc = qn_euroc::run(seq.imu, seq.gt, vis, seed, params);
      REQUIRE(sc.frames > 100);
      sum += sc.equal_rmse_ratio();
      worst = std::max(worst, sc.equal_rmse_ratio());
      reanchors += sc.summary.reanchors;
      ++n;
    }
    MESSAGE("equal-latency RMSE ratio over 20 seeds: mean " << sum / n << ", worst " << worst
                                                            << ", re-anchors " << reanchors);
    CHECK(reanchors == 0);
    CHECK(worst < 1.0);     // 0.862 (fixed R 0.861); before the fix 2700.8
    CHECK(sum / n < 0.75);  // 0.636 (fixed R 0.635); before the fix 135.7
  }
}
