// Benchmarks of the fusion filter: ns per IMU propagation and per visual update, float and
// double, structured (block-sparse F and H) against the dense-matrix EKF of the same filter
// (`dense_covariance`) in the same binary. Single-threaded. The `ratio` benchmarks time both
// variants back to back in one run and report structured/dense as counters.
#if defined(__GNUC__) && !defined(__clang__)
#pragma GCC diagnostic ignored \
    "-Wmaybe-uninitialized"  // GCC 12 false positive in AVX-512 intrinsics
#endif
#include <benchmark/benchmark.h>

#include <chrono>
#include <cmath>
#include <memory>

#include "quadnav/fusion/eskf.hpp"

namespace {

using namespace quadnav;
using namespace quadnav::fusion;

template <class S, class Policy>
std::unique_ptr<eskf<S, 64, Policy>> make_filter() {
  eskf_params<S> p;
  p.imu = imu::noise_densities<S>{}.scaled(S(6), S(2));
  p.gate_probability = S(1);
  p.imu_T_cam.p = Eigen::Matrix<S, 3, 1>(S(-0.02), S(-0.06), S(0.01));
  p.imu_T_cam.q =
      Eigen::Quaternion<S>(Eigen::AngleAxis<S>(S(1.55), Eigen::Matrix<S, 3, 1>::UnitZ()));
  auto f = std::make_unique<eskf<S, 64, Policy>>(p);
  imu::imu_sample<S> s;
  s.t_ns = 1000000000LL;
  s.accel = Eigen::Matrix<S, 3, 1>(S(0.1), S(0.2), S(9.8));
  s.gyro = Eigen::Matrix<S, 3, 1>(S(0.01), S(-0.02), S(0.03));
  nominal_state<S> x0;
  Eigen::Matrix<S, 15, 15> P0 = Eigen::Matrix<S, 15, 15>::Identity() * S(0.01);
  const auto st = f->initialize(s, x0, P0);
  if (!st.ok()) std::abort();
  return f;
}

template <class F>
void push_one(F& f, std::int64_t& t) {
  using S = typename F::vec3::Scalar;
  using v3 = typename F::vec3;
  t += 5000000;
  imu::imu_sample<S> s;
  s.t_ns = t;
  s.accel = v3(S(0.1), S(0.2), S(9.8));
  s.gyro = v3(S(0.01), S(-0.02), S(0.03));
  const auto st = f.push_imu(s);
  benchmark::DoNotOptimize(st);
}

/// A pose at the newest time; counts the attempts that did not succeed in `failed` (a timing of
/// a failure path measures nothing).
template <class F>
void update_one(F& f, int* failed = nullptr) {
  using S = typename F::vec3::Scalar;
  using v3 = typename F::vec3;
  const auto st =
      f.push_pose(f.time_ns(), Eigen::Quaternion<S>::Identity(), v3(S(0.01), S(0), S(0)));
  if (failed != nullptr && !st.ok()) ++*failed;
  benchmark::DoNotOptimize(st);
}

template <class F>
void update_one_cov(F& f, int* failed = nullptr) {
  using S = typename F::vec3::Scalar;
  using v3 = typename F::vec3;
  Eigen::Matrix<S, 6, 6> C = Eigen::Matrix<S, 6, 6>::Identity() * S(2.5e-5);
  C(0, 1) = C(1, 0) = S(5e-6);
  const auto st =
      f.push_pose(f.time_ns(), Eigen::Quaternion<S>::Identity(), v3(S(0.01), S(0), S(0)), C);
  if (failed != nullptr && !st.ok()) ++*failed;
  benchmark::DoNotOptimize(st);
}

/// The covariance step alone (F P F^T + Q), the part the structure speeds up.
template <class S, class Policy>
void bm_covariance(benchmark::State& state) {
  auto f = make_filter<S, Policy>();
  auto s = f->current();
  auto P = s.P;
  for (auto _ : state) {
    f->propagate_covariance(s, S(0.005), P);
    benchmark::DoNotOptimize(P.data());
    if (!(P(0, 0) < S(1e6))) P = s.P;
  }
}

/// A whole IMU sample: validation, nominal propagation, covariance, history.
template <class S, class Policy>
void bm_propagate(benchmark::State& state) {
  auto f = make_filter<S, Policy>();
  std::int64_t t = f->time_ns();
  for (auto _ : state) push_one(*f, t);
}

/// A visual pose update at the newest time (no replay).
template <class S, class Policy>
void bm_update(benchmark::State& state) {
  auto f = make_filter<S, Policy>();
  std::int64_t t = f->time_ns();
  for (int i = 0; i < 10; ++i) push_one(*f, t);
  for (auto _ : state) update_one(*f);
}

/// A visual pose update with its own 6x6 covariance (validated, rotated into the world).
template <class S, class Policy>
void bm_update_cov(benchmark::State& state) {
  auto f = make_filter<S, Policy>();
  std::int64_t t = f->time_ns();
  for (int i = 0; i < 10; ++i) push_one(*f, t);
  for (auto _ : state) update_one_cov(*f);
}

/// The equal-latency query 60 ms in the past (between two IMU samples).
template <class S>
void bm_state_at(benchmark::State& state) {
  auto f = make_filter<S, structured_covariance>();
  std::int64_t t = f->time_ns();
  for (int i = 0; i < 40; ++i) push_one(*f, t);
  typename eskf<S, 64>::filter_state out;
  for (auto _ : state) {
    const auto st = f->state_at(t - 60000000 - 1700000, out);
    benchmark::DoNotOptimize(st);
    benchmark::DoNotOptimize(out.P.data());
  }
}

/// A pose 60 ms late (12 IMU samples replayed), per pose.
template <class S>
void bm_late_update(benchmark::State& state) {
  auto f = make_filter<S, structured_covariance>();
  std::int64_t t = f->time_ns();
  for (int i = 0; i < 40; ++i) push_one(*f, t);
  for (auto _ : state) {
    state.PauseTiming();
    for (int i = 0; i < 10; ++i) push_one(*f, t);
    state.ResumeTiming();
    const auto st = f->push_pose(t - 60000000, Eigen::Quaternion<S>::Identity(),
                                 Eigen::Matrix<S, 3, 1>(S(0.01), S(0), S(0)));
    benchmark::DoNotOptimize(st);
  }
}

template <class Fn>
double time_ns(Fn&& fn, int n) {
  const auto a = std::chrono::steady_clock::now();
  for (int i = 0; i < n; ++i) fn();
  const auto b = std::chrono::steady_clock::now();
  return std::chrono::duration<double, std::nano>(b - a).count() / n;
}

/// Structured / dense in the same run, interleaved in blocks to share the machine's state.
template <class S>
void bm_ratio(benchmark::State& state) {
  double sp = 0, dp = 0, su = 0, du = 0, sc = 0, dc = 0, sv = 0, dv = 0;
  int failed = 0;
  for (auto _ : state) {
    const int n = 20000;
    for (int rep = 0; rep < 3; ++rep) {
      // Fresh filters per phase: after the propagation phase's 100 s without a pose the float
      // P is too ill-conditioned for a pose update (S not positive definite: every update would
      // time the failure path).
      auto fs = make_filter<S, structured_covariance>();
      auto fd = make_filter<S, dense_covariance>();
      std::int64_t ts = fs->time_ns(), td = fd->time_ns();
      sp += time_ns([&] { push_one(*fs, ts); }, n);
      dp += time_ns([&] { push_one(*fd, td); }, n);
      fs = make_filter<S, structured_covariance>();
      fd = make_filter<S, dense_covariance>();
      ts = fs->time_ns();
      td = fd->time_ns();
      for (int i = 0; i < 10; ++i) {
        push_one(*fs, ts);
        push_one(*fd, td);
      }
      su += time_ns([&] { update_one(*fs, &failed); }, n / 4);
      du += time_ns([&] { update_one(*fd, &failed); }, n / 4);
      sv += time_ns([&] { update_one_cov(*fs, &failed); }, n / 4);
      dv += time_ns([&] { update_one_cov(*fd, &failed); }, n / 4);
      auto s = fs->current();
      auto P1 = s.P, P2 = s.P;
      sc += time_ns(
          [&] {
            fs->propagate_covariance(s, S(0.005), P1);
            benchmark::DoNotOptimize(P1.data());
          },
          n);
      dc += time_ns(
          [&] {
            fd->propagate_covariance(s, S(0.005), P2);
            benchmark::DoNotOptimize(P2.data());
          },
          n);
    }
  }
  if (failed > 0) state.SkipWithError("bm_ratio: a timed pose update did not succeed");
  state.counters["update_failures"] = failed;
  state.counters["propagate_structured_ns"] = sp / (3.0 * static_cast<double>(state.iterations()));
  state.counters["propagate_dense_ns"] = dp / (3.0 * static_cast<double>(state.iterations()));
  state.counters["propagate_ratio"] = sp / dp;
  state.counters["update_structured_ns"] = su / (3.0 * static_cast<double>(state.iterations()));
  state.counters["update_dense_ns"] = du / (3.0 * static_cast<double>(state.iterations()));
  state.counters["update_ratio"] = su / du;
  state.counters["update_cov_ratio"] = sv / dv;
  state.counters["covariance_only_ratio"] = sc / dc;
}

}  // namespace

