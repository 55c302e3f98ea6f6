// The closed loop on the simulator's Go1-like robot (sim::robot: measured trot, eq. 13 IMU) with
// the tracker fed by quadnav's error-state EKF (sim/loop/fused_localiser.hpp) against the
// vision-only pose.
#include <doctest/doctest.h>

#include <algorithm>
#include <cmath>
#include <memory>
#include <string>
#include <vector>

#include "quadnav/sim/loop/closed_loop.hpp"
#include "quadnav/sim/loop/fused_localiser.hpp"
#include "quadnav/sim/patrol.hpp"
#include "quadnav/sim/robot.hpp"
#include "test_support.hpp"

using namespace quadnav;
using namespace quadnav::control;
using namespace quadnav::sim::loop;

namespace {

/// The filter's settings for sim::robot: the simulated IMU densities and the visual model's
/// per-frame scatter (white noise plus the rms of the gait-locked vibration).
eskf_localiser_params localiser_params(const sim::visual_pose_params& vp) {
  eskf_localiser_params p;
  p.filter.imu = sim::go1_imu_noise();
  p.filter.pose_position_sigma = std::sqrt(vp.position_noise * vp.position_noise +
                                           0.5 * vp.vibration_position * vp.vibration_position);
  p.filter.pose_rotation_sigma = std::sqrt(vp.rotation_noise * vp.rotation_noise +
                                           0.5 * vp.vibration_rotation * vp.vibration_rotation);
  return p;
}

struct run {
  closed_loop_result res;
  status st;
};

template <class Localiser>
run walk(Localiser& loc, std::uint64_t seed, double seconds, const sim::visual_pose_params& vp) {
  sim::robot bot(sim::robot_params{}, seed);
  sim::visual_pose_model camera(vp, seed);
  pure_pursuit pp;
  REQUIRE(pp.set_route(*square_route(3.0, 0.5)).ok());
  closed_loop_config cfg;
  cfg.seconds = seconds;
  run r;
  r.st = run_closed_loop(bot, loc, camera, pp, cfg, r.res);
  return r;
}

}  // namespace

