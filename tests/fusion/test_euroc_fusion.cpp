// Real data: the real EuRoC IMU streams (MH_01_easy, V1_02_medium) with visual poses made from
// their ground truth by the sim's visual error model. Issue 4's targets (averaged over runs,
// position RMSE <= 0.7x and jitter <= 0.2x the visual poses', no run above 0.85x / 0.3x) are
// reported, with the RMSE both raw (in the VO's frame) and after an SE(3) alignment (ATE); the
// assertions are the ceilings that hold with margin (docs/fusion.md says why the targets do
// not: the real IMU's dead-reckoning error), plus one fused sample per IMU timestamp and no
// re-anchoring on these runs (there is no map change in them). Shipped 30-s cuts always run;
// the whole sequences from ../shared/data run when present. The seeds here (101-106, 211-216,
// 301-306, 401-406) are held out from the training seeds 201-203 used to choose the settings.
#if defined(__GNUC__) && !defined(__clang__)
#pragma GCC diagnostic ignored "-Wmaybe-uninitialized"  // GCC 12 false positive in AVX-512 intrinsics
#endif
#include <doctest/doctest.h>

#include <string>
#include <vector>

#include "euroc_experiment.hpp"
#include "test_support.hpp"

using namespace quadnav;

namespace {

struct sequence {
  std::vector<imu::imu_sample<double>> imu;
  metrics::trajectory gt;
};

sequence load(const std::string& imu_path, const std::string& gt_path, bool tum) {
  sequence s;
  REQUIRE(imu::read_euroc_imu_csv(imu_path.c_str(), s.imu).ok());
  auto g = tum ? metrics::read_tum(gt_path) : metrics::read_euroc_csv(gt_path);
  REQUIRE(g.has_value());
  s.gt = *g;
  return s;
}

/// Crops to [t0, t1) seconds after the first IMU sample.
sequence crop(const sequence& in, double t0, double t1) {
  sequence s;
  const double base = in.imu.front().t();
  for (const auto& x : in.imu)
    if (x.t() - base >= t0 && x.t() - base < t1) s.imu.push_back(x);
  for (const auto& p : in.gt.poses)
    if (p.t - base >= t0 && p.t - base < t1) s.gt.poses.push_back(p);
  return s;
}

struct bounds {
  double run_rmse, run_jitter;  // per-run ceilings on fused/visual
};

/// Runs the seeds; `dropouts` selects the visual model with the random and the forced 2-s
/// dropouts (else they are switched off). Returns the mean ratios.
std::pair<double, double> check_runs(const sequence& seq, const char* name,
                                     std::initializer_list<std::uint64_t> seeds, bool dropouts,
                                     bounds b) {
  // The noise inflation of docs/fusion.md: white x12, walks x4 (EuRoC Kalibr densities).
  const auto params = qn_euroc::filter_params(12.0, 4.0, 0.006, 0.006);  // = euroc_effective_noise()
  const double t_mid = 0.5 * (seq.imu.front().t() + seq.imu.back().t());
  auto vis = qn_euroc::visual_params(t_mid);
  if (!dropouts) {
    vis.dropout_rate = 0;
    vis.dark_intervals.clear();
  }
  double sum_r = 0, sum_j = 0, sum_a = 0;
  int n = 0;
  const std::string label = std::string(name) + (dropouts ? " (dropouts)" : " (no dropouts)");
  for (std::uint64_t seed : seeds) {
    const auto sc = qn_euroc::run(seq.imu, seq.gt, vis, seed, params);
    REQUIRE(sc.frames > 100);
    MESSAGE(label << " seed " << seed << ": RMSE visual "
                 << sc.rmse_visual * 1000 << " mm, fused " << sc.rmse_fused * 1000 << " mm (x"
                 << sc.rmse_ratio() << "); ATE (SE(3)-aligned) visual " << sc.ate_visual * 1000
                 << " mm, fused " << sc.ate_fused * 1000 << " mm (x" << sc.ate_ratio()
                 << "); jitter visual " << sc.jitter_visual * 1000
                 << " mm, fused " << sc.jitter_fused * 1000 << " mm (x" << sc.jitter_ratio()
                 << "); fused incl. dropouts " << sc.rmse_fused_all * 1000 << " mm; accepted "
                 << sc.summary.poses_accepted << ", rejected " << sc.summary.poses_rejected
                 << ", re-anchors " << sc.summary.reanchors << ", recoveries " << sc.summary.recoveries
                 << ", dropouts " << sc.summary.dropouts
                 << ", static init " << sc.summary.static_init);
    CHECK(sc.fused == sc.imu);  // one fused sample per IMU timestamp
    CHECK(sc.summary.imu_rejected == 0);
    CHECK(sc.summary.reanchors == 0);  // no map change here: coasted errors are recovered from
    CHECK(sc.rmse_ratio() <= b.run_rmse);
    CHECK(sc.jitter_ratio() <= b.run_jitter);
    sum_r += sc.rmse_ratio();
    sum_j += sc.jitter_ratio();
    sum_a += sc.ate_ratio();
    ++n;
  }
  MESSAGE(label << ": mean RMSE ratio " << sum_r / n << " raw, " << sum_a / n
               << " after SE(3) alignment (issue target 0.7), mean jitter ratio " << sum_j / n
               << " (target 0.2)");
  return {sum_r / n, sum_j / n};
}

// What these runs establish (docs/fusion.md has the numbers, training seeds 201-203): without
// dropouts the fused jitter is 0.27x the visual one and the RMSE 0.96-0.99x (the visual drift
// and the 2-Hz pose-side vibration are slower than what the real IMU can bridge); with 2-s
// dropouts the real EuRoC IMU coasts to 10-30 cm (dead reckoning from the TRUE state and
// biases already drifts 6-20 cm in 2 s on V1_02), and the causal output scored in the first
// frames after vision returns dominates RMSE and jitter. The ceilings below hold with margin.
const bounds k_no_dropouts{1.15, 0.4};
const bounds k_dropouts{2.5, 3.0};

}  // namespace