BENCHMARK_TEMPLATE(bm_covariance, float, structured_covariance);
BENCHMARK_TEMPLATE(bm_covariance, float, dense_covariance);
BENCHMARK_TEMPLATE(bm_covariance, double, structured_covariance);
BENCHMARK_TEMPLATE(bm_covariance, double, dense_covariance);
BENCHMARK_TEMPLATE(bm_propagate, float, structured_covariance);
BENCHMARK_TEMPLATE(bm_propagate, float, dense_covariance);
BENCHMARK_TEMPLATE(bm_propagate, double, structured_covariance);
BENCHMARK_TEMPLATE(bm_propagate, double, dense_covariance);
BENCHMARK_TEMPLATE(bm_update, float, structured_covariance);
BENCHMARK_TEMPLATE(bm_update, float, dense_covariance);
BENCHMARK_TEMPLATE(bm_update, double, structured_covariance);
BENCHMARK_TEMPLATE(bm_update, double, dense_covariance);
BENCHMARK_TEMPLATE(bm_update_cov, float, structured_covariance);
BENCHMARK_TEMPLATE(bm_update_cov, float, dense_covariance);
BENCHMARK_TEMPLATE(bm_update_cov, double, structured_covariance);
BENCHMARK_TEMPLATE(bm_update_cov, double, dense_covariance);
BENCHMARK_TEMPLATE(bm_state_at, float);
BENCHMARK_TEMPLATE(bm_state_at, double);
BENCHMARK_TEMPLATE(bm_late_update, float);
BENCHMARK_TEMPLATE(bm_late_update, double);
BENCHMARK_TEMPLATE(bm_ratio, float)->Iterations(3)->Unit(benchmark::kMillisecond);
BENCHMARK_TEMPLATE(bm_ratio, double)->Iterations(3)->Unit(benchmark::kMillisecond);
BENCHMARK_MAIN();
