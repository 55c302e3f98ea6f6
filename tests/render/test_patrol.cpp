// quadnav-test: imgcodecs
// The renderer on the simulated patrol (sim::patrol_motion, gait included) in the patrol hall:
// rendered stereo disparity agrees with the depth of the ground-truth pose; the EuRoC files the
// CLI writes read back through the camera and IMU readers.
#include <doctest/doctest.h>

#include <algorithm>
#include <cmath>
#include <cstdio>
#include <string>
#include <vector>

#include "quadnav/camera/calibration.hpp"
#include "quadnav/imu/imu_model.hpp"
#include "quadnav/render/euroc_writer.hpp"
#include "quadnav/render/stereo_camera.hpp"
#include "quadnav/sim/patrol.hpp"
#include "render_fixtures.hpp"
#include "test_support.hpp"

using quadnav::gray8_image;

namespace {

quadnav::render::scene patrol_hall(std::uint64_t seed) {
  quadnav::render::scene s;
  quadnav::render::dressing d;
  for (int i = 0; i < 7; ++i)
    d.wall_textures.push_back(s.add_texture(render_test::load_photo(render_test::k_photos[i])));
  d.floor_texture = s.add_texture(render_test::load_photo("board"));
  d.ceiling_texture = s.add_texture(render_test::load_photo("aero1"));
  REQUIRE(quadnav::render::build_patrol_hall(s, d, quadnav::render::hall_params{}, seed).ok());
  return s;
}

double sad_disparity(const gray8_image& L, const gray8_image& R, int x, int y, int dmax) {
  double costs[80] = {};
  double best = 1e300;
  int bd = 0;
  for (int d = 0; d <= dmax; ++d) {
    double c = 0.0;
    for (int j = -2; j <= 2; ++j)
      for (int i = -4; i <= 4; ++i) c += std::abs(L(x + i, y + j) - R(x + i - d, y + j));
    costs[d] = c;
    if (c < best) {
      best = c;
      bd = d;
    }
  }
  if (bd <= 0 || bd >= dmax) return bd;
  const double a = costs[bd - 1], b = costs[bd], c = costs[bd + 1];
  const double den = a - 2.0 * b + c;
  return den > 0.0 ? bd + 0.5 * (a - c) / den : bd;
}

}  // namespace

TEST_CASE(
    "patrol frames: stereo disparity matches f b / Z of the ground-truth pose, gait included") {
  const quadnav::render::scene s = patrol_hall(2);
  quadnav::sim::patrol_config pc;
  pc.duration = 20.0;
  auto motion = quadnav::sim::patrol_motion::make(pc);
  REQUIRE(motion.has_value());
  const auto rig = quadnav::render::go1_stereo_rig(376, 240, 0.11, pc.body_p_camera);
  quadnav::render::exposure_params ex;
  ex.subframes = 1;  // no blur: the frame is the pose at t
  auto cams = quadnav::render::stereo_camera::make(s, rig, ex, 2);
  REQUIRE(cams.has_value());
  const auto& m = *motion;
  auto world_T_body = [&m](double t) {
    const quadnav::sim::body_state st = m.state_at(t);
    Eigen::Isometry3d T = Eigen::Isometry3d::Identity();
    T.linear() = st.q.toRotationMatrix();
    T.translation() = st.p;
    return T;
  };
  const double f = rig.cam0.model.params[0];
  for (double t : {4.0, 9.3, 14.7}) {
    gray8_image L(376, 240), R(376, 240);
    REQUIRE(cams->capture(world_T_body, t, 1.0, 0, 0, L.view()).ok());
    REQUIRE(cams->capture(world_T_body, t, 1.0, 0, 1, R.view()).ok());
    const Eigen::Isometry3d w_c0 = world_T_body(t) * rig.cam0.body_T_cam;
    auto& r0 = cams->camera_renderer(0);
    std::vector<double> err;
    for (int y = 10; y < 230; y += 6) {
      for (int x = 80; x < 370; x += 6) {
        // textured pixels on smooth depth only
        const double z = r0.depth_at(w_c0, x, y);
        bool smooth = std::isfinite(z);
        // the hall is planar pieces: a 3x3 grid over the patch finds any depth edge in it
        for (int j = -3; j <= 3 && smooth; j += 3)
          for (int i = -5; i <= 5 && smooth; i += 5)
            smooth = std::abs(r0.depth_at(w_c0, x + i, y + j) - z) < 0.02 * z;
        if (!smooth) continue;
        double grad = 0.0;
        for (int i = -4; i <= 4; ++i) grad += std::abs(L(x + i, y) - L(x + i - 1, y));
        if (grad < 60.0) continue;
        const double expect = f * 0.11 / z;
        if (expect > 70.0) continue;
        err.push_back(std::abs(sad_disparity(L, R, x, y, 75) - expect));
      }
    }
    REQUIRE(err.size() > 200);
    std::sort(err.begin(), err.end());
    const double med = err[err.size() / 2];
    const double p90 = err[err.size() * 9 / 10];
    INFO("t = " << t << ": " << err.size() << " pixels, median |error| " << med << " px, 90th "
                << p90 << " px");
    CHECK(med < 0.25);
    CHECK(p90 < 1.0);
  }
}

