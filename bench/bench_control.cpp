// Path tracking: ns per regulated pure-pursuit step, against a naive tracker in the same binary
// that does what a first implementation usually does: it projects the pose onto every segment
// of the route and scans the whole route for the look-ahead circle's intersections, every step.
//
// Routes: the paper's 3 x 3 m square (4 segments) and a 5 m-radius circle of 128 segments (the
// route capacity), to show how the cost scales with the route. The robot is driven along the
// route by its own commands (a kinematic omni model), so both trackers see realistic poses.
// `bm_pair_*` times both trackers on the same pose sequence in one run and reports
// `naive_over_fast` (how many times slower the naive tracker is).
#include <benchmark/benchmark.h>

#include <chrono>
#include <cmath>
#include <vector>

#include "quadnav/control/pure_pursuit.hpp"

using namespace quadnav;
using namespace quadnav::control;

namespace {

constexpr double k_dt = 0.05;

route make_route(int which) {
  if (which == 0) return *square_route(3.0, 0.5);
  std::vector<route_point> pts(route::k_max_points);
  for (std::size_t i = 0; i < pts.size(); ++i) {
    const double a = 2.0 * k_pi * static_cast<double>(i) / static_cast<double>(pts.size());
    pts[i] = {5.0 * std::cos(a), 5.0 * std::sin(a), 0.6};
  }
  return *route::make(span<const route_point>(pts.data(), pts.size()), true);
}

pose2d integrate(const pose2d& p, const body_command& u, double dt) {
  const double mid = p.yaw + 0.5 * u.yaw_rate * dt;
  pose2d q;
  q.x = p.x + (std::cos(mid) * u.vx - std::sin(mid) * u.vy) * dt;
  q.y = p.y + (std::sin(mid) * u.vx + std::cos(mid) * u.vy) * dt;
  q.yaw = wrap_angle(p.yaw + u.yaw_rate * dt);
  return q;
}

/// The poses of 60 s of tracking (recorded once, replayed by every benchmark).
std::vector<pose2d> record_poses(const route& r) {
  pure_pursuit pp;
  static_cast<void>(pp.set_route(r));
  pose2d p;
  p.x = r.segment(0).x0;
  p.y = r.segment(0).y0 + 0.05;
  p.yaw = r.segment(0).heading;
  std::vector<pose2d> out;
  for (int k = 0; k < 1200; ++k) {
    out.push_back(p);
    body_command u;
    static_cast<void>(pp.step(p, k_dt, u));
    p = integrate(p, u, k_dt);
  }
  return out;
}

/// The naive tracker: global projection and a whole-route carrot scan each step, then the same
/// regulation and limits (reusing pure_pursuit's parameters). Allocation-free too: only the
/// search strategy differs.
class naive_pursuit {
 public:
  explicit naive_pursuit(const route& r) : route_(r) {}

  body_command step(const pose2d& pose, double dt) {
    const route_projection proj = route_.project(pose);
    const double look = std::fmin(
        std::fmax(std::fabs(last_.vx) * p_.lookahead_time, p_.lookahead_min), p_.lookahead_max);
    // Every intersection of the circle with every segment; keep the one least far ahead.
    double best_ahead = 1e300, cx = 0.0, cy = 0.0;
    for (std::size_t i = 0; i < route_.segment_count(); ++i) {
      const route_segment& g = route_.segment(i);
      const double fx = g.x0 - pose.x, fy = g.y0 - pose.y;
      const double fu = fx * g.ux + fy * g.uy;
      const double disc = fu * fu - (fx * fx + fy * fy) + look * look;
      if (disc < 0.0) continue;
      const double roots[2] = {-fu - std::sqrt(disc), -fu + std::sqrt(disc)};
      for (double t : roots) {
        if (t < 0.0 || t > g.length) continue;
        double ahead = g.s0 + t - proj.s;
        if (route_.closed() && ahead < 0.0) ahead += route_.length();
        if (ahead >= 0.0 && ahead < best_ahead) {
          best_ahead = ahead;
          cx = g.x0 + g.ux * t;
          cy = g.y0 + g.uy * t;
        }
      }
    }
    if (best_ahead > 1e299) {
      const route_sample q = route_.sample(proj.s + look);
      cx = q.x;
      cy = q.y;
    }
    const double c = std::cos(pose.yaw), s = std::sin(pose.yaw);
    const double bx = c * (cx - pose.x) + s * (cy - pose.y);
    const double by = -s * (cx - pose.x) + c * (cy - pose.y);
    const double d2 = bx * bx + by * by;
    const double kappa = d2 > 1e-12 ? 2.0 * by / d2 : 0.0;
    double v = std::fmin(route_.sample(proj.s).speed, p_.limits.vx_max);
    if (std::fabs(kappa) * p_.regulate_min_radius > 1.0)
      v /= std::fabs(kappa) * p_.regulate_min_radius;
    v = std::fmax(v, p_.min_speed);
    body_command u;
    u.vx = v;
    u.yaw_rate = v * kappa;
    if (std::fabs(u.yaw_rate) > p_.limits.yaw_rate_max) {
      u.vx = p_.limits.yaw_rate_max / std::fabs(kappa);
      u.yaw_rate = kappa > 0 ? p_.limits.yaw_rate_max : -p_.limits.yaw_rate_max;
    }
    const double ax = p_.limits.ax_max * dt, aw = p_.limits.yaw_acc_max * dt;
    u.vx = last_.vx + std::fmin(std::fmax(u.vx - last_.vx, -ax), ax);
    u.yaw_rate = last_.yaw_rate + std::fmin(std::fmax(u.yaw_rate - last_.yaw_rate, -aw), aw);
    last_ = u;
    return u;
  }

