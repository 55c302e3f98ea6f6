// soak: a long simulated patrol (sim/soak.hpp) in accelerated time through fusion::estimator
// (fusion::eskf with its start and restart policy) in float and in double. Per block of
// simulated time (default 10 minutes): push_imu / push_pose latency percentiles, fused and
// vision position RMSE at the same poses and their ratio, non-finite states, covariance
// checks, heap allocations (this binary's counting operator new) and the resident set size.
// Prints one JSON object, then a Markdown table per scalar type.
//
//   soak [--minutes M] [--seed S] [--type float|double|both] [--block-minutes B]
//        [--dropout-first S] [--dropout-every S] [--visual-drift K]
//
// Defaults: 120 minutes, seed 1, both types, 10-minute blocks, a 2-s dropout every 300 s from
// 150 s, the night in the middle twelfth of the run (sim::soak_config::of_minutes), the visual
// model's drift and relocalisation steps as they are (--visual-drift K scales their sizes;
// 0 leaves the poses with white noise and vibration only).
//
// The latency check compares the last block with the first: p50 of push_imu and of push_pose
// within 20 %, p99 within 50 % (a shared machine's noise on microsecond calls).
#if defined(__GNUC__) && !defined(__clang__)
#pragma GCC diagnostic ignored \
    "-Wmaybe-uninitialized"  // GCC 12 false positive in AVX-512 intrinsics
#endif
#include <atomic>
#include <cmath>
#include <cstdio>
#include <cstdlib>
#include <cstring>
#include <new>
#include <string>

#include "quadnav/sim/soak.hpp"
#include "quadnav/version.hpp"

namespace {
std::atomic<long long> g_allocations{0};

void* counted_alloc(std::size_t n) {
  g_allocations.fetch_add(1, std::memory_order_relaxed);
  void* p = std::malloc(n == 0 ? 1 : n);
  if (p == nullptr) std::abort();
  return p;
}
void* counted_aligned_alloc(std::size_t n, std::size_t a) {
  g_allocations.fetch_add(1, std::memory_order_relaxed);
  const std::size_t size = (n + a - 1) / a * a;
  void* p = std::aligned_alloc(a, size == 0 ? a : size);
  if (p == nullptr) std::abort();
  return p;
}
long long allocations() { return g_allocations.load(std::memory_order_relaxed); }
}  // namespace

void* operator new(std::size_t n) { return counted_alloc(n); }
void* operator new[](std::size_t n) { return counted_alloc(n); }
void* operator new(std::size_t n, const std::nothrow_t&) noexcept { return counted_alloc(n); }
void* operator new[](std::size_t n, const std::nothrow_t&) noexcept { return counted_alloc(n); }
void* operator new(std::size_t n, std::align_val_t a) {
  return counted_aligned_alloc(n, static_cast<std::size_t>(a));
}
void* operator new[](std::size_t n, std::align_val_t a) {
  return counted_aligned_alloc(n, static_cast<std::size_t>(a));
}
void operator delete(void* p) noexcept { std::free(p); }
void operator delete[](void* p) noexcept { std::free(p); }
void operator delete(void* p, std::size_t) noexcept { std::free(p); }
void operator delete[](void* p, std::size_t) noexcept { std::free(p); }
void operator delete(void* p, std::align_val_t) noexcept { std::free(p); }
void operator delete[](void* p, std::align_val_t) noexcept { std::free(p); }
void operator delete(void* p, std::size_t, std::align_val_t) noexcept { std::free(p); }
void operator delete[](void* p, std::size_t, std::align_val_t) noexcept { std::free(p); }

