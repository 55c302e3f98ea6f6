// sim/loop/fused_localiser.hpp: zero-velocity updates while the robot stands blind.
// sim::robot walks on perfect visual poses, then stands 30 s with none; the fused estimate
// coasts on the IMU unless the controller tells the localiser that the robot stands.
#include <doctest/doctest.h>

#include <cmath>
#include <cstdint>
#include <memory>

#include "quadnav/sim/loop/closed_loop.hpp"
#include "quadnav/sim/loop/fused_localiser.hpp"
#include "quadnav/sim/robot.hpp"
#include "test_support.hpp"

using namespace quadnav;
using namespace quadnav::control;
using namespace quadnav::sim::loop;

namespace {

template <class Loc>
struct forward {
  Loc* loc;
  template <class S>
  void on_sample(const S& s) noexcept {
    loc->on_sample(s);
  }
};

/// sim::robot and an eskf_localiser on the robot's IMU densities and gravity, with the true pose
/// (optionally offset) as a visual measurement and the planar estimate error.
struct stand_rig {
  sim::robot_params rp;
  sim::robot bot;
  std::unique_ptr<eskf_localiser<>> loc;
  forward<eskf_localiser<>> sink;

  /// `recover_after` < 0 keeps the localiser's default zero-velocity recovery.
  explicit stand_rig(std::uint64_t seed, int recover_after = -1) : bot(rp, seed) {
    eskf_localiser_params lp;
    lp.filter.imu = rp.imu_noise;
    lp.filter.gravity = rp.gravity;
    if (recover_after >= 0) lp.filter.zero_velocity_recover_after = recover_after;
    loc = std::make_unique<eskf_localiser<>>(lp);
    sink.loc = loc.get();
  }
  sim::visual_pose_measurement pose(const Eigen::Vector3d& offset = Eigen::Vector3d::Zero()) const {
    const metrics::stamped_pose s = bot.truth();
    sim::visual_pose_measurement m;
    m.t_meas = m.t_arrival = s.t;
    m.p = s.p + offset;
    m.q = s.q;
    m.valid = true;
    return m;
  }
  double error() const {
    pose2d e{};
    REQUIRE(loc->estimate(bot.time(), e));
    const metrics::stamped_pose s = bot.truth();
    return std::hypot(e.x - s.p.x(), e.y - s.p.y());
  }
};

constexpr double k_dt = 0.05;
const body_command k_stand{};
const body_command k_walk{0.4, 0.0, 0.1};

struct blind_run {
  double error_at_blind = 0.0;  // planar estimate error when the poses stop (m)
  double error_end = 0.0;       // ... after standing 30 s blind
  std::size_t stand_updates = 0;
  std::size_t applied = 0;
  long long allocations = 0;
};

blind_run stand_blind(std::uint64_t seed, bool tell_standing) {
  stand_rig r(seed);
  blind_run out;
  // 1 s standing (the still window), then 4 s walking at 0.4 m/s with a pose every tick.
  for (int k = 0; k < 100; ++k) {
    REQUIRE(r.bot.advance(k >= 20 ? k_walk : k_stand, k_dt, r.sink).ok());
    r.loc->on_visual(r.pose());
  }
  out.error_at_blind = r.error();
  // Stand 30 s blind; after 0.75 s of the stand command the controller says so each tick.
  quadnav_test::alloc_counter allocs;
  for (int k = 0; k < 600; ++k) {
    REQUIRE(r.bot.advance(k_stand, k_dt, r.sink).ok());
    if (tell_standing && k + 1 >= 15) {  // stood 0.75 s
      r.loc->on_stand(r.bot.time());
      ++out.stand_updates;
    }
  }
  out.allocations = allocs.count();
  out.error_end = r.error();
  out.applied = r.loc->stats().zero_velocity_updates;
  return out;
}

/// 1 s standing, 4 s walking on true poses, then `drift_s` s on poses that run away from the
/// truth at `drift_speed` m/s along x (a VO losing its way: the filter follows it and takes on
/// a wrong velocity it is sure of), then 20 s standing blind with on_stand from 0.75 s.
struct drift_run {
  double error_at_stand = 0.0;  // planar estimate error when the stand starts (m)
  double error_end = 0.0;
  std::size_t applied = 0, gated = 0, recovered = 0;
};

drift_run stand_after_drift(std::uint64_t seed, int recover_after, double drift_speed,
                            double drift_s) {
  stand_rig r(seed, recover_after);
  double offset = 0.0;
  const int drift_ticks = static_cast<int>(std::lround(drift_s / k_dt));
  for (int k = 0; k < 100 + drift_ticks; ++k) {
    REQUIRE(r.bot.advance(k >= 20 ? k_walk : k_stand, k_dt, r.sink).ok());
    if (k >= 100) offset += drift_speed * k_dt;
    r.loc->on_visual(r.pose(Eigen::Vector3d(offset, 0.0, 0.0)));
  }
  drift_run out;
  out.error_at_stand = r.error();
  for (int k = 0; k < 400; ++k) {
    REQUIRE(r.bot.advance(k_stand, k_dt, r.sink).ok());
    if (k + 1 >= 15) r.loc->on_stand(r.bot.time());
  }
  out.error_end = r.error();
  out.applied = r.loc->stats().zero_velocity_updates;
  out.gated = r.loc->stats().zero_velocity_gated;
  out.recovered = r.loc->filter().stats().zero_velocity_recovered;
  return out;
}

}  // namespace

