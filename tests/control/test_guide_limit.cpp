// sim/loop/image_loop.hpp: the staleness limit of the fused guide pose. When vision
// is gone, eskf_localiser coasts on the IMU and its position covariance grows; beyond
// image_loop_config::max_guide_sigma the robot must stop walking on that pose (no following,
// no backing or turning) and hold, and it must walk on once vision returns. The loop runs on
// sim::robot with the real fused localiser; the pose source is scripted (no rendering): the
// true pose with a small covariance, absent over a chosen span of exposure times.
#pragma GCC diagnostic ignored \
    "-Wmaybe-uninitialized"  // GCC 12 false positive in AVX-512 intrinsics (Eigen)
#include <doctest/doctest.h>

#include <cmath>
#include <cstdint>
#include <limits>
#include <memory>
#include <optional>

#include "quadnav/sim/loop/fused_localiser.hpp"
#include "quadnav/sim/loop/image_loop.hpp"
#include "quadnav/control/route.hpp"
#include "quadnav/sim/robot.hpp"
#include "test_support.hpp"

using namespace quadnav;
using namespace quadnav::control;
using namespace quadnav::sim::loop;

namespace {

/// A pose source for run_image_loop without images: the true body pose at the exposure
/// midpoint with a 3 mm / 3 mrad covariance, or a lost frame while the midpoint is in
/// [lose_at, regain_at). No allocation.
struct scripted_source {
  double lose_at = 3.0;
  double regain_at = std::numeric_limits<double>::infinity();
  status init_status() const noexcept { return status::success(); }
  void set_start(const Eigen::Isometry3d&) noexcept {}
  double focal_px() const noexcept { return 229.0; }
  double exposure_time(double) const noexcept { return 0.004; }
  template <class PoseFn>
  status measure(const PoseFn& world_T_body, double t_end, double light, std::uint64_t /*frame*/,
                 double latency, const Eigen::Isometry3d* /*pred*/,
                 image_measurement& out) noexcept {
    const double t_mid = t_end - 0.5 * exposure_time(light);
    image_measurement m;
    m.light = light;
    m.pose.t_meas = t_mid;
    m.pose.t_arrival = t_mid + latency;
    const bool lost = t_mid >= lose_at && t_mid < regain_at;
    m.state = lost ? vo::tracking_state::lost : vo::tracking_state::tracking;
    m.pose.valid = !lost;
    if (!lost) {
      const Eigen::Isometry3d T = world_T_body(t_mid);
      m.pose.p = T.translation();
      m.pose.q = Eigen::Quaterniond(T.linear()).normalized();
      m.covariance = 9e-6 * Eigen::Matrix<double, 6, 6>::Identity();
    }
    out = m;
    return status::success();
  }
};

struct forward {
  eskf_localiser<>* loc;
  template <class Sample>
  void on_sample(const Sample& x) noexcept {
    loc->on_sample(x);
  }
};

route straight(double length) {
  const route_point pts[] = {{0, 0, 0.5}, {length, 0, 0.5}};
  return *route::make(span<const route_point>(pts, 2), false);
}

eskf_localiser_params fused_params(const sim::robot_params& rp) {
  eskf_localiser_params lp;
  lp.filter.imu = rp.imu_noise;
  lp.filter.gravity = rp.gravity;
  return lp;
}

struct guided_run {
  image_loop_result res;
  status st;
  double walked_untrusted = 0.0;  // true path length over ticks whose guide sigma > the bound (m)
  double first_untrusted = -1.0;  // time the sigma first passed the bound (s)
  double moved_after = 0.0;       // farthest truth from where it was 1 s after that (m)
  double sigma_at_end = 0.0;
  double sigma_max = 0.0;
  long long allocations = -1;  // after 0.5 s
};

/// Walks an 8-m straight route with the fused localiser; `limit` is max_guide_sigma (none:
/// image_loop_config's default). The walked distance is measured on the truth for the ticks
/// at which the filter's horizontal sigma exceeded `bound` (whatever the loop's setting).
guided_run walk(std::uint64_t seed, std::optional<double> limit, double bound, scripted_source src,
                double seconds = 20.0) {
  guided_run o;
  sim::robot_params rp;
  sim::robot bot(rp, seed);
  auto loc = std::make_unique<eskf_localiser<>>(fused_params(rp));
  pure_pursuit pp;
  REQUIRE(pp.set_route(straight(8.0)).ok());
  image_loop_config cfg;
  cfg.seconds = seconds;
  if (limit) cfg.max_guide_sigma = *limit;
  std::optional<quadnav_test::alloc_counter> counter;
  bool have_prev = false;
  pose2d prev{}, settled{};
  bool settled_set = false;
  const eskf_localiser<>* lp = loc.get();
  auto observer = [&](const image_loop_tick& t) {
    if (!counter && t.loop.t >= 0.5) counter.emplace();
    double s = 0.0;
    const bool have = lp->horizontal_sigma(s);
    if (have) o.sigma_max = std::fmax(o.sigma_max, s);
    // The walk from the previous tick to this one happened under the previous tick's command,
    // chosen on the previous tick's guide; attribute it to that guide's sigma.
    if (have_prev)
      o.walked_untrusted += std::hypot(t.loop.truth.x - prev.x, t.loop.truth.y - prev.y);
    have_prev = have && s > bound;
    prev = t.loop.truth;
    if (have && s > bound && o.first_untrusted < 0.0) o.first_untrusted = t.loop.t;
    // Settled 1 s after the guide went past the bound: how far does the robot walk from there
    // while vision is still gone?
    if (o.first_untrusted >= 0.0 && t.loop.t < src.regain_at) {
      if (!settled_set && t.loop.t >= o.first_untrusted + 1.0) {
        settled = t.loop.truth;
        settled_set = true;
      }
      if (settled_set)
        o.moved_after = std::fmax(
            o.moved_after, std::hypot(t.loop.truth.x - settled.x, t.loop.truth.y - settled.y));
    }
  };
  o.st = run_image_loop(bot, *loc, src, pp, cfg, o.res, observer);
  if (counter) o.allocations = counter->count();
  static_cast<void>(loc->horizontal_sigma(o.sigma_at_end));
  return o;
}

}  // namespace

