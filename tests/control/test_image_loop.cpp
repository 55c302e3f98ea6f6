// quadnav-test: imgcodecs labels=slow
// The path tracker driven from images, end to end: the simulated Go1 walks a 4.5 m
// route with one stop-and-turn corner through the rendered patrol hall (376 x 240), steered on
// the pose quadnav's own stereo VO measures from the frames its cameras see, alone or fused
// with the robot's IMU by fusion::eskf (sim/loop/image_loop.hpp).
#include <doctest/doctest.h>

#include <cstdio>
#include <string>

#include "image_loop_fixture.hpp"

using namespace quadnav;
using namespace image_loop_test;

namespace {

void report(const std::string& name, const outcome& o) {
  const auto& r = o.res;
  MESSAGE(name << ": cross-track RMSE " << r.loop.cross_track.rmse() << " m, max "
               << r.loop.cross_track.max_abs << " m; estimate RMSE " << r.loop.estimate_error.rmse()
               << " m; VO " << r.tracked << "/" << r.frames << " tracked, VO error RMSE "
               << r.vo_error.rmse() << " m; goal "
               << std::string(r.goal_reached ? "reached" : "not reached") << " at " << r.goal_time
               << " s, truth " << r.true_goal_distance << " m from it; " << r.mean_compute_ms()
               << " ms VO per frame; allocations " << o.allocations_after_warmup);
}

}  // namespace

TEST_SUITE("control/image_loop") {
  TEST_CASE("day: VO-driven and fused tracking complete the route close to the true-pose floor") {
    // seed 1 here; the numbers in docs/control.md come from other seeds (quadnav track --images).
    // The true-pose floor on this route is about 1.2 cm RMSE (measured, not run here).
    const outcome vision = walk<image::truncated_agc>(source_kind::vision, 1.0, 1);
    const outcome fused = walk<image::truncated_agc>(source_kind::fused, 1.0, 1);
    report("vision", vision);
    report("fused ", fused);
    for (const outcome* o : {&vision, &fused}) {
      REQUIRE(o->st.ok());
      CHECK(o->res.completed());
      CHECK(o->res.loop.tracker_refusals == 0);
    }
    // The VO tracks every frame of a lit walk and its pose is within 2 % of the route length
    // (the VO's ATE bound, here without alignment: the map is anchored at the start).
    CHECK(vision.res.tracked == vision.res.frames);
    CHECK(vision.res.vo_error.rmse() < 0.02 * 4.5);
    // Steering on VO: within 5 cm RMSE of the route (the corridor is 60 cm wide either side;
    // the tracker's own floor is about 1.5 cm; 50 ms latency at 0.5 m/s is 2.5 cm along track).
    CHECK(vision.res.loop.cross_track.rmse() < 0.05);
    CHECK(vision.res.loop.cross_track.max_abs < 0.20);
    // The fused pose is no worse than the VO by more than 1 cm.
    CHECK(fused.res.loop.cross_track.rmse() < vision.res.loop.cross_track.rmse() + 0.01);
    CHECK(fused.res.loop.estimate_error.rmse() < vision.res.loop.estimate_error.rmse() + 0.01);
    // No heap allocation per tick once the loop runs (after 0.5 s of warm-up frames).
    CHECK(vision.allocations_after_warmup == 0);
    CHECK(fused.allocations_after_warmup == 0);
  }

  // With the quadtree spread. With the ORB default (ANMS among the strongest two budgets) this
  // seed tracks 80 % of the frames and the route is not completed; at this light and size
  // neither rule is reliable: over seeds 3-8 the quadtree share completes 2 of 6 routes and ANMS
  // 1 of 6, at similar cross-track errors (means 17 and 16 cm; docs/control.md). The test is
  // about AGC, so it uses the quadtree share.
  //
  // At this light the walk's outcome is not a property of the code alone: it changes with the
  // last bits of the double-precision simulation. The front end and the tracker give the same
  // output, bit for bit, in a -march=native build and a baseline x86-64 build when fed the same
  // frames (all 366 frames of this walk, 2026-12-25); what differs is the closed loop: with FMA
  // contraction (GCC's default -ffp-contract=fast once FMA is available) the true pose differs
  // from the baseline build's by a few ulp from t = 0.1 s, vectorised Eigen code adds other
  // last-bit differences, one pixel of the left image differs at frame 8, and from there the
  // VO's picks at this light diverge. Measured 2026-12-25 (AMD EPYC, GCC 12.2, Release) on this
  // walk, AGC, seed 2 and start offsets of 0, +-1 and 2 nm: -march=native tracked share 0.969 to
  // 0.970, cross-track RMSE 0.008 to 0.010 m, route completed 4 of 4; baseline build 0.791 to
  // 0.939, 0.105 to 0.115 m (max 0.35 m), completed 0 of 4. Over seeds 3-6 in both builds:
  // shares 0.76 to 0.93, cross-track RMSE 0.027 to 0.30 m, completed 3 of 8. So the bounds are
  // what holds for every build (tracked share >= 0.7, RMSE < 0.2 m, the robot stays within
  // 0.5 m of the route, inside the 0.6 m half-width corridor), completion is reported, not
  // asserted; without AGC the VO never initialises on this seed, in both builds.
  TEST_CASE(
      "night (light 0.01): with AGC the VO tracks most frames and steers along the route, without "
      "it it does not") {
    const auto quadtree = features::spread_rule::quadtree;
    const outcome agc = walk<image::truncated_agc>(source_kind::vision, 0.01, 2, 25.0, quadtree);
    const outcome raw = walk<image::no_enhancement>(source_kind::vision, 0.01, 2, 6.0, quadtree);
    report("night AGC ", agc);
    report("night none", raw);
    REQUIRE(agc.st.ok());
    REQUIRE(raw.st.ok());
    CHECK(agc.res.night_frames == agc.res.frames);
    CHECK(agc.res.tracked_share() >= 0.7);
    CHECK(agc.res.loop.cross_track.rmse() < 0.2);
    CHECK(agc.res.loop.cross_track.max_abs < 0.5);
    CHECK(agc.res.tracked_share() > raw.res.tracked_share() + 0.5);
    // Without enhancement the VO tracks little at this light (on this seed it never
    // initialises, so the robot stands at the start; on others it starts and loses the track,
    // and the robot stands where it lost it): the route is not completed.
    CHECK(raw.res.tracked_share() < 0.5);
    CHECK_FALSE(raw.res.completed());
  }
}