TEST_SUITE("control_stand_still") {
  TEST_CASE("a stand after the VO led the filter astray: the known stand overrides the gate") {
    CHECK(eskf_localiser_params{}.filter.zero_velocity_recover_after == 3);
    for (std::uint64_t seed : {1u, 2u}) {
      const drift_run off = stand_after_drift(seed, 0, 1.0, 2.0);
      const drift_run on = stand_after_drift(seed, 3, 1.0, 2.0);
      MESSAGE("seed " << seed << ": error at the stand " << on.error_at_stand << " m; after 20 s "
                      << off.error_end << " m gated (" << off.applied << " applied, " << off.gated
                      << " gated), " << on.error_end << " m with the recovery (" << on.applied
                      << " applied, " << on.recovered << " of them recovered, " << on.gated
                      << " gated)");
      // Without the recovery the gate refuses the stand for seconds (until the velocity's P
      // has grown enough), and the estimate walks on at about 1 m/s meanwhile.
      CHECK(off.gated > 50);
      CHECK(off.error_end > on.error_end + 1.0);
      // With it: three refused, the fourth recovers, all the rest applied.
      CHECK(on.recovered >= 1);
      CHECK(on.gated <= 6);
      CHECK(on.applied >= 380);
      // What is left is the walk before the first update: 0.75 s of stand command before
      // on_stand, then 3 refused ticks, at the wrong 1 m/s: 0.9 m.
      CHECK(on.error_end < on.error_at_stand + 1.2);
    }
  }

  TEST_CASE("standing blind for 30 s: the estimate stays put with zero-velocity updates") {
    for (std::uint64_t seed : {1u, 2u}) {
      const blind_run coast = stand_blind(seed, false);
      const blind_run zupt = stand_blind(seed, true);
      MESSAGE("seed " << seed << ": error when blind " << coast.error_at_blind << " m; after 30 s "
                      << coast.error_end << " m coasting, " << zupt.error_end
                      << " m with on_stand (" << zupt.applied << " updates applied)");
      CHECK(coast.error_at_blind < 0.03);
      CHECK(zupt.stand_updates == 586);
      CHECK(zupt.allocations == 0);
      // Without the update the accelerometer bias integrates twice: metres in 30 s (10-32 m
      // measured on these seeds).
      CHECK(coast.error_end > 1.0);
      if constexpr (eskf_localiser<>::has_zero_velocity) {
        CHECK(zupt.applied == zupt.stand_updates);
        CHECK(zupt.error_end < zupt.error_at_blind + 0.03);
      } else {
        // fusion::eskf has no push_zero_velocity yet: on_stand does nothing.
        CHECK(zupt.applied == 0);
        CHECK(zupt.error_end == coast.error_end);
      }
    }
  }

  TEST_CASE("on_stand before the filter starts, or at a bad time, changes nothing") {
    eskf_localiser<> loc;
    loc.on_stand(1.0);
    loc.on_stand(std::nan(""));
    pose2d e{};
    CHECK_FALSE(loc.estimate(1.0, e));
    CHECK(loc.stats().zero_velocity_updates == 0);
    CHECK(loc.stats().zero_velocity_refused == 0);
  }
}