namespace {

using namespace quadnav;

constexpr double k_p50_tolerance = 0.20;
constexpr double k_p99_tolerance = 0.50;

bool within(double a, double b, double tol) { return b > 0 && std::abs(a / b - 1.0) <= tol; }

struct latency_check {
  bool pass = false;
  double imu_p50 = 0, imu_p99 = 0, pose_p50 = 0, pose_p99 = 0;  // last / first
};

latency_check check_latency(const sim::soak_report& r) {
  latency_check c;
  if (r.blocks.size() < 2) return c;
  const auto& f = r.blocks.front();
  const auto& l = r.blocks.back();
  c.imu_p50 = l.imu_latency.quantile(0.5) / f.imu_latency.quantile(0.5);
  c.imu_p99 = l.imu_latency.quantile(0.99) / f.imu_latency.quantile(0.99);
  c.pose_p50 = l.pose_latency.quantile(0.5) / f.pose_latency.quantile(0.5);
  c.pose_p99 = l.pose_latency.quantile(0.99) / f.pose_latency.quantile(0.99);
  c.pass = within(c.imu_p50, 1.0, k_p50_tolerance) && within(c.pose_p50, 1.0, k_p50_tolerance) &&
           within(c.imu_p99, 1.0, k_p99_tolerance) && within(c.pose_p99, 1.0, k_p99_tolerance);
  return c;
}

void print_json(const char* type, const sim::soak_report& r, const latency_check& lc, bool last) {
  std::printf("  \"%s\": {\n", type);
  std::printf(
      "    \"wall_seconds\": %.2f, \"imu_samples\": %llu, \"poses\": %llu, \"started_at_s\": "
      "%.3f,\n",
      r.wall_seconds, static_cast<unsigned long long>(r.imu_samples),
      static_cast<unsigned long long>(r.poses), r.started_at);
  std::printf(
      "    \"starts\": %u, \"reinitialisations\": %u, \"reanchors\": %u, \"divergence_resets\": "
      "%u,\n",
      r.starts, r.reinitialisations, r.reanchors, r.resets);
  std::printf(
      "    \"rss_start_bytes\": %lld, \"rss_after_warmup_bytes\": %lld, \"rss_end_bytes\": %lld,\n",
      r.rss_start, r.rss_warm, r.rss_end);
  std::printf("    \"allocations_warmup\": %lld, \"allocations_after_warmup\": %lld,\n",
              r.allocations_warmup, r.allocations_after);
  std::printf(
      "    \"non_finite\": %llu, \"p_not_spd\": %llu, \"worst_ratio\": %.4f, \"worst_map_ratio\": "
      "%.4f, "
      "\"worst_return_delay_s\": %.3f,\n",
      static_cast<unsigned long long>(r.non_finite()), static_cast<unsigned long long>(r.p_bad()),
      r.worst_ratio(), r.worst_map_ratio(), r.worst_return_delay());
  std::printf(
      "    \"latency_last_over_first\": {\"imu_p50\": %.3f, \"imu_p99\": %.3f, \"pose_p50\": %.3f, "
      "\"pose_p99\": %.3f, \"within_noise\": %s},\n",
      lc.imu_p50, lc.imu_p99, lc.pose_p50, lc.pose_p99, lc.pass ? "true" : "false");
  std::printf("    \"blocks\": [\n");
  for (std::size_t i = 0; i < r.blocks.size(); ++i) {
    const auto& b = r.blocks[i];
    std::printf(
        "      {\"t_begin\": %.0f, \"t_end\": %.0f, \"imu_ns\": {\"p50\": %.0f, \"p99\": %.0f, "
        "\"max\": %.0f}, "
        "\"pose_ns\": {\"p50\": %.0f, \"p99\": %.0f, \"max\": %.0f}, \"fused_rmse_m\": %.5f, "
        "\"vision_rmse_m\": %.5f, \"ratio\": %.4f, \"fused_map_rmse_m\": %.5f, "
        "\"vision_map_rmse_m\": %.5f, \"map_ratio\": %.4f, \"causal_rmse_m\": %.5f, "
        "\"causal_max_m\": %.4f, "
        "\"scored\": %llu, \"poses\": %llu, \"accepted\": %llu, \"outliers\": %llu, "
        "\"outliers_accepted\": %llu, \"call_errors\": %llu, \"non_finite\": %llu, \"p_checks\": "
        "%llu, "
        "\"p_not_spd\": %llu, \"allocations\": %lld, \"rss_bytes\": %lld}%s\n",
        b.t_begin, b.t_end, b.imu_latency.quantile(0.5), b.imu_latency.quantile(0.99),
        b.imu_latency.max(), b.pose_latency.quantile(0.5), b.pose_latency.quantile(0.99),
        b.pose_latency.max(), b.fused_rmse(), b.vision_rmse(), b.ratio(), b.fused_map_rmse(),
        b.vision_map_rmse(), b.map_ratio(), b.causal_rmse(), b.causal_max,
        static_cast<unsigned long long>(b.scored), static_cast<unsigned long long>(b.poses),
        static_cast<unsigned long long>(b.accepted), static_cast<unsigned long long>(b.outliers),
        static_cast<unsigned long long>(b.outliers_accepted),
        static_cast<unsigned long long>(b.call_errors),
        static_cast<unsigned long long>(b.non_finite), static_cast<unsigned long long>(b.p_checks),
        static_cast<unsigned long long>(b.p_bad), b.allocations, b.rss_bytes,
        i + 1 < r.blocks.size() ? "," : "");
  }
  std::printf("    ],\n    \"returns\": [");
  for (std::size_t i = 0; i < r.returns.size(); ++i)
    std::printf("%s{\"t\": %.1f, \"delay_s\": %.3f}", i ? ", " : "", r.returns[i].t,
                r.returns[i].delay());
  std::printf("]\n  }%s\n", last ? "" : ",");
}

void print_table(const char* type, const sim::soak_report& r, const latency_check& lc) {
  std::printf(
      "\n%s: %.1f s wall for %llu IMU samples and %llu poses; RSS %.1f MiB at start, %.1f MiB "
      "after "
      "warm-up, %.1f MiB at the end; allocations after warm-up %lld; non-finite %llu; P not SPD "
      "%llu; "
      "worst block ratio %.3f (in the map %.3f); worst return delay %.2f s; latency last/first p50 "
      "imu %.2f pose %.2f, "
      "p99 imu %.2f pose %.2f: %s\n\n",
      type, r.wall_seconds, static_cast<unsigned long long>(r.imu_samples),
      static_cast<unsigned long long>(r.poses), static_cast<double>(r.rss_start) / 1048576.0,
      static_cast<double>(r.rss_warm) / 1048576.0, static_cast<double>(r.rss_end) / 1048576.0,
      r.allocations_after, static_cast<unsigned long long>(r.non_finite()),
      static_cast<unsigned long long>(r.p_bad()), r.worst_ratio(), r.worst_map_ratio(),
      r.worst_return_delay(), lc.imu_p50, lc.pose_p50, lc.imu_p99, lc.pose_p99,
      lc.pass ? "within noise" : "NOT within noise");
  std::printf(
      "| minutes | push_imu p50 / p99 / max [us] | push_pose p50 / p99 / max [us] | fused RMSE "
      "[mm] | "
      "vision RMSE [mm] | ratio | in map: fused / vision [mm], ratio | NaN | P not SPD / checks | "
      "allocations | RSS [MiB] |\n");
  std::printf("|---|---|---|---|---|---|---|---|---|---|---|\n");
  for (const auto& b : r.blocks) {
    std::printf(
        "| %.0f-%.0f | %.2f / %.2f / %.1f | %.2f / %.2f / %.1f | %.2f | %.2f | %.3f | %.2f / %.2f, "
        "%.3f | %llu | %llu / %llu | "
        "%lld | %.1f |\n",
        b.t_begin / 60.0, b.t_end / 60.0, b.imu_latency.quantile(0.5) * 1e-3,
        b.imu_latency.quantile(0.99) * 1e-3, b.imu_latency.max() * 1e-3,
        b.pose_latency.quantile(0.5) * 1e-3, b.pose_latency.quantile(0.99) * 1e-3,
        b.pose_latency.max() * 1e-3, b.fused_rmse() * 1e3, b.vision_rmse() * 1e3, b.ratio(),
        b.fused_map_rmse() * 1e3, b.vision_map_rmse() * 1e3, b.map_ratio(),
        static_cast<unsigned long long>(b.non_finite), static_cast<unsigned long long>(b.p_bad),
        static_cast<unsigned long long>(b.p_checks), b.allocations,
        static_cast<double>(b.rss_bytes) / 1048576.0);
  }
}

template <class S>
bool run(const char* type, const sim::soak_config& c, std::uint64_t seed,
         const sim::soak_options& o, sim::soak_report& out) {
  auto r = sim::run_soak<S>(c, seed, sim::soak_params<S>(c), o);
  if (!r) {
    std::fprintf(stderr, "soak %s: %s\n", type, r.error().message());
    return false;
  }
  out = std::move(*r);
  return true;
}

}  // namespace

