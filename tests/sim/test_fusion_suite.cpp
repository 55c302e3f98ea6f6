// The fusion robustness suite on the shipped real EuRoC cuts (real IMU, poses drawn from the
// real ground truth by the error family), on held-out seeds: the defaults were chosen on seeds
// 1000-1039 (`quadnav suite --seeds 1000:1040`), the assertions run on 2000-2011. The whole
// sequences in ../shared/data run in `scripts/fusion-suite` (figures in bench/RESULTS.md).
#include <doctest/doctest.h>

#include <string>
#include <vector>

#include "quadnav/sim/fusion_suite.hpp"
#include "test_support.hpp"

using namespace quadnav;

namespace {

sim::suite_sequence load(const char* name, const char* imu, const char* truth) {
  std::string err;
  auto s = sim::load_suite_sequence(
      name, quadnav_test::test_data(imu), quadnav_test::test_data(truth),
      quadnav_test::test_data("euroc/calibration/kalibr_imucam_chain.yaml"), &err);
  INFO(err);
  REQUIRE(s.has_value());
  return std::move(*s);
}

}  // namespace

TEST_SUITE("sim/fusion suite") {
  TEST_CASE("held-out seeds on the shipped cuts: no lock-out, no NaN, fused better than vision") {
    const std::vector<sim::suite_sequence> seqs = {
        load("cut_mh01", "fusion/mh01_imu0_41s_71s.csv",
             "fusion/mh01_groundtruth_41s_71s_20hz.txt"),
        load("cut_v102", "fusion/v102_imu0_first30s.csv",
             "fusion/v102_groundtruth_first30s_20hz.csv"),
    };
    sim::pose_error_family family;
    family.drift_density.hi = 0.0005;  // the must-show set: drift at most 0.5 mm/sqrt(s)
    fusion::eskf_params<double> params;
    params.imu = fusion::euroc_effective_noise();
    sim::suite_summary sum;
    for (const auto& q : seqs) {
      for (std::uint64_t seed = 2000; seed < 2012; ++seed) {
        const auto m = sim::suite_model(q, family, seed);
        const auto r =
            sim::run_fusion_suite(q.imu, q.truth, m, q.imu_T_cam, seed, params, {}, true);
        REQUIRE(r.has_value());
        MESSAGE(std::string(q.name)
                << " seed " << seed << ": start " << m.start << " s, white "
                << m.white_position * 1e3 << " mm, vibration " << m.vibration_hz << " Hz "
                << m.vibration_position * 1e3 << " mm, " << m.dropouts << " dropouts, latency "
                << m.latency * 1e3 << " ms, " << std::string(m.camera_frame ? "cam0" : "imu")
                << " | taken " << r->taken_share() << ", start after " << r->start_delay
                << " s | vision " << r->vision.rmse * 1e3 << " mm, fused x" << r->rmse_ratio()
                << ", jitter x" << r->jitter_ratio() << ", causal x" << r->causal_ratio()
                << ", restarts " << r->summary.reinitialisations << ", smoothed x"
                << r->smoothed_ratio());
        CHECK(r->non_finite == 0);
        // The smoothed trajectory (every pose of the recording) is never worse than the
        // equal-latency estimate (measured 0.25-0.46x against 0.4-1.0x over 400 development and
        // held-out runs of the whole suite, 2026-12-25).
        REQUIRE(r->has_smoothed);
        CHECK(r->smoothed_ratio() <= r->rmse_ratio());
        CHECK(r->one_per_imu);
        CHECK(r->taken_share() >= 0.9);
        CHECK(r->start_delay >= 0.0);
        CHECK(r->start_delay <= 1.0);
        CHECK(r->rmse_ratio() <= 1.0);
        sum.add(*r);
      }
    }
    sum.finish();
    MESSAGE("mean RMSE x" << sum.mean_rmse << ", jitter x" << sum.mean_jitter << ", causal x"
                          << sum.mean_causal << "; worst x" << sum.worst_rmse << ", x"
                          << sum.worst_jitter << ", causal x" << sum.worst_causal);
    CHECK(sum.mean_rmse <= 0.7);
    CHECK(sum.mean_jitter <= 0.2);
    CHECK(sum.worst_rmse <= 0.85);
    CHECK(sum.worst_jitter <= 0.3);
    CHECK(sum.mean_causal <= 1.0);
    // Regression bounds on the causal output (measured 0.78-0.80 / 1.10-1.11 on these runs
    // with GCC x86-64 and aarch64); the must-show, 1.0 in every run, is not met (docs/fusion.md).
    CHECK(sum.mean_causal <= 0.9);
    CHECK(sum.worst_causal <= 1.3);
    MESSAGE("smoothed: mean RMSE x" << sum.mean_smoothed << ", jitter x" << sum.mean_smoothed_jitter
                                    << ", worst x" << sum.worst_smoothed);
    CHECK(sum.smoothed_runs == sum.runs);
    CHECK(sum.mean_smoothed <= 0.4);
    CHECK(sum.worst_smoothed <= 0.6);
  }

  TEST_CASE("the suite's scoring: vision against itself, a model without errors") {
    const auto q = load("cut_v102", "fusion/v102_imu0_first30s.csv",
                        "fusion/v102_groundtruth_first30s_20hz.csv");
    sim::pose_error_model m;
    m.white_position = 0.004;
    m.white_rotation = 0.003;
    m.vibration_position = 0;
    m.vibration_rotation = 0;
    m.start = 5.0;
    m.duration = 20.0;
    fusion::eskf_params<double> params;
    params.imu = fusion::euroc_effective_noise();
    const auto r = sim::run_fusion_suite(q.imu, q.truth, m, q.imu_T_cam, 7, params);
    REQUIRE(r.has_value());
    MESSAGE("taken " << r->taken << " of " << r->eligible << ": accepted "
                     << r->summary.poses_accepted << ", rejected " << r->summary.poses_rejected
                     << ", aligned " << r->summary.poses_aligned << ", refused "
                     << r->summary.poses_refused << ", recoveries " << r->summary.recoveries
                     << ", re-anchors " << r->summary.reanchors << ", restarts "
                     << r->summary.reinitialisations << ", sigma " << r->summary.pose_sigma_position
                     << " m");
    // White noise of 4 mm per axis: vision's aligned RMSE is about sqrt(3) x 4 mm.
    CHECK(r->vision.rmse > 0.0055);
    CHECK(r->vision.rmse < 0.0085);
    CHECK(r->eligible == r->poses);
    CHECK(r->taken_share() > 0.95);
    CHECK(r->rmse_ratio() < 0.9);
    CHECK(r->t.size() == r->fused_error.size());
  }
}