 private:
  route route_;
  pure_pursuit_params p_{};
  body_command last_{};
};

void bm_pure_pursuit(benchmark::State& state) {
  const route r = make_route(static_cast<int>(state.range(0)));
  const std::vector<pose2d> poses = record_poses(r);
  pure_pursuit pp;
  static_cast<void>(pp.set_route(r));
  std::size_t k = 0;
  for (auto _ : state) {
    body_command u;
    benchmark::DoNotOptimize(pp.step(poses[k], k_dt, u));
    benchmark::DoNotOptimize(u);
    if (++k == poses.size()) k = 0;
  }
  state.counters["segments"] = static_cast<double>(r.segment_count());
}

void bm_naive_pursuit(benchmark::State& state) {
  const route r = make_route(static_cast<int>(state.range(0)));
  const std::vector<pose2d> poses = record_poses(r);
  naive_pursuit np(r);
  std::size_t k = 0;
  for (auto _ : state) {
    benchmark::DoNotOptimize(np.step(poses[k], k_dt));
    if (++k == poses.size()) k = 0;
  }
  state.counters["segments"] = static_cast<double>(r.segment_count());
}

/// Both trackers over the same 1200 poses in each iteration; the ratio as a counter.
void bm_pair(benchmark::State& state) {
  const route r = make_route(static_cast<int>(state.range(0)));
  const std::vector<pose2d> poses = record_poses(r);
  double fast_ns = 0.0, naive_ns = 0.0, steps = 0.0;
  using clock = std::chrono::steady_clock;
  for (auto _ : state) {
    pure_pursuit pp;
    static_cast<void>(pp.set_route(r));
    naive_pursuit np(r);
    const auto t0 = clock::now();
    for (const pose2d& p : poses) {
      body_command u;
      benchmark::DoNotOptimize(pp.step(p, k_dt, u));
      benchmark::DoNotOptimize(u);
    }
    const auto t1 = clock::now();
    for (const pose2d& p : poses) benchmark::DoNotOptimize(np.step(p, k_dt));
    const auto t2 = clock::now();
    fast_ns += std::chrono::duration<double, std::nano>(t1 - t0).count();
    naive_ns += std::chrono::duration<double, std::nano>(t2 - t1).count();
    steps += static_cast<double>(poses.size());
  }
  state.counters["fast_ns_per_step"] = fast_ns / steps;
  state.counters["naive_ns_per_step"] = naive_ns / steps;
  state.counters["naive_over_fast"] = naive_ns / fast_ns;
  state.counters["segments"] = static_cast<double>(r.segment_count());
}

}  // namespace

// Argument: 0 = the 3 x 3 m square (4 segments), 1 = a 128-segment circle.
BENCHMARK(bm_pure_pursuit)->Arg(0)->Arg(1);
BENCHMARK(bm_naive_pursuit)->Arg(0)->Arg(1);
BENCHMARK(bm_pair)->Arg(0)->Arg(1)->Unit(benchmark::kMicrosecond);

BENCHMARK_MAIN();
