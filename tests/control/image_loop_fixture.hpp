// Shared set-up of the image-driven closed-loop tests: the patrol hall dressed with the shipped
// photographs (tests/data/render), the simulated Go1 (sim::robot) and a short route inside the
// hall's corridor, run through sim::loop::run_image_loop with a chosen localiser.
#pragma once
#pragma GCC diagnostic ignored \
    "-Wmaybe-uninitialized"  // GCC 12 false positive in AVX-512 intrinsics (Eigen)

#include <cmath>
#include <memory>
#include <optional>

#include "quadnav/sim/loop/fused_localiser.hpp"
#include "quadnav/sim/loop/image_loop.hpp"
#include "quadnav/image/agc.hpp"
#include "quadnav/render/scene.hpp"
#include "quadnav/render/stereo_camera.hpp"
#include "quadnav/sim/patrol.hpp"
#include "quadnav/sim/robot.hpp"
#include "render/render_fixtures.hpp"
#include "test_support.hpp"

namespace image_loop_test {

using namespace quadnav;

constexpr int k_width = 376, k_height = 240;

/// The rendered Go1 rig at the test size, mounted where the patrol puts the camera.
inline camera::stereo_calibration rig() {
  return render::go1_stereo_rig(k_width, k_height, 0.11, sim::patrol_config{}.body_p_camera);
}

/// The first side of the patrol square, its corner and half of the second side (4.5 m, open):
/// long enough for the start-up, a straight walk at speed and one stop-and-turn corner.
inline control::route short_route() {
  const control::route_point pts[3] = {{0.0, 0.0, 0.5}, {3.0, 0.0, 0.5}, {3.0, 1.5, 0.5}};
  auto r = control::route::make(span<const control::route_point>(pts, 3), false);
  REQUIRE(r.has_value());
  return *r;
}

/// The fused localiser's settings for sim::robot: the simulated IMU densities; the default
/// pose sigmas (5 mm, 5 mrad) stand for poses that come without a covariance.
inline sim::loop::eskf_localiser_params fused_params() {
  sim::loop::eskf_localiser_params p;
  p.filter.imu = sim::go1_imu_noise();
  return p;
}

struct outcome {
  sim::loop::image_loop_result res;
  status st;
  long long allocations_after_warmup = -1;
};

enum class source_kind { truth, vision, fused };

/// Walks `short_route()` with the robot seeded `seed` at uniform light `light`, the VO front
/// end using `Enhancement` and the ORB spread rule `spread_by`, the tracker fed by `kind`.
/// Counts allocations after 10 ticks.
template <class Enhancement>
outcome walk(source_kind kind, double light, std::uint64_t seed, double seconds = 25.0,
             features::spread_rule spread_by = features::orb_params{}.spread_by) {
  outcome o;
  sim::loop::image_source_params sp;
  sp.frontend.orb.spread_by = spread_by;
  sp.exposure.subframes = 2;
  sp.seed = seed;
  auto src = std::make_unique<sim::loop::image_pose_source<Enhancement>>(render_test::patrol_hall(),
                                                                         rig(), sp);
  REQUIRE(src->init_status().ok());
  sim::robot bot(sim::robot_params{}, seed);
  control::pure_pursuit pp;
  REQUIRE(pp.set_route(short_route()).ok());
  sim::loop::image_loop_config cfg;
  cfg.seconds = seconds;
  if (light < 1.0) cfg.lights.segment_level = {light};
  std::optional<quadnav_test::alloc_counter> counter;  // from 0.5 s on (emplace does not allocate)
  auto observer = [&counter](const sim::loop::image_loop_tick& t) {
    if (!counter && t.loop.t >= 0.5) counter.emplace();
  };
  if (kind == source_kind::fused) {
    auto loc = std::make_unique<sim::loop::eskf_localiser<>>(fused_params());
    o.st = sim::loop::run_image_loop(bot, *loc, *src, pp, cfg, o.res, observer);
  } else if (kind == source_kind::vision) {
    sim::loop::vision_localiser loc;
    o.st = sim::loop::run_image_loop(bot, loc, *src, pp, cfg, o.res, observer);
  } else {
    sim::loop::truth_localiser<sim::robot> loc{&bot};
    o.st = sim::loop::run_image_loop(bot, loc, *src, pp, cfg, o.res, observer);
  }
  if (counter) o.allocations_after_warmup = counter->count();
  return o;
}

}  // namespace image_loop_test
