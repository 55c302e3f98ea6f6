// Metrics and simulator benchmarks, each with its baseline in the same binary:
// - greedy association (windowed candidate search) vs the naive all-pairs candidate list that
//   rpg_trajectory_evaluation's associate() builds (O(n m)), on the real MH_04 files;
// - quadnav's Umeyama SE(3) vs a naive numpy-style transcription on the 1347 matched pairs;
// - the whole ATE (associate + align + errors + statistics);
// - simulator noise: sim::rng Gaussians vs std::mt19937_64 + std::normal_distribution, and one
//   patrol body state + eq. 13 IMU sample.
#include <benchmark/benchmark.h>

#include <algorithm>
#include <cmath>
#include <random>
#include <string>
#include <vector>

#include <Eigen/Geometry>

#include "quadnav/metrics/trajectory_error.hpp"
#include "quadnav/sim/patrol.hpp"
#include "quadnav/sim/random.hpp"

namespace {

using namespace quadnav;
using namespace quadnav::metrics;

struct mh04 {
  trajectory est, gt;
  std::vector<Eigen::Vector3d> est_p, gt_p;
  std::vector<Eigen::Quaterniond> est_q, gt_q;
  mh04() {
    const std::string d = std::string(QUADNAV_TEST_DATA_DIR) + "/trajectories/rpg_vislam_rp_MH_04/";
    est = *read_tum(d + "stamped_traj_estimate0.txt");
    gt = *read_tum(d + "stamped_groundtruth.txt");
    auto m = associate(est, gt);
    for (std::size_t k = 0; k < m->size(); ++k) {
      est_p.push_back(est.poses[m->est[k]].p);
      gt_p.push_back(gt.poses[m->gt[k]].p);
      est_q.push_back(est.poses[m->est[k]].q);
      gt_q.push_back(gt.poses[m->gt[k]].q);
    }
  }
};

const mh04& data() {
  static const mh04 d;
  return d;
}

void bm_associate_greedy_windowed(benchmark::State& state) {
  const auto& d = data();
  for (auto _ : state) {
    auto m = associate(d.est, d.gt);
    benchmark::DoNotOptimize(m);
  }
  state.counters["pairs"] = static_cast<double>(associate(d.est, d.gt)->size());
}
BENCHMARK(bm_associate_greedy_windowed)->Unit(benchmark::kMillisecond);

// Baseline: every (est, gt) pair is tested (rpg's list comprehension), then the same greedy pass.
void bm_associate_greedy_naive(benchmark::State& state) {
  const auto& d = data();
  for (auto _ : state) {
    struct cand {
      double diff;
      std::size_t a, b;
    };
    std::vector<cand> c;
    for (std::size_t a = 0; a < d.est.size(); ++a)
      for (std::size_t b = 0; b < d.gt.size(); ++b) {
        const double diff = std::abs(d.est.poses[a].t - d.gt.poses[b].t);
        if (diff < 0.02) c.push_back({diff, a, b});
      }
    std::sort(c.begin(), c.end(), [](const cand& x, const cand& y) {
      return x.diff != y.diff ? x.diff < y.diff : (x.a != y.a ? x.a < y.a : x.b < y.b);
    });
    std::vector<char> ua(d.est.size(), 0), ub(d.gt.size(), 0);
    std::size_t pairs = 0;
    for (const auto& x : c)
      if (!ua[x.a] && !ub[x.b]) ua[x.a] = ub[x.b] = 1, ++pairs;
    benchmark::DoNotOptimize(pairs);
  }
}
BENCHMARK(bm_associate_greedy_naive)->Unit(benchmark::kMillisecond);

void bm_align_se3_quadnav(benchmark::State& state) {
  const auto& d = data();
  for (auto _ : state) {
    auto t = align(d.est_p, d.gt_p, d.est_q, d.gt_q, alignment_method::se3);
    benchmark::DoNotOptimize(t);
  }
}
BENCHMARK(bm_align_se3_quadnav)->Unit(benchmark::kMicrosecond);

// Baseline: the numpy-style formulation of rpg's align_umeyama (materialise the zero-centred
// copies, then the correlation, then the SVD), as a naive C++ transcription.
void bm_align_se3_naive(benchmark::State& state) {
  const auto& d = data();
  for (auto _ : state) {
    const std::size_t n = d.est_p.size();
    Eigen::Vector3d mu_m = Eigen::Vector3d::Zero(), mu_d = Eigen::Vector3d::Zero();
    for (std::size_t k = 0; k < n; ++k) mu_m += d.gt_p[k], mu_d += d.est_p[k];
    mu_m /= static_cast<double>(n);
    mu_d /= static_cast<double>(n);
    std::vector<Eigen::Vector3d> mz(n), dz(n);
    for (std::size_t k = 0; k < n; ++k) mz[k] = d.gt_p[k] - mu_m, dz[k] = d.est_p[k] - mu_d;
    Eigen::Matrix3d c = Eigen::Matrix3d::Zero();
    for (std::size_t k = 0; k < n; ++k) c += mz[k] * dz[k].transpose();
    c /= static_cast<double>(n);
    Eigen::JacobiSVD<Eigen::Matrix3d> svd(c, Eigen::ComputeFullU | Eigen::ComputeFullV);
    Eigen::Matrix3d s_m = Eigen::Matrix3d::Identity();
    if (svd.matrixU().determinant() * svd.matrixV().determinant() < 0) s_m(2, 2) = -1;
    const Eigen::Matrix3d r = svd.matrixU() * s_m * svd.matrixV().transpose();
    const Eigen::Vector3d t = mu_m - r * mu_d;
    benchmark::DoNotOptimize(r);
    benchmark::DoNotOptimize(t);
  }
}
BENCHMARK(bm_align_se3_naive)->Unit(benchmark::kMicrosecond);

void bm_ate_mh04(benchmark::State& state) {
  const auto& d = data();
  for (auto _ : state) {
    auto r = compute_ate(d.est, d.gt);
    benchmark::DoNotOptimize(r);
  }
}
BENCHMARK(bm_ate_mh04)->Unit(benchmark::kMillisecond);

void bm_normal_sim_rng(benchmark::State& state) {
  sim::rng r(1);
  double acc = 0.0;
  for (auto _ : state) {
    for (int i = 0; i < 1000; ++i) acc += r.normal();
    benchmark::DoNotOptimize(acc);
  }
  state.SetItemsProcessed(state.iterations() * 1000);
}
BENCHMARK(bm_normal_sim_rng);

void bm_normal_std_mt19937(benchmark::State& state) {
  std::mt19937_64 r(1);
  std::normal_distribution<double> n(0.0, 1.0);
  double acc = 0.0;
  for (auto _ : state) {
    for (int i = 0; i < 1000; ++i) acc += n(r);
    benchmark::DoNotOptimize(acc);
  }
  state.SetItemsProcessed(state.iterations() * 1000);
}
BENCHMARK(bm_normal_std_mt19937);

void bm_patrol_state_and_imu(benchmark::State& state) {
  sim::patrol_config c;
  auto m = sim::patrol_motion::make(c);
  sim::imu_simulator imu(c.imu_noise, c.imu_rate, 0.01, 0.01, 9.81, 1);
  double t = 0.0;
  for (auto _ : state) {
    const sim::body_state s = m->state_at(t);
    auto sample = imu.sample(s);
    benchmark::DoNotOptimize(sample);
    t += 0.0025;
    if (t > 120.0) t = 0.0;
  }
  state.SetItemsProcessed(state.iterations());
}
BENCHMARK(bm_patrol_state_and_imu);

}  // namespace

BENCHMARK_MAIN();
