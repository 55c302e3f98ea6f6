// control/recovery.hpp: the dead reckoning on commands and the recovery state machine, on the
// test-local kinematic plant with a scripted pose source that drops out.
#include <doctest/doctest.h>

#include <cmath>
#include <cstddef>
#include <vector>

#include "kinematic_plant.hpp"
#include "quadnav/control/pure_pursuit.hpp"
#include "quadnav/control/recovery.hpp"
#include "quadnav/control/route.hpp"
#include "test_support.hpp"

using namespace quadnav;
using namespace quadnav::control;
using control_test::integrate;

namespace {

constexpr double k_dt = 0.05;

route straight(double length, double speed = 0.5) {
  const route_point pts[] = {{0, 0, speed}, {length, 0, speed}};
  return *route::make(span<const route_point>(pts, 2), false);
}

// A pose source scripted on the TRUE pose: it drops out the first time the robot passes
// x >= lose_x (a view the VO cannot track) and comes back once the robot is `regain` metres
// from where it was lost (a new view), or never when regain < 0. Poses arrive without delay
// (the hold rule and the recovery see the same staleness either way).
struct scripted_source {
  double lose_x = 2.0;
  double regain = 0.2;
  bool lost = false, done = false;
  double lost_x = 0.0, lost_y = 0.0;
  bool available(const pose2d& truth) {
    if (!lost && !done && truth.x >= lose_x) {
      lost = true;
      lost_x = truth.x;
      lost_y = truth.y;
    }
    if (lost && regain >= 0.0 && std::hypot(truth.x - lost_x, truth.y - lost_y) >= regain) {
      lost = false;
      done = true;
    }
    return !lost;
  }
};

struct run_out {
  bool goal = false;
  double goal_time = -1.0;
  recovery_stats stats;
  std::vector<pose2d> truth;
  std::vector<recovery_state> states;
  double max_away = 0.0;        // farthest true distance from the loss point while not following
  double max_yaw_change = 0.0;  // largest |true yaw - yaw at the loss| while not following
  long long allocations = 0;
};

// The image loop's rules on the kinematic plant: vision-only estimate (the last pose, held),
// stale after 0.25 s, the guide from command_odometry. `scale`: the plant walks this share
// of each command (legs slip), so the dead reckoning is not the truth.
run_out run(const recovery_params& rp, scripted_source src, double seconds, double scale = 1.0,
            std::size_t reserve = 2000) {
  run_out o;
  o.truth.reserve(reserve);
  o.states.reserve(reserve);
  pure_pursuit pp;
  REQUIRE(pp.set_route(straight(4.0)).ok());
  recovery_controller rec;
  REQUIRE(rec.set_params(rp).ok());
  command_odometry<64> odo;
  pose2d truth{}, estimate{};
  double last_pose = -1e9;
  double loss_yaw = 0.0;
  bool was_following = true;
  const int steps = static_cast<int>(std::lround(seconds / k_dt));
  quadnav_test::alloc_counter allocs;
  for (int k = 0; k < steps; ++k) {
    const double t = k * k_dt;
    if (src.available(truth)) {
      estimate = truth;
      last_pose = t;
      odo.anchor(t, truth);
    }
    const bool stale = t - last_pose > 0.25;
    body_command u{};
    REQUIRE(pp.step(estimate, k_dt, u).ok());
    pose2d guide{};
    const bool have_guide = odo.pose_at(t, guide);
    if (!stale) rec.record_path(estimate);
    u = rec.step(t, k_dt, stale, have_guide, guide, pp.report().carrot_x, pp.report().carrot_y, u);
    if (rec.state() != recovery_state::following) {
      if (was_following) loss_yaw = truth.yaw;
      o.max_away = std::fmax(o.max_away, std::hypot(truth.x - src.lost_x, truth.y - src.lost_y));
      o.max_yaw_change = std::fmax(o.max_yaw_change, std::fabs(wrap_angle(truth.yaw - loss_yaw)));
    }
    was_following = rec.state() == recovery_state::following;
    o.truth.push_back(truth);
    o.states.push_back(rec.state());
    if (pp.report().goal_reached) {
      o.goal = true;
      o.goal_time = t;
      break;
    }
    odo.push_command(t, u);
    body_command walked = u;
    walked.vx *= scale;
    walked.vy *= scale;
    walked.yaw_rate *= scale;
    truth = integrate(truth, walked, k_dt);
  }
  o.allocations = allocs.count();
  o.stats = rec.stats();
  return o;
}

}  // namespace