int main(int argc, char** argv) {
  double minutes = 120.0, block_minutes = 10.0;
  std::uint64_t seed = 1;
  std::string type = "both";
  double dropout_first = -1, dropout_every = -1, visual_drift = 1.0;
  for (int i = 1; i < argc; ++i) {
    const std::string a = argv[i];
    const bool has = i + 1 < argc;
    if (a == "--minutes" && has)
      minutes = std::atof(argv[++i]);
    else if (a == "--seed" && has)
      seed = std::strtoull(argv[++i], nullptr, 10);
    else if (a == "--type" && has)
      type = argv[++i];
    else if (a == "--block-minutes" && has)
      block_minutes = std::atof(argv[++i]);
    else if (a == "--dropout-first" && has)
      dropout_first = std::atof(argv[++i]);
    else if (a == "--dropout-every" && has)
      dropout_every = std::atof(argv[++i]);
    else if (a == "--visual-drift" && has)
      visual_drift = std::atof(argv[++i]);
    else {
      std::fprintf(
          stderr,
          "usage: soak [--minutes M] [--seed S] [--type float|double|both] [--block-minutes B]\n"
          "            [--dropout-first S] [--dropout-every S] [--visual-drift K]\n");
      return 2;
    }
  }
  if (!(minutes > 0) || !(block_minutes > 0) ||
      (type != "float" && type != "double" && type != "both")) {
    std::fprintf(stderr,
                 "soak: minutes and block minutes must be > 0, type float, double or both\n");
    return 2;
  }
  sim::soak_config c = sim::soak_config::of_minutes(minutes);
  if (dropout_first >= 0) c.dropout_first = dropout_first;
  if (dropout_every > 0) c.dropout_every = dropout_every;
  if (!(visual_drift >= 0)) {
    std::fprintf(stderr, "soak: --visual-drift must be >= 0\n");
    return 2;
  }
  c.patrol.visual.scale_drift(visual_drift);
  sim::soak_options o;
  o.block_seconds = 60.0 * block_minutes;
  o.allocations = &allocations;
  sim::soak_report rf, rd;
  const bool do_f = type != "double", do_d = type != "float";
  if (do_f && !run<float>("float", c, seed, o, rf)) return 1;
  if (do_d && !run<double>("double", c, seed, o, rd)) return 1;
  std::printf(
      "{\n  \"quadnav\": \"%s\", \"minutes\": %.1f, \"seed\": %llu, \"block_minutes\": %.1f, "
      "\"visual_drift\": %.2f,\n",
      quadnav::version_string(), minutes, static_cast<unsigned long long>(seed), block_minutes,
      visual_drift);
  std::printf(
      "  \"latency_test\": \"last block over first: p50 within %.0f %%, p99 within %.0f %% "
      "(push_imu and "
      "push_pose)\",\n",
      k_p50_tolerance * 100, k_p99_tolerance * 100);
  const latency_check lf = do_f ? check_latency(rf) : latency_check{};
  const latency_check ld = do_d ? check_latency(rd) : latency_check{};
  if (do_f) print_json("float", rf, lf, !do_d);
  if (do_d) print_json("double", rd, ld, true);
  std::printf("}\n");
  if (do_f) print_table("float", rf, lf);
  if (do_d) print_table("double", rd, ld);
  const auto healthy = [](const sim::soak_report& r) {
    return r.non_finite() == 0 && r.p_bad() == 0 && r.allocations_after == 0;
  };
  return ((!do_f || healthy(rf)) && (!do_d || healthy(rd))) ? 0 : 1;
}
