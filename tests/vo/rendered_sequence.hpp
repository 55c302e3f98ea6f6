// Shared by the VO tests that need rendered stereo sequences of the simulated Go1 patrol
// (test_rendered, test_replay_stress): the first seconds of the walk in the patrol hall
// (render_test::patrol_hall()), seen by render::go1_stereo_rig at 20 Hz from t = 0.05 s, with
// the body ground truth at the frame times.
#pragma once

#include <cstdint>
#include <utility>
#include <vector>

#include <Eigen/Geometry>

#include "quadnav/camera/calibration.hpp"
#include "quadnav/image/view.hpp"
#include "quadnav/render/stereo_camera.hpp"
#include "quadnav/sim/patrol.hpp"
#include "render/render_fixtures.hpp"

namespace vo_test {

/// What to render.
struct sequence_options {
  double seconds = 4.0;    ///< frames: seconds * 20
  double light = 1.0;      ///< light level (1 = day, 0.01 = night)
  std::uint64_t seed = 1;  ///< renderer seed
  int width = 376, height = 240;
  bool distort = false;  ///< the real EuRoC cam0 radial-tangential coefficients on both cameras
};

/// A rendered stereo sequence: frame k (1-based) at t = 0.05 k s, index k - 1.
struct rendered_sequence {
  std::vector<double> t;
  std::vector<quadnav::gray8_image> left, right;
  std::vector<Eigen::Isometry3d> world_T_body;  ///< the truth at the frame times
  quadnav::camera::stereo_calibration rig;
};

inline rendered_sequence render_patrol(const sequence_options& o) {
  using namespace quadnav;
  rendered_sequence out;
  sim::patrol_config pc;
  pc.duration = o.seconds + 1.0;
  auto motion = sim::patrol_motion::make(pc);
  REQUIRE(motion.has_value());
  out.rig = render::go1_stereo_rig(o.width, o.height, 0.11, pc.body_p_camera);
  if (o.distort) {
    for (camera::camera_calibration* c : {&out.rig.cam0, &out.rig.cam1}) {
      c->model.params[4] = -0.28340811;
      c->model.params[5] = 0.07395907;
      c->model.params[6] = 0.00019359;
      c->model.params[7] = 1.76187114e-05;
    }
  }
  render::exposure_params ex;
  ex.subframes = 2;
  auto cams = render::stereo_camera::make(render_test::patrol_hall(), out.rig, ex, o.seed);
  REQUIRE(cams.has_value());
  const sim::patrol_motion& m = *motion;
  auto world_T_body = [&m](double t) { return m.state_at(t).world_T_body(); };
  const int frames = static_cast<int>(o.seconds * 20.0);
  for (int k = 1; k <= frames; ++k) {
    const double t = 0.05 * k;
    gray8_image l(o.width, o.height), r(o.width, o.height);
    REQUIRE(
        cams->capture(world_T_body, t, o.light, static_cast<std::uint64_t>(k), 0, l.view()).ok());
    REQUIRE(
        cams->capture(world_T_body, t, o.light, static_cast<std::uint64_t>(k), 1, r.view()).ok());
    out.t.push_back(t);
    out.left.push_back(std::move(l));
    out.right.push_back(std::move(r));
    out.world_T_body.push_back(world_T_body(t));
  }
  return out;
}

}  // namespace vo_test
