#include <doctest/doctest.h>

#include <algorithm>
#include <cmath>
#include <vector>

#include "quadnav/sim/loop/closed_loop.hpp"
#include "quadnav/sim/loop/loop_models.hpp"
#include "quadnav/sim/robot.hpp"
#include "test_support.hpp"

using namespace quadnav;
using namespace quadnav::control;
using namespace quadnav::sim::loop;

namespace {

struct outcome {
  closed_loop_result res;
  status st;
};

template <class Localiser>
outcome walk_square(Localiser& loc, std::uint64_t seed, double seconds,
                    const sim::visual_pose_params& vp = sim::visual_pose_params{}) {
  planar_walker robot(planar_walker_params{}, pose2d{}, seed);
  sim::visual_pose_model camera(vp, seed);
  pure_pursuit pp;
  REQUIRE(pp.set_route(*square_route(3.0, 0.5)).ok());
  closed_loop_config cfg;
  cfg.seconds = seconds;
  outcome o;
  o.st = run_closed_loop(robot, loc, camera, pp, cfg, o.res);
  return o;
}

}  // namespace

TEST_SUITE("control/closed_loop") {
  TEST_CASE("with a perfect camera the loop tracks like the kinematic tests") {
    vision_localiser loc;
    const outcome o = walk_square(loc, 3, 60.0, sim::visual_pose_params::perfect());
    REQUIRE(o.st.ok());
    CHECK(o.res.ticks == 1200);
    CHECK(o.res.tracker_refusals == 0);
    // The perfect camera has zero latency: the first frame is there at once.
    CHECK(o.res.ticks_without_estimate == 0);
    CHECK(o.res.progress > 18.0);  // 1.5 laps a minute, stopping to turn at the corners
    // The true pose sways about 6 mm, so the estimate error is the sway, not zero.
    CHECK(o.res.estimate_error.rmse() < 1e-9);
    MESSAGE("perfect camera: cross-track RMSE " << o.res.cross_track.rmse() << " m, max "
                                                << o.res.cross_track.max_abs << " m");
    CHECK(o.res.cross_track.max_abs < 0.05);  // the sway (6 mm) and the turn offsets
    CHECK(o.res.cross_track.rmse() < 0.02);
  }

  TEST_CASE("latency: the vision-only tracker waits for the first pose to arrive") {
    vision_localiser loc;
    const outcome o = walk_square(loc, 4, 5.0);
    REQUIRE(o.st.ok());
    CHECK(o.res.ticks_without_estimate >= 1);  // 60 ms latency > one 50 ms tick
    CHECK(o.res.visual_received > 80);
  }

  TEST_CASE("tracking on the fused pose beats tracking on the vision-only pose over 20 seeds") {
    double sum_v = 0.0, sum_f = 0.0, worst_v = 0.0, worst_f = 0.0;
    std::vector<double> all_v, all_f;
    int fused_better = 0;
    const int seeds = 20;
    for (int seed = 1; seed <= seeds; ++seed) {
      vision_localiser vis;
      planar_fusion fus;
      const outcome ov = walk_square(vis, static_cast<std::uint64_t>(seed), 60.0);
      const outcome of = walk_square(fus, static_cast<std::uint64_t>(seed), 60.0);
      REQUIRE(ov.st.ok());
      REQUIRE(of.st.ok());
      const double v = ov.res.cross_track.rmse();
      const double f = of.res.cross_track.rmse();
      sum_v += v;
      sum_f += f;
      if (f < v) ++fused_better;
      all_v.push_back(v);
      all_f.push_back(f);
      worst_v = std::fmax(worst_v, ov.res.cross_track.max_abs);
      worst_f = std::fmax(worst_f, of.res.cross_track.max_abs);
      CAPTURE(seed);
      CHECK(of.res.estimate_error.rmse() < ov.res.estimate_error.rmse());
    }
    MESSAGE("cross-track RMSE over " << seeds << " seeds: vision " << sum_v / seeds << " m, fused "
                                     << sum_f / seeds << " m; fused better in " << fused_better
                                     << " seeds");
    std::sort(all_v.begin(), all_v.end());
    std::sort(all_f.begin(), all_f.end());
    const double med_v = 0.5 * (all_v[9] + all_v[10]);
    const double med_f = 0.5 * (all_f[9] + all_f[10]);
    MESSAGE("median vision " << med_v << " m, fused " << med_f << " m; worst max vision " << worst_v
                             << " m, fused " << worst_f << " m");
    // The mean (the target), the median and the worst case all favour the fused pose,
    // and so do most seeds one by one. (With corner stops off, pure pursuit's corner cutting
    // dominates the cross-track error and the camera's latency, which delays the turns,
    // partly cancels it: see docs/control.md.)
    CHECK(sum_f < sum_v);
    CHECK(med_f < med_v);
    CHECK(worst_f < worst_v);
    CHECK(fused_better >= seeds * 8 / 10);
  }

  TEST_CASE("the simulator's Go1-like robot (trot, eq. 13 IMU) closes the same loop") {
    sim::robot bot(sim::robot_params{}, 7);
    sim::visual_pose_model camera(sim::visual_pose_params::perfect(), 7);
    pure_pursuit pp;
    REQUIRE(pp.set_route(*square_route(3.0, 0.5)).ok());
    vision_localiser loc;
    closed_loop_config cfg;
    cfg.seconds = 45.0;
    closed_loop_result res;
    quadnav_test::alloc_counter allocs;
    REQUIRE(run_closed_loop(bot, loc, camera, pp, cfg, res).ok());
    CHECK(allocs.count() == 0);
    MESSAGE("sim::robot, perfect camera: cross-track RMSE " << res.cross_track.rmse() << " m, max "
                                                            << res.cross_track.max_abs << " m, "
                                                            << res.progress << " m walked");
    CHECK(res.progress > 12.0);  // a lap in 45 s
    CHECK(res.cross_track.max_abs < 0.06);
    // With the default camera model the vision-only loop still completes.
    sim::robot bot2(sim::robot_params{}, 8);
    sim::visual_pose_model camera2(sim::visual_pose_params{}, 8);
    vision_localiser loc2;
    pure_pursuit pp2;
    REQUIRE(pp2.set_route(*square_route(3.0, 0.5)).ok());
    REQUIRE(run_closed_loop(bot2, loc2, camera2, pp2, cfg, res).ok());
    CHECK(res.progress > 10.0);
  }

  TEST_CASE("a closed-loop run allocates nothing") {
    planar_walker robot(planar_walker_params{}, pose2d{}, 9);
    sim::visual_pose_model camera(sim::visual_pose_params{}, 9);
    pure_pursuit pp;
    REQUIRE(pp.set_route(*square_route()).ok());
    planar_fusion fus;
    closed_loop_config cfg;
    cfg.seconds = 20.0;
    closed_loop_result res;
    quadnav_test::alloc_counter allocs;
    REQUIRE(run_closed_loop(robot, fus, camera, pp, cfg, res).ok());
    CHECK(allocs.count() == 0);
    CHECK(res.ticks == 400);
  }

  TEST_CASE("bad set-ups are refused") {
    planar_walker robot(planar_walker_params{}, pose2d{}, 1);
    sim::visual_pose_model camera(sim::visual_pose_params{}, 1);
    vision_localiser loc;
    pure_pursuit no_route;
    closed_loop_result res;
    CHECK(run_closed_loop(robot, loc, camera, no_route, closed_loop_config{}, res) ==
          errc::not_initialized);
    pure_pursuit pp;
    REQUIRE(pp.set_route(*square_route()).ok());
    closed_loop_config bad;
    bad.rate_hz = 0.0;
    CHECK(run_closed_loop(robot, loc, camera, pp, bad, res) == errc::invalid_argument);
    struct null_sink {
      void on_sample(const odometry_sample&) noexcept {}
    } sink;
    body_command nan_cmd;
    nan_cmd.vx = std::nan("");
    CHECK(robot.advance(nan_cmd, 0.05, sink) == errc::not_finite);
    CHECK(robot.advance(body_command{}, 0.0, sink) == errc::invalid_argument);
    CHECK(robot.time() == 0.0);
  }

  TEST_CASE("the planar filter absorbs latency: its error is below the camera's lag") {
    // Straight walking at 0.5 m/s with 60 ms of latency: holding the last visual pose lags
    // 3 cm behind; the filter re-propagates the delayed pose to now.
    sim::visual_pose_params vp = sim::visual_pose_params::perfect();
    vp.latency = 0.06;
    vp.latency_min = 0.02;
    vp.position_noise = 0.003;
    vision_localiser vis;
    planar_fusion fus;
    const outcome ov = walk_square(vis, 5, 30.0, vp);
    const outcome of = walk_square(fus, 5, 30.0, vp);
    REQUIRE(ov.st.ok());
    REQUIRE(of.st.ok());
    MESSAGE("estimate error RMSE: vision " << ov.res.estimate_error.rmse() << " m, fused "
                                           << of.res.estimate_error.rmse() << " m");
    CHECK(ov.res.estimate_error.rmse() > 0.02);
    CHECK(of.res.estimate_error.rmse() < 0.5 * ov.res.estimate_error.rmse());
  }
}