TEST_SUITE("control_recovery") {
  TEST_CASE("command_odometry integrates the commands since the anchor, across the ring") {
    // Reference: the kinematic plant stepped from the anchor under the same commands.
    command_odometry<8> odo;
    pose2d ref{1.0, -0.5, 0.3};
    const double t_anchor = 0.02;  // inside the first command's period
    odo.anchor(t_anchor, ref);
    pose2d check = ref;
    for (int k = 0; k < 40; ++k) {  // 40 commands through a ring of 8: folding is exercised
      const double t = k * k_dt;
      body_command u{0.3 + 0.01 * k, 0.05 * std::sin(0.3 * k), 0.4 * std::cos(0.2 * k)};
      odo.push_command(t, u);
      const double from = std::fmax(t, t_anchor);
      check = integrate(check, u, t + k_dt - from);
      pose2d got{};
      REQUIRE(odo.pose_at(t + k_dt, got));
      CHECK(got.x == doctest::Approx(check.x).epsilon(1e-12));
      CHECK(got.y == doctest::Approx(check.y).epsilon(1e-12));
      CHECK(wrap_angle(got.yaw - check.yaw) == doctest::Approx(0.0).epsilon(1e-12));
    }
    // Part of the newest command's period.
    pose2d half{};
    REQUIRE(odo.pose_at(39 * k_dt + 0.5 * k_dt, half));
    CHECK(std::hypot(half.x - check.x, half.y - check.y) > 1e-3);
    // A new anchor restarts from it; no anchor, no pose; non-finite input is ignored.
    command_odometry<8> none;
    pose2d p{};
    CHECK_FALSE(none.pose_at(1.0, p));
    none.anchor(std::nan(""), ref);
    CHECK_FALSE(none.has_anchor());
    odo.anchor(10.0, pose2d{0, 0, 0});
    REQUIRE(odo.pose_at(10.0, p));
    CHECK(p.x == 0.0);
    CHECK(p.y == 0.0);
  }

  TEST_CASE("a robot lost until it gets a new view: holding alone stands, recovery completes") {
    scripted_source src;  // lost at x = 2 until 0.2 m away from there
    recovery_params off;
    off.enabled = false;
    const run_out hold = run(off, src, 40.0);
    CHECK_FALSE(hold.goal);
    CHECK(hold.stats.recoveries == 0);
    CHECK(hold.stats.losses == 1);
    // It stands: the last 20 s of truth do not move.
    const pose2d end = hold.truth.back();
    const pose2d mid = hold.truth[hold.truth.size() - 400];
    CHECK(std::hypot(end.x - mid.x, end.y - mid.y) < 1e-9);

    const run_out rec = run(recovery_params{}, src, 40.0);
    REQUIRE(rec.goal);
    CHECK(rec.stats.losses == 1);
    CHECK(rec.stats.recoveries == 1);
    CHECK(rec.stats.recovered == 1);
    CHECK(rec.stats.backed_distance > 0.2);
    // Bounded: it walked at most about back_distance from the loss point (it is lost for the
    // hold rule's 0.25 s while still walking on: 0.125 m at 0.5 m/s, plus the stop).
    CHECK(rec.max_away < recovery_params{}.back_distance + 0.25);
    // Lost: the hold rule's delay + hold_seconds + the backing to 0.2 m at 0.15 m/s, roughly.
    CHECK(rec.stats.lost_seconds > 0.5);
    CHECK(rec.stats.lost_seconds < 5.0);
    // The states went through holding and backing before following again.
    bool saw_hold = false, saw_back = false;
    for (recovery_state s : rec.states) {
      saw_hold = saw_hold || s == recovery_state::holding;
      saw_back = saw_back || s == recovery_state::backing;
    }
    CHECK(saw_hold);
    CHECK(saw_back);
  }

  TEST_CASE("with slipping legs the dead reckoning still brings the view back") {
    scripted_source src;
    src.regain = 0.25;
    const run_out rec = run(recovery_params{}, src, 40.0, 0.8);
    CHECK(rec.goal);
    CHECK(rec.stats.recovered == 1);
  }

  TEST_CASE("a source that never returns: bounded attempts, then the robot stands") {
    scripted_source src;
    src.regain = -1.0;
    recovery_params rp;
    const run_out o = run(rp, src, 60.0);
    CHECK_FALSE(o.goal);
    CHECK(o.stats.recoveries == rp.max_attempts);
    CHECK(o.stats.recovered == 0);
    // Each attempt backs at most back_distance (+ the hold rule's run-on): bounded.
    CHECK(o.max_away < static_cast<double>(rp.max_attempts) * rp.back_distance + 0.3);
    // Each attempt turns at most max_turn (here the carrot is straight ahead: little turn).
    CHECK(o.max_yaw_change <= static_cast<double>(rp.max_attempts) * rp.max_turn + 1e-9);
    const pose2d end = o.truth.back();
    const pose2d before = o.truth[o.truth.size() - 200];
    CHECK(std::hypot(end.x - before.x, end.y - before.y) < 1e-9);
    CHECK(o.states.back() == recovery_state::holding);
  }

  TEST_CASE("deterministic and allocation-free") {
    scripted_source src;
    const run_out a = run(recovery_params{}, src, 30.0);
    const run_out b = run(recovery_params{}, src, 30.0);
    REQUIRE(a.truth.size() == b.truth.size());
    for (std::size_t i = 0; i < a.truth.size(); ++i) {
      CHECK(a.truth[i].x == b.truth[i].x);
      CHECK(a.truth[i].y == b.truth[i].y);
      CHECK(a.truth[i].yaw == b.truth[i].yaw);
    }
    CHECK(a.allocations == 0);  // vectors reserved before the loop
  }

  TEST_CASE("backing follows the recorded path; turning goes towards the carrot, bounded") {
    recovery_controller rec;
    recovery_params rp;
    rp.hold_seconds = 0.0;
    REQUIRE(rec.set_params(rp).ok());
    // The robot came up along +y to the origin, then turned in place to face +x.
    for (int i = 0; i <= 10; ++i) rec.record_path(pose2d{0.0, -1.0 + 0.1 * i, k_pi / 2});
    CHECK(rec.path_points() == 11);
    rec.record_path(pose2d{0.0, 0.01, 0.0});  // closer than path_spacing: skipped
    CHECK(rec.path_points() == 11);
    const pose2d here{0.0, 0.0, 0.0};
    const body_command go{0.4, 0.0, 0.0};
    body_command u = rec.step(0.0, k_dt, false, true, here, 1.0, 1.0, go);
    CHECK(u.vx == go.vx);  // fresh: the tracker's command passes through
    u = rec.step(0.05, k_dt, true, true, here, 1.0, 1.0, go);  // stale: hold, then back at once
    CHECK(rec.state() == recovery_state::backing);
    // Back along the path: world -y, which is body -y when facing +x; no turning.
    CHECK(u.vx == doctest::Approx(0.0).epsilon(1e-9));
    CHECK(u.vy == doctest::Approx(-rp.back_speed));
    CHECK(u.yaw_rate == 0.0);
    // Moved back_distance: turning towards the carrot (1, 1) from (0, -0.35): positive, and
    // bounded by max_turn (atan2(1.35, 1) = 0.93 rad > 0.8).
    pose2d moved{0.0, -rp.back_distance, 0.0};
    u = rec.step(2.0, k_dt, true, true, moved, 1.0, 1.0, go);
    CHECK(rec.state() == recovery_state::turning);
    CHECK(u.yaw_rate == doctest::Approx(rp.turn_rate));
    double yaw = 0.0, t = 2.0;
    int ticks = 0;
    while (rec.state() == recovery_state::turning && ticks < 200) {
      yaw += u.yaw_rate * k_dt;
      t += k_dt;
      u = rec.step(t, k_dt, true, true, pose2d{0.0, -rp.back_distance, yaw}, 1.0, 1.0, go);
      ++ticks;
    }
    CHECK(rec.state() == recovery_state::holding);
    CHECK(yaw >= rp.max_turn - 1e-9);
    CHECK(yaw <= rp.max_turn + rp.turn_rate * k_dt + 1e-9);
    CHECK(rec.stats().turned_angle == doctest::Approx(yaw));
    // A fresh pose ends the episode as recovered.
    u = rec.step(t + k_dt, k_dt, false, true, pose2d{}, 1.0, 1.0, go);
    CHECK(rec.state() == recovery_state::following);
    CHECK(rec.stats().recovered == 1);
    CHECK(rec.stats().recoveries == 1);
  }

  TEST_CASE("without a guide pose the robot only holds; bad settings are refused") {
    recovery_controller rec;
    recovery_params rp;
    rp.hold_seconds = 0.0;
    REQUIRE(rec.set_params(rp).ok());
    const body_command go{0.4, 0.1, 0.2};
    for (int k = 0; k < 40; ++k) {
      const body_command u = rec.step(k * k_dt, k_dt, true, false, pose2d{}, 1.0, 0.0, go);
      CHECK(u.vx == 0.0);
      CHECK(u.vy == 0.0);
      CHECK(u.yaw_rate == 0.0);
    }
    CHECK(rec.stats().recoveries == 0);
    // A non-finite guide counts as none.
    const body_command u =
        rec.step(3.0, k_dt, true, true, pose2d{std::nan(""), 0.0, 0.0}, 1.0, 0.0, go);
    CHECK(u.vx == 0.0);
    CHECK(rec.stats().recoveries == 0);

    recovery_params bad = rp;
    bad.back_speed = 0.0;
    CHECK(rec.set_params(bad) == errc::invalid_argument);
    bad = rp;
    bad.max_turn = 4.0;
    CHECK(rec.set_params(bad) == errc::invalid_argument);
    bad = rp;
    bad.hold_seconds = std::nan("");
    CHECK(rec.set_params(bad) == errc::invalid_argument);
    bad = rp;
    bad.timeout_factor = 0.5;
    CHECK(rec.set_params(bad) == errc::invalid_argument);
    CHECK(rec.params().back_speed == rp.back_speed);  // unchanged
  }
}