TEST_CASE("EuRoC camera and IMU yaml written by the renderer read back through the readers") {
  const auto rig = quadnav::render::go1_stereo_rig(376, 240, 0.11);
  quadnav::camera::camera_calibration distorted = rig.cam1;
  distorted.model.params << 228.3, 228.6, 183.6, 124.2, -0.28340811, 0.07395907, 0.00019359,
      1.76187114e-05;
  quadnav::camera::camera_calibration fisheye = rig.cam0;
  fisheye.model.kind = quadnav::camera::model_kind::equidistant;
  fisheye.model.params << 190.0, 191.0, 187.0, 119.0, 0.01, -0.002, 0.0003, -0.00004;
  int n = 0;
  for (const auto& c : {rig.cam0, rig.cam1, distorted, fisheye}) {
    const std::string path = "render_test_cam" + std::to_string(n++) + ".yaml";
    REQUIRE(quadnav::render::write_euroc_camera_yaml(path, c).ok());
    std::string diag;
    auto back = quadnav::camera::read_euroc_sensor_yaml(path, &diag);
    REQUIRE_MESSAGE(back.has_value(), diag);
    CHECK(back->model.kind == c.model.kind);
    for (int i = 0; i < 8; ++i)
      CHECK(back->model.params[i] == c.model.params[i]);  // %.17g is exact
    CHECK(back->width == c.width);
    CHECK(back->height == c.height);
    CHECK(back->rate_hz == c.rate_hz);
    for (int i = 0; i < 4; ++i)
      for (int j = 0; j < 4; ++j)
        CHECK(back->body_T_cam.matrix()(i, j) == c.body_T_cam.matrix()(i, j));
    std::remove(path.c_str());
  }
  quadnav::imu::noise_densities<double> d;
  d.gyro_noise_density = 1.41e-3;
  d.gyro_random_walk = 1.41e-4;
  d.accel_noise_density = 4.47e-3;
  d.accel_random_walk = 4.47e-4;
  REQUIRE(quadnav::render::write_euroc_imu_yaml("render_test_imu.yaml", 200.0, d).ok());
  auto back = quadnav::imu::read_kalibr_imu_yaml("render_test_imu.yaml");
  REQUIRE(back.has_value());
  CHECK(back->gyro_noise_density == d.gyro_noise_density);
  CHECK(back->gyro_random_walk == d.gyro_random_walk);
  CHECK(back->accel_noise_density == d.accel_noise_density);
  CHECK(back->accel_random_walk == d.accel_random_walk);
  std::remove("render_test_imu.yaml");
  // data.csv: header and one line per stamp
  REQUIRE(
      quadnav::render::write_euroc_camera_csv("render_test_cam.csv", {50000000, 100000000}).ok());
  std::FILE* f = std::fopen("render_test_cam.csv", "rb");
  REQUIRE(f != nullptr);
  char buf[256] = {};
  const std::size_t got = std::fread(buf, 1, sizeof buf - 1, f);
  std::fclose(f);
  CHECK(std::string(buf, got) ==
        "#timestamp [ns],filename\n50000000,50000000.png\n100000000,100000000.png\n");
  std::remove("render_test_cam.csv");
  CHECK(quadnav::render::write_euroc_camera_yaml("/nonexistent-dir/x.yaml", rig.cam0) ==
        quadnav::errc::io_error);
}
