#include <doctest/doctest.h>

#include <cmath>
#include <random>
#include <vector>

#include "kinematic_plant.hpp"
#include "quadnav/control/pure_pursuit.hpp"
#include "test_support.hpp"

using namespace quadnav;
using namespace quadnav::control;
using control_test::integrate;

namespace {

constexpr double k_dt = 0.05;  // the 20 Hz control period of the paper's camera rate

route straight(double length, double speed = 0.5) {
  const route_point pts[] = {{0, 0, speed}, {length, 0, speed}};
  return *route::make(span<const route_point>(pts, 2), false);
}

struct run_log {
  std::vector<pose2d> poses;
  std::vector<body_command> cmds;
  std::vector<tracking_report> reports;
  std::vector<double> true_ct;  // unsigned distance of the true pose to the route
};

run_log run(pure_pursuit& pp, pose2d start, double seconds, double noise_sigma = 0.0,
            unsigned seed = 1) {
  run_log log;
  std::mt19937 rng(seed);
  std::normal_distribution<double> n01(0.0, 1.0);
  pose2d p = start;
  const int steps = static_cast<int>(std::lround(seconds / k_dt));
  for (int k = 0; k < steps; ++k) {
    pose2d meas = p;
    meas.x += noise_sigma * n01(rng);
    meas.y += noise_sigma * n01(rng);
    body_command u;
    REQUIRE(pp.step(meas, k_dt, u).ok());
    log.poses.push_back(p);
    log.cmds.push_back(u);
    log.reports.push_back(pp.report());
    log.true_ct.push_back(pp.current_route().distance_to(p.x, p.y));
    p = integrate(p, u, k_dt);
  }
  return log;
}

double rms(const std::vector<double>& v, std::size_t from = 0) {
  double acc = 0.0;
  for (std::size_t i = from; i < v.size(); ++i) acc += v[i] * v[i];
  return std::sqrt(acc / static_cast<double>(v.size() - from));
}

double max_of(const std::vector<double>& v, std::size_t from = 0) {
  double m = 0.0;
  for (std::size_t i = from; i < v.size(); ++i) m = std::fmax(m, v[i]);
  return m;
}

bool same(const tracking_report& a, const tracking_report& b) {
  return a.progress == b.progress && a.cross_track == b.cross_track &&
         a.heading_error == b.heading_error && a.lookahead == b.lookahead &&
         a.curvature == b.curvature && a.goal_reached == b.goal_reached;
}

}  // namespace