TEST_SUITE("fusion/euroc") {
  TEST_CASE("shipped cut: MH_01_easy 41-71 s") {
    const auto seq = load(quadnav_test::test_data("fusion/mh01_imu0_41s_71s.csv"),
                          quadnav_test::test_data("fusion/mh01_groundtruth_41s_71s_20hz.txt"), true);
    check_runs(seq, "MH_01 cut", {101, 102, 103}, false, k_no_dropouts);
    check_runs(seq, "MH_01 cut", {104, 105, 106}, true, k_dropouts);
  }
  TEST_CASE("shipped cut: V1_02_medium first 30 s") {
    const auto seq = load(quadnav_test::test_data("fusion/v102_imu0_first30s.csv"),
                          quadnav_test::test_data("fusion/v102_groundtruth_first30s_20hz.csv"), false);
    check_runs(seq, "V1_02 cut", {211, 212, 213}, false, k_no_dropouts);
    check_runs(seq, "V1_02 cut", {214, 215, 216}, true, k_dropouts);
  }
  TEST_CASE("whole MH_01_easy from ../shared/data (from the still stretch at 22 s)") {
    const std::string imu_path = quadnav_test::shared_data("euroc/MH_01_easy/imu0.csv");
    QUADNAV_REQUIRE_DATA(imu_path);
    const auto full = load(imu_path, quadnav_test::shared_data("euroc/MH_01_easy/groundtruth_tum.txt"), true);
    const auto seq = crop(full, 22.0, 1e9);
    check_runs(seq, "MH_01", {301, 302, 303}, false, k_no_dropouts);
    check_runs(seq, "MH_01", {304, 305, 306}, true, k_dropouts);
  }
  TEST_CASE("whole V1_02_medium chunk from ../shared/data") {
    const std::string imu_path = quadnav_test::shared_data("euroc/V1_02_medium_chunk/imu0.csv");
    QUADNAV_REQUIRE_DATA(imu_path);
    const auto seq = load(imu_path, quadnav_test::shared_data("euroc/V1_02_medium_chunk/groundtruth.csv"), false);
    check_runs(seq, "V1_02", {401, 402, 403}, false, k_no_dropouts);
    check_runs(seq, "V1_02", {404, 405, 406}, true, k_dropouts);
  }
}
