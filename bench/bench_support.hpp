// Shared helpers of quadnav's benchmarks (Google Benchmark).
//
// `paired` times a candidate and its baseline alternately in the same benchmark loop and
// reports their ratio from this thread's CPU time, which other processes on a shared machine
// do not inflate (wall time does). Counters: `ratio` (candidate / baseline), `candidate_us`
// and `baseline_us` (mean CPU microseconds per iteration).
#pragma once

#include <benchmark/benchmark.h>

#include <ctime>

namespace quadnav_bench {

/// This thread's CPU time in seconds (CLOCK_THREAD_CPUTIME_ID).
inline double thread_cpu_seconds() noexcept {
  timespec ts{};
  clock_gettime(CLOCK_THREAD_CPUTIME_ID, &ts);
  return static_cast<double>(ts.tv_sec) + 1e-9 * static_cast<double>(ts.tv_nsec);
}

/// Runs `cand()` then `base()` once per iteration; see the file comment for the counters.
template <class Cand, class Base>
void paired(benchmark::State& st, Cand&& cand, Base&& base) {
  double tc = 0.0, tb = 0.0;
  for (auto _ : st) {
    const double t0 = thread_cpu_seconds();
    cand();
    benchmark::ClobberMemory();
    const double t1 = thread_cpu_seconds();
    base();
    benchmark::ClobberMemory();
    const double t2 = thread_cpu_seconds();
    tc += t1 - t0;
    tb += t2 - t1;
  }
  const double n = static_cast<double>(st.iterations());
  st.counters["ratio"] = tb > 0.0 ? tc / tb : 0.0;
  st.counters["candidate_us"] = n > 0.0 ? 1e6 * tc / n : 0.0;
  st.counters["baseline_us"] = n > 0.0 ? 1e6 * tb / n : 0.0;
}

}  // namespace quadnav_bench