TEST_SUITE("control/fused_loop") {
  TEST_CASE("the fused localiser starts from a still window and tracks a perfect camera") {
    const sim::visual_pose_params vp = sim::visual_pose_params::perfect();
    auto loc = std::make_unique<eskf_localiser<>>(localiser_params(sim::visual_pose_params{}));
    const run r = walk(*loc, 3, 40.0, vp);
    REQUIRE(r.st.ok());
    CHECK(loc->stats().still_start);
    // It waits for the still window (0.5 s = 10 ticks) before giving an estimate.
    CHECK(r.res.ticks_without_estimate >= 10);
    CHECK(r.res.ticks_without_estimate <= 12);
    CHECK(loc->stats().imu_refused == 0);
    CHECK(loc->stats().poses_refused == 0);
    CHECK(loc->filter().stats().poses_rejected == 0);
    MESSAGE("perfect camera, fused: estimate error RMSE "
            << r.res.estimate_error.rmse() << " m, cross-track RMSE " << r.res.cross_track.rmse()
            << " m");
    CHECK(r.res.estimate_error.rmse() < 0.01);
    CHECK(r.res.progress > 10.0);
  }

  TEST_CASE("tracking on the fused pose beats tracking on the vision-only pose over 20 seeds") {
    const sim::visual_pose_params vp{};
    const int seeds = 20;
    int fused_better = 0;
    double sum_v = 0.0, sum_f = 0.0, sum_ev = 0.0, sum_ef = 0.0, worst_v = 0.0, worst_f = 0.0;
    std::vector<double> all_v, all_f;
    for (int seed = 101; seed < 101 + seeds; ++seed) {
      vision_localiser vis;
      auto fus = std::make_unique<eskf_localiser<>>(localiser_params(vp));
      const run rv = walk(vis, static_cast<std::uint64_t>(seed), 120.0, vp);
      const run rf = walk(*fus, static_cast<std::uint64_t>(seed), 120.0, vp);
      REQUIRE(rv.st.ok());
      REQUIRE(rf.st.ok());
      CAPTURE(seed);
      CHECK(fus->stats().imu_refused == 0);
      const double v = rv.res.cross_track.rmse(), f = rf.res.cross_track.rmse();
      sum_v += v;
      sum_f += f;
      sum_ev += rv.res.estimate_error.rmse();
      sum_ef += rf.res.estimate_error.rmse();
      worst_v = std::fmax(worst_v, rv.res.cross_track.max_abs);
      worst_f = std::fmax(worst_f, rf.res.cross_track.max_abs);
      all_v.push_back(v);
      all_f.push_back(f);
      if (f < v) ++fused_better;
      // Both walk the route: neither loses it.
      CHECK(rf.res.progress > 25.0);
    }
    std::sort(all_v.begin(), all_v.end());
    std::sort(all_f.begin(), all_f.end());
    const double med_v = 0.5 * (all_v[9] + all_v[10]), med_f = 0.5 * (all_f[9] + all_f[10]);
    MESSAGE("sim::robot, 20 seeds x 120 s: cross-track RMSE mean vision "
            << sum_v / seeds << " m, fused " << sum_f / seeds << " m; median " << med_v << " / "
            << med_f << " m; worst max " << worst_v << " / " << worst_f
            << " m; estimate error mean " << sum_ev / seeds << " / " << sum_ef / seeds
            << " m; fused better in " << fused_better << " seeds");
    CHECK(sum_f < sum_v);
    CHECK(med_f < med_v);
    CHECK(sum_ef < sum_ev);
    CHECK(fused_better >= seeds * 8 / 10);
  }

  TEST_CASE("a fused closed-loop run allocates nothing after construction") {
    const sim::visual_pose_params vp{};
    auto fus = std::make_unique<eskf_localiser<>>(localiser_params(vp));
    sim::robot bot(sim::robot_params{}, 9);
    sim::visual_pose_model camera(vp, 9);
    pure_pursuit pp;
    REQUIRE(pp.set_route(*square_route(3.0, 0.5)).ok());
    closed_loop_config cfg;
    cfg.seconds = 20.0;
    closed_loop_result res;
    quadnav_test::alloc_counter allocs;
    REQUIRE(run_closed_loop(bot, *fus, camera, pp, cfg, res).ok());
    CHECK(allocs.count() == 0);
    CHECK(res.ticks == 400);
    CHECK(fus->filter().stats().poses_accepted > 300);
  }

  TEST_CASE("bad samples and poses are counted and leave the filter unchanged") {
    const sim::visual_pose_params vp{};
    auto fus = std::make_unique<eskf_localiser<>>(localiser_params(vp));
    const run r = walk(*fus, 11, 5.0, vp);
    REQUIRE(r.st.ok());
    REQUIRE(fus->filter().initialized());
    CHECK(fus->stats().poses_refused == 0);
    const auto before = fus->filter().current();
    const std::int64_t t_now = fus->filter().time_ns();
    imu::imu_sample<double> old;
    old.t_ns = t_now - 1000000;  // 1 ms older than the newest sample
    old.accel = Eigen::Vector3d(0, 0, 9.81);
    fus->on_sample(old);
    imu::imu_sample<double> nan_sample;
    nan_sample.t_ns = t_now + 2500000;
    nan_sample.accel = Eigen::Vector3d(std::nan(""), 0, 9.81);
    fus->on_sample(nan_sample);
    CHECK(fus->stats().imu_refused == 2);
    sim::visual_pose_measurement bad;
    bad.valid = true;
    bad.t_meas = static_cast<double>(t_now) * 1e-9 - 0.01;
    bad.p = Eigen::Vector3d(std::nan(""), 0, 0);
    fus->on_visual(bad);
    sim::visual_pose_measurement ancient = bad;
    ancient.p = Eigen::Vector3d(0, 0, 0.3);
    ancient.t_meas = 1.0;  // after the start, but older than the history (0.6 s)
    fus->on_visual(ancient);
    CHECK(fus->stats().poses_refused == 2);
    CHECK(fus->stats().last_refusal == errc::too_old);
    const auto& after = fus->filter().current();
    CHECK(after.t_ns == before.t_ns);
    CHECK((after.x.p - before.x.p).norm() == 0.0);
    CHECK((after.P - before.P).norm() == 0.0);
    pose2d e;
    CHECK(fus->estimate(0.0, e));
    CHECK(std::isfinite(e.x));
  }
}