TEST_SUITE("control/pure_pursuit") {
  TEST_CASE("converges onto a straight route from a lateral offset without overshoot") {
    pure_pursuit pp;
    REQUIRE(pp.set_route(straight(30.0)).ok());
    pose2d start;
    start.y = 0.8;
    const run_log log = run(pp, start, 30.0);
    // Signed offset of the true pose (the route is the x axis).
    double worst_overshoot = 0.0;
    for (const pose2d& p : log.poses) worst_overshoot = std::fmin(worst_overshoot, p.y);
    CHECK(worst_overshoot > -0.05);
    const std::size_t after_10s = static_cast<std::size_t>(10.0 / k_dt);
    CHECK(max_of(log.true_ct, after_10s) < 0.01);
    CHECK(log.reports[0].cross_track == doctest::Approx(0.8));
    // Forward progress: it keeps moving along the route.
    CHECK(log.poses.back().x > 10.0);
  }

  TEST_CASE("walks the 3 x 3 m square with bounded cross-track, inside every limit") {
    pure_pursuit pp;
    REQUIRE(pp.set_route(*square_route(3.0, 0.5)).ok());
    const pure_pursuit_params& prm = pp.params();
    const motion_limits& lim = prm.limits;
    const run_log log = run(pp, pose2d{}, 90.0);
    // Two laps or more at the walking speed, stopping to turn at each corner (36 s a lap:
    // 4 x (6 s walking + ramps + a quarter turn)).
    CHECK(log.reports.back().progress > 24.0);
    // Stopping at the corners, the path stays on the route up to the turn's small offsets.
    const double worst = max_of(log.true_ct);
    const double rmse = rms(log.true_ct);
    MESSAGE("square, perfect pose, corner stops: cross-track max " << worst << " m, RMSE " << rmse
                                                                   << " m");
    CHECK(worst < 2.0 * prm.corner_tolerance);
    CHECK(rmse < 0.01);
    body_command prev{};
    for (const body_command& u : log.cmds) {
      CHECK(u.vx <= lim.vx_max + 1e-12);
      CHECK(u.vx >= lim.vx_min - 1e-12);
      CHECK(std::fabs(u.vy) <= lim.vy_max + 1e-12);
      CHECK(std::fabs(u.yaw_rate) <= lim.yaw_rate_max + 1e-12);
      CHECK(std::fabs(u.vx - prev.vx) <= lim.ax_max * k_dt + 1e-12);
      CHECK(std::fabs(u.vy - prev.vy) <= lim.ay_max * k_dt + 1e-12);
      CHECK(std::fabs(u.yaw_rate - prev.yaw_rate) <= lim.yaw_acc_max * k_dt + 1e-12);
      prev = u;
    }
  }

  TEST_CASE("rounding corners (no corner stops): slows, cuts inside, leaves aligned") {
    pure_pursuit pp;
    pure_pursuit_params prm;
    prm.corner_stop_angle = 0.0;
    REQUIRE(pp.set_params(prm).ok());
    REQUIRE(pp.set_route(*square_route(3.0, 0.6)).ok());
    const run_log log = run(pp, pose2d{}, 22.0);  // a lap and some
    const double corner_x[3] = {3, 3, 0};
    const double corner_y[3] = {0, 3, 3};
    for (int c = 0; c < 3; ++c) {
      // The closest pass to the corner, and the speed there.
      std::size_t at = 0;
      double best = 1e9;
      for (std::size_t i = 0; i < log.poses.size(); ++i) {
        const double d = std::hypot(log.poses[i].x - corner_x[c], log.poses[i].y - corner_y[c]);
        if (d < best && log.reports[i].progress < 12.0) {
          best = d;
          at = i;
        }
      }
      CAPTURE(c);
      CHECK(log.cmds[at].vx < 0.8 * 0.6);  // regulated below the route speed in the turn
      // Inside of a counter-clockwise corner is left: positive signed cross-track.
      const route_projection pr = pp.current_route().project(log.poses[at]);
      CHECK(pr.cross_track > 0.0);
      // 1.5 m after the corner the heading follows the new side.
      for (std::size_t i = at; i < log.poses.size(); ++i) {
        if (log.reports[i].progress >= 3.0 * (c + 1) + 1.5) {
          CHECK(std::fabs(log.reports[i].heading_error) < 0.1);
          CHECK(std::fabs(log.reports[i].cross_track) < 0.08);
          CHECK(log.cmds[i].vx > 0.5);  // back up to speed on the straight
          break;
        }
      }
    }
  }

  TEST_CASE("rounding corners stays within the geometric bound of pure pursuit") {
    pure_pursuit pp;
    pure_pursuit_params prm;
    prm.corner_stop_angle = 0.0;
    REQUIRE(pp.set_params(prm).ok());
    REQUIRE(pp.set_route(*square_route(3.0, 0.5)).ok());
    const run_log log = run(pp, pose2d{}, 90.0);
    CHECK(log.reports.back().progress > 36.0);  // three laps: no stops
    // Cutting a 90-degree corner with look-ahead L cannot leave the route by more than about
    // L (1 - 1/sqrt 2) in pure geometry; the regulated speed shortens L at corners.
    const double geometric_bound = prm.lookahead_max * (1.0 - 1.0 / std::sqrt(2.0));
    const double worst = max_of(log.true_ct);
    MESSAGE("square, perfect pose, rounding: cross-track max " << worst << " m, RMSE "
                                                               << rms(log.true_ct) << " m");
    CHECK(worst < geometric_bound);
    CHECK(rms(log.true_ct) < 0.5 * worst);
  }

  TEST_CASE("corner stops: decelerates into each vertex, turns on the spot, walks on") {
    pure_pursuit pp;
    REQUIRE(pp.set_route(*square_route(3.0, 0.5)).ok());
    const pure_pursuit_params& prm = pp.params();
    const run_log log = run(pp, pose2d{}, 40.0);
    const double corner_x[4] = {3, 3, 0, 0};
    const double corner_y[4] = {0, 3, 3, 0};
    for (int c = 0; c < 4; ++c) {
      CAPTURE(c);
      // The robot turns in place near the vertex: every turning step is at the vertex and
      // commands no forward speed.
      int turning_steps = 0;
      for (std::size_t i = 0; i < log.poses.size(); ++i) {
        const double d = std::hypot(log.poses[i].x - corner_x[c], log.poses[i].y - corner_y[c]);
        if (log.reports[i].rotating_in_place && d < 0.1) {
          ++turning_steps;
          CHECK(log.cmds[i].vx <= log.cmds[i > 0 ? i - 1 : 0].vx + 1e-12);
          CHECK(d < prm.corner_tolerance + 0.02);
        }
      }
      CHECK(turning_steps > 5);  // a quarter turn at <= 1.5 rad/s takes > 1 s = 20 steps
    }
    // Approaching a corner the regulated speed follows the approach ramp.
    for (std::size_t i = 0; i < log.reports.size(); ++i) {
      const double dc = log.reports[i].to_corner;
      if (dc < prm.approach_distance && !log.reports[i].rotating_in_place) {
        CHECK(log.reports[i].speed_target <=
              std::fmax(0.5 * dc / prm.approach_distance, prm.approach_min_speed) + 1e-12);
      }
    }
    CHECK(log.reports.back().progress > 11.5);  // about a lap in 40 s
  }

  TEST_CASE("slows on the approach and stops at the goal of an open route") {
    pure_pursuit pp;
    REQUIRE(pp.set_route(straight(5.0, 0.8)).ok());
    const run_log log = run(pp, pose2d{}, 20.0);
    CHECK(log.reports.back().goal_reached);
    CHECK(log.cmds.back().vx == 0.0);
    CHECK(log.cmds.back().yaw_rate == 0.0);
    CHECK(std::fabs(log.poses.back().x - 5.0) < pp.params().goal_tolerance + 0.03);
    // Speed inside the approach zone never exceeds its linear ramp (plus the floor).
    const pure_pursuit_params& prm = pp.params();
    bool seen_cruise = false;
    for (std::size_t i = 0; i < log.cmds.size(); ++i) {
      const double rem = log.reports[i].remaining;
      if (log.cmds[i].vx > 0.75) seen_cruise = true;
      if (rem < prm.approach_distance && !log.reports[i].goal_reached) {
        CHECK(log.reports[i].speed_target <=
              std::fmax(0.8 * rem / prm.approach_distance, prm.approach_min_speed) + 1e-12);
      }
    }
    CHECK(seen_cruise);
  }

  TEST_CASE("a closed route with laps stops back at its start") {
    pure_pursuit pp;
    pure_pursuit_params prm;
    prm.laps = 2;
    REQUIRE(pp.set_params(prm).ok());
    REQUIRE(pp.set_route(*square_route(3.0, 0.5)).ok());
    const run_log log = run(pp, pose2d{}, 80.0);
    CHECK(log.reports.back().goal_reached);
    CHECK(log.reports.back().progress == doctest::Approx(24.0).epsilon(0.01));
    CHECK(std::hypot(log.poses.back().x, log.poses.back().y) < 0.1);
  }

  TEST_CASE("a robot at the seam of a closed loop starts its first lap, not its second") {
    pure_pursuit pp;
    pure_pursuit_params prm;
    prm.laps = 1;
    REQUIRE(pp.set_params(prm).ok());
    REQUIRE(pp.set_route(*square_route()).ok());
    pose2d start;
    start.y = 0.005;  // closer to the last side (x = 0) than to the first (y = 0)
    CHECK(pp.current_route().project(start).s > 11.9);
    const run_log log = run(pp, start, 50.0);
    CHECK(std::fabs(log.reports[0].progress) < 0.01);
    CHECK_FALSE(log.reports[0].goal_reached);
    CHECK(log.reports.back().goal_reached);
    CHECK(log.reports.back().progress == doctest::Approx(12.0).epsilon(0.01));
  }

  TEST_CASE("turns in place when the route is behind, then follows it") {
    pure_pursuit pp;
    REQUIRE(pp.set_route(*square_route()).ok());
    pose2d start;
    start.yaw = k_pi;  // facing away from the first side
    const run_log log = run(pp, start, 20.0);
    CHECK(log.reports[0].rotating_in_place);
    CHECK(log.cmds[0].vx == 0.0);
    CHECK(std::fabs(log.cmds[0].yaw_rate) > 0.0);
    CHECK(std::fabs(log.poses.back().x) + std::fabs(log.poses.back().y) > 3.0);
    CHECK(max_of(log.true_ct, log.true_ct.size() / 2) < 0.3);
  }

  TEST_CASE("the lateral side-step corrects faster and stays inside its limit") {
    auto time_to_settle = [](double gain, double& vy_peak) {
      pure_pursuit pp;
      pure_pursuit_params prm;
      prm.lateral_gain = gain;
      REQUIRE(pp.set_params(prm).ok());
      REQUIRE(pp.set_route(straight(30.0)).ok());
      pose2d start;
      start.y = 0.4;
      const run_log log = run(pp, start, 20.0);
      vy_peak = 0.0;
      for (std::size_t i = 0; i < log.cmds.size(); ++i) {
        const body_command& u = log.cmds[i];
        CHECK(std::fabs(u.vy) <= prm.limits.vy_max + 1e-12);
        vy_peak = std::fmax(vy_peak, std::fabs(u.vy));
        // The side-step always pushes towards the route (left of it: to the right, vy < 0).
        if (std::fabs(log.reports[i].cross_track) > 1e-3)
          CHECK(u.vy * log.reports[i].cross_track <= 0.0);
      }
      for (std::size_t i = 0; i < log.true_ct.size(); ++i)
        if (log.true_ct[i] < 0.05) return static_cast<double>(i) * k_dt;
      return 1e9;
    };
    double peak0 = 0.0, peak1 = 0.0;
    const double t0 = time_to_settle(0.0, peak0);
    const double t1 = time_to_settle(2.0, peak1);
    CHECK(peak0 == 0.0);
    CHECK(peak1 > 0.0);
    CHECK(t1 < t0);
  }

  TEST_CASE("pose noise of 2 cm leaves the tracking bounded") {
    pure_pursuit pp;
    REQUIRE(pp.set_route(*square_route()).ok());
    const run_log clean = run(pp, pose2d{}, 48.0);
    pp.reset();
    const run_log noisy = run(pp, pose2d{}, 48.0, 0.02, 5);
    MESSAGE("cross-track RMSE clean " << rms(clean.true_ct) << " m, noisy " << rms(noisy.true_ct));
    CHECK(rms(noisy.true_ct) < rms(clean.true_ct) + 0.03);
    CHECK(noisy.reports.back().progress > 12.0);
  }

  TEST_CASE("bad input returns a status and changes nothing") {
    pure_pursuit empty;
    body_command out;
    out.vx = 42.0;
    CHECK(empty.step(pose2d{}, k_dt, out) == errc::not_initialized);
    CHECK(out.vx == 42.0);
    CHECK(empty.set_route(route{}) == errc::empty_input);

    pure_pursuit pp, twin;
    REQUIRE(pp.set_route(*square_route()).ok());
    REQUIRE(twin.set_route(*square_route()).ok());
    pose2d p;
    p.y = 0.1;
    for (int k = 0; k < 30; ++k) {
      body_command a, b;
      REQUIRE(pp.step(p, k_dt, a).ok());
      REQUIRE(twin.step(p, k_dt, b).ok());
      p = integrate(p, a, k_dt);
    }
    const tracking_report before = pp.report();
    const body_command last = pp.last_command();
    pose2d nan_pose = p;
    nan_pose.x = std::nan("");
    CHECK(pp.step(nan_pose, k_dt, out) == errc::not_finite);
    pose2d inf_yaw = p;
    inf_yaw.yaw = INFINITY;
    CHECK(pp.step(inf_yaw, k_dt, out) == errc::not_finite);
    CHECK(pp.step(p, 0.0, out) == errc::invalid_argument);
    CHECK(pp.step(p, -0.05, out) == errc::invalid_argument);
    CHECK(pp.step(p, std::nan(""), out) == errc::invalid_argument);
    CHECK(pp.step(p, 2.0, out) == errc::time_gap);
    CHECK(out.vx == 42.0);
    CHECK(same(pp.report(), before));
    CHECK(pp.last_command().vx == last.vx);
    CHECK(pp.last_command().yaw_rate == last.yaw_rate);
    // After the refused inputs it continues exactly like a tracker that never saw them.
    body_command a, b;
    REQUIRE(pp.step(p, k_dt, a).ok());
    REQUIRE(twin.step(p, k_dt, b).ok());
    CHECK(a.vx == b.vx);
    CHECK(a.vy == b.vy);
    CHECK(a.yaw_rate == b.yaw_rate);

    pure_pursuit_params bad;
    bad.lookahead_min = -1.0;
    CHECK(pp.set_params(bad) == errc::invalid_argument);
    bad = pure_pursuit_params{};
    bad.limits.vx_max = std::nan("");
    CHECK(pp.set_params(bad) == errc::not_finite);
    bad = pure_pursuit_params{};
    bad.laps = -1;
    CHECK(pp.set_params(bad) == errc::invalid_argument);
    CHECK(pp.params().lookahead_min == pure_pursuit_params{}.lookahead_min);
  }

  TEST_CASE("a control step never allocates") {
    pure_pursuit pp;
    REQUIRE(pp.set_route(*square_route()).ok());
    pose2d p;
    quadnav_test::alloc_counter allocs;
    for (int k = 0; k < 2000; ++k) {
      body_command u;
      REQUIRE(pp.step(p, k_dt, u).ok());
      p = integrate(p, u, k_dt);
    }
    CHECK(allocs.count() == 0);
    CHECK(pp.report().progress > 12.0);
  }
}