TEST_SUITE("control_guide_limit") {
  TEST_CASE("horizontal_sigma: none before the start, the prior right after it") {
    sim::robot_params rp;
    eskf_localiser_params lp = fused_params(rp);
    auto loc = std::make_unique<eskf_localiser<>>(lp);
    double s = -1.0;
    CHECK_FALSE(loc->horizontal_sigma(s));
    CHECK(s == -1.0);
    // Start it: a still window of IMU samples, then a pose.
    sim::robot bot(rp, 3);
    forward sink{loc.get()};
    for (int k = 0; k < 12; ++k) REQUIRE(bot.advance(body_command{}, 0.05, sink).ok());
    sim::visual_pose_measurement m;
    const metrics::stamped_pose tr = bot.truth();
    m.t_meas = m.t_arrival = tr.t;
    m.p = tr.p;
    m.q = tr.q;
    m.valid = true;
    loc->on_visual(m);
    REQUIRE(loc->horizontal_sigma(s));
    // The filter starts with an isotropic position prior: its horizontal sigma is that prior.
    CHECK(s == doctest::Approx(lp.prior_position).epsilon(1e-9));
  }

  TEST_CASE("the bound is on by default (0.1 m) and a default run is the 0.1-m run") {
    // The default of image_loop_config is the bound, not infinity.
    const image_loop_config def;
    CHECK(def.max_guide_sigma == 0.1);
    CHECK(std::isfinite(def.max_guide_sigma));
    // Vision gone for good from 3 s: with the default settings the robot holds exactly as with
    // an explicit 0.1 m, and not as with the bound off.
    scripted_source src;
    const guided_run by_default = walk(1, std::nullopt, 0.1, src);
    const guided_run explicit_bound = walk(1, 0.1, 0.1, src);
    const guided_run off = walk(1, std::numeric_limits<double>::infinity(), 0.1, src);
    REQUIRE(by_default.st.ok());
    REQUIRE(explicit_bound.st.ok());
    REQUIRE(off.st.ok());
    CHECK(by_default.res.untrusted_ticks > 0);
    CHECK(by_default.res.untrusted_ticks == explicit_bound.res.untrusted_ticks);
    CHECK(by_default.res.stand_updates == explicit_bound.res.stand_updates);
    CHECK(by_default.res.loop.cross_track.rmse() == explicit_bound.res.loop.cross_track.rmse());
    CHECK(by_default.walked_untrusted == explicit_bound.walked_untrusted);
    CHECK(by_default.walked_untrusted < 0.15);
    CHECK(off.res.untrusted_ticks == 0);
    CHECK(off.walked_untrusted > 0.2);
  }

  TEST_CASE("bad limits are refused before the run") {
    sim::robot_params rp;
    sim::robot bot(rp, 1);
    auto loc = std::make_unique<eskf_localiser<>>(fused_params(rp));
    pure_pursuit pp;
    REQUIRE(pp.set_route(straight(2.0)).ok());
    scripted_source src;
    image_loop_result res;
    for (double bad : {0.0, -0.1, std::nan("")}) {
      image_loop_config cfg;
      cfg.seconds = 1.0;
      cfg.max_guide_sigma = bad;
      CHECK(run_image_loop(bot, *loc, src, pp, cfg, res) == errc::invalid_argument);
      CHECK(bot.time() == 0.0);
    }
  }

  TEST_CASE(
      "vision gone for good: without the limit the robot walks on the coasted guide, with it it "
      "holds") {
    constexpr double k_bound = 0.1;
    for (std::uint64_t seed : {1u, 2u}) {
      scripted_source src;  // lost from 3 s on, never back
      const guided_run off = walk(seed, std::numeric_limits<double>::infinity(), k_bound, src);
      const guided_run on = walk(seed, k_bound, k_bound, src);
      MESSAGE("seed " << seed << ": walked with sigma > " << k_bound << " m: "
                      << off.walked_untrusted << " m (" << off.moved_after << " m from 1 s after)"
                      << " without the limit (sigma max " << off.sigma_max << " m, "
                      << off.res.recovery.recoveries << " recoveries, backed "
                      << off.res.recovery.backed_distance << " m), " << on.walked_untrusted
                      << " m (" << on.moved_after << " m) with it (" << on.res.untrusted_ticks
                      << " untrusted ticks, " << on.res.recovery.recoveries << " recoveries, "
                      << on.res.stand_updates << " stand updates)");
      REQUIRE(off.st.ok());
      REQUIRE(on.st.ok());
      // The coasted guide does go past the bound in both runs (the premise of the test).
      CHECK(off.sigma_max > k_bound);
      CHECK(on.sigma_max > k_bound);
      CHECK(on.res.untrusted_ticks > 0);
      CHECK(off.res.untrusted_ticks == 0);
      // Without the limit the recovery backs up and turns on a guide beyond the bound: from
      // 1 s after the guide passed it, the robot still walks more than the 0.35 m of a backing.
      CHECK(off.moved_after > 0.2);
      CHECK(off.walked_untrusted > 0.2);
      // With it the robot stops at once: beyond the bound it walks only the body's run-out
      // after the stand command (sim::robot's critically damped 0.15-s velocity response: at
      // most 2 x 0.15 s x 0.5 m/s = 0.15 m), and 1 s later it stands (the trot's stand sway
      // only).
      CHECK(on.walked_untrusted < 0.15);
      CHECK(on.moved_after < 0.01);
      // Standing, it takes zero-velocity updates; it never reaches the goal.
      CHECK(on.res.stand_updates > 0);
      CHECK_FALSE(on.res.goal_reached);
      CHECK(on.allocations == 0);
      CHECK(off.allocations == 0);
    }
  }

  TEST_CASE(
      "vision back: with the limit the robot holds while untrusted and then completes the route") {
    constexpr double k_bound = 0.1;
    scripted_source src;
    src.lose_at = 3.0;
    src.regain_at = 10.0;
    const guided_run on = walk(1, k_bound, k_bound, src, 40.0);
    REQUIRE(on.st.ok());
    CHECK(on.res.untrusted_ticks > 0);
    CHECK(on.walked_untrusted < 0.15);
    CHECK(on.moved_after < 0.01);
    CHECK(on.res.goal_reached);
    CHECK(on.res.completed());
    // Vision brought the sigma back under the bound.
    CHECK(on.sigma_at_end < k_bound);
    CHECK(on.allocations == 0);
    // Without loss the limit never acts and the run is the same as without it.
    scripted_source clear;
    clear.lose_at = std::numeric_limits<double>::infinity();
    const guided_run a = walk(1, k_bound, k_bound, clear, 40.0);
    const guided_run b = walk(1, std::numeric_limits<double>::infinity(), k_bound, clear, 40.0);
    CHECK(a.res.untrusted_ticks == 0);
    CHECK(a.res.goal_reached);
    CHECK(a.res.goal_time == b.res.goal_time);
    CHECK(a.res.loop.cross_track.rmse() == b.res.loop.cross_track.rmse());
  }
}
