// quadnav-test: imgcodecs
// The stereo camera: reproducible per seed and independent of frame order, night frames darker
// with the configured shot/read-noise statistics, auto-exposure, motion blur, mip-mapping
// against aliasing, and no allocation per frame.
#include <doctest/doctest.h>

#include <cmath>
#include <cstdint>
#include <vector>

#include "quadnav/render/stereo_camera.hpp"
#include "render_fixtures.hpp"
#include "test_support.hpp"

using quadnav::gray8_image;
using quadnav::span;
using quadnav::render::exposure_params;
using quadnav::render::renderer;
using quadnav::render::scene;
using quadnav::render::stereo_camera;

namespace {

/// A wall of a real photo 2 m ahead of a body at the origin (looking along world +x).
scene photo_wall(const char* photo, double distance = 2.0) {
  scene s;
  s.add_texture(render_test::load_photo(photo));
  quadnav::render::textured_quad q;
  q.origin = Eigen::Vector3d(distance, 5.0, 5.0);
  q.axis_u = -Eigen::Vector3d::UnitY();
  q.axis_v = -Eigen::Vector3d::UnitZ();
  q.size_u = q.size_v = 10.0;
  q.texel_size = 0.004;
  s.quads.push_back(q);
  return s;
}

/// A body walking sideways (+y) at `speed` m/s, with a small yaw rate.
struct walker {
  double speed = 0.5, yaw_rate = 0.0;
  Eigen::Isometry3d operator()(double t) const {
    Eigen::Isometry3d T = Eigen::Isometry3d::Identity();
    T.linear() = Eigen::AngleAxisd(yaw_rate * t, Eigen::Vector3d::UnitZ()).toRotationMatrix();
    T.translation() = Eigen::Vector3d(0.0, speed * t, 0.0);
    return T;
  }
};

bool same(const gray8_image& a, const gray8_image& b) {
  for (int y = 0; y < a.height(); ++y)
    for (int x = 0; x < a.width(); ++x)
      if (a(x, y) != b(x, y)) return false;
  return true;
}

double gradient_energy(const gray8_image& img) {
  double e = 0.0;
  for (int y = 0; y < img.height(); ++y)
    for (int x = 1; x < img.width(); ++x) {
      const double d = img(x, y) - img(x - 1, y);
      e += d * d;
    }
  return e;
}

}  // namespace

TEST_CASE("captures are bit-reproducible per seed and independent of frame order") {
  const scene s = photo_wall("fruits");
  const auto rig = quadnav::render::go1_stereo_rig(188, 120);
  exposure_params ex;
  auto a = stereo_camera::make(s, rig, ex, 42);
  auto b = stereo_camera::make(s, rig, ex, 42);
  auto c = stereo_camera::make(s, rig, ex, 43);
  REQUIRE(a.has_value());
  REQUIRE(b.has_value());
  REQUIRE(c.has_value());
  const walker w;
  gray8_image ia(188, 120), ib(188, 120), ic(188, 120);
  // camera a renders frames 0..4 first; camera b renders frame 5 directly
  for (std::uint64_t f = 0; f < 5; ++f)
    REQUIRE(a->capture(w, 0.05 * static_cast<double>(f), 0.1, f, 0, ia.view()).ok());
  REQUIRE(a->capture(w, 0.25, 0.1, 5, 0, ia.view()).ok());
  REQUIRE(b->capture(w, 0.25, 0.1, 5, 0, ib.view()).ok());
  REQUIRE(c->capture(w, 0.25, 0.1, 5, 0, ic.view()).ok());
  CHECK(same(ia, ib));
  CHECK_FALSE(same(ia, ic));  // another seed, other noise
  // the two cameras of a frame get different noise
  gray8_image i1(188, 120);
  REQUIRE(a->capture(w, 0.25, 0.1, 5, 1, i1.view()).ok());
  CHECK_FALSE(same(ia, i1));
  // day frames have no noise: equal for every seed
  REQUIRE(a->capture(w, 0.25, 1.0, 5, 0, ia.view()).ok());
  REQUIRE(c->capture(w, 0.25, 1.0, 5, 0, ic.view()).ok());
  CHECK(same(ia, ic));
}

TEST_CASE("auto-exposure: exposure time and collected light follow the documented clamp") {
  exposure_params ex;  // 4 ms by day, at most 20 ms
  CHECK(ex.exposure_time(1.0) == doctest::Approx(0.004));
  CHECK(ex.exposure_time(0.5) == doctest::Approx(0.008));
  CHECK(ex.collected(0.5) == doctest::Approx(1.0));
  CHECK(ex.exposure_time(0.1) == doctest::Approx(0.020));
  CHECK(ex.collected(0.1) == doctest::Approx(0.5));
  CHECK(ex.collected(0.02) == doctest::Approx(0.1));
  exposure_params bad = ex;
  bad.max_exposure = 0.001;
  CHECK(bad.validate() == quadnav::errc::invalid_argument);
  bad = ex;
  bad.subframes = 0;
  CHECK(bad.validate() == quadnav::errc::invalid_argument);
  bad = ex;
  bad.sensor.full_well = 0.0;
  CHECK_FALSE(bad.validate().ok());
}

TEST_CASE("night frames: darker, with the mean and noise the sensor parameters predict") {
  // a flat gray wall: the clean render is exactly the texture value everywhere
  const std::uint8_t v = 180;
  scene s;
  s.add_texture(render_test::flat_texture(v));
  s.quads.push_back(render_test::fronto_quad(0, 0, 0, 1, 1, 0, 0.01));
  quadnav::render::textured_quad& q = s.quads[0];
  q.origin = Eigen::Vector3d(2.0, 5.0, 5.0);
  q.axis_u = -Eigen::Vector3d::UnitY();
  q.axis_v = -Eigen::Vector3d::UnitZ();
  q.size_u = q.size_v = 10.0;
  const auto rig = quadnav::render::go1_stereo_rig(188, 120);
  for (double full_well : {400.0, 2000.0}) {
    for (double read : {1.0, 6.0}) {
      exposure_params ex;
      ex.sensor.full_well = full_well;
      ex.sensor.read_noise = read;
      auto cam = stereo_camera::make(s, rig, ex, 5);
      REQUIRE(cam.has_value());
      gray8_image day(188, 120), night(188, 120);
      const walker still{0.0, 0.0};
      REQUIRE(cam->capture(still, 1.0, 1.0, 0, 0, day.view()).ok());
      CHECK(render_test::mean_of(day) == doctest::Approx(v));
      CHECK(render_test::std_of(day) == doctest::Approx(0.0));
      quadnav::render::capture_info info;
      const double light = 0.05;
      REQUIRE(cam->capture(still, 1.0, light, 1, 0, night.view(), &info).ok());
      CHECK(info.night);
      CHECK(info.exposure_time == doctest::Approx(0.02));
      const double e = 0.25;  // 0.05 * 20 ms / 4 ms
      CHECK(info.collected == doctest::Approx(e));
      // prediction from the sensor model's definition (linear output)
      const double mu = std::pow(v / 255.0, 2.2) * e * full_well;  // electrons
      const double mean_dn = mu / full_well * 255.0;
      const double var_dn =
          (mu + read * read) * (255.0 / full_well) * (255.0 / full_well) + 1.0 / 12.0;
      INFO("full well " << full_well << ", read noise " << read << ": mean "
                        << render_test::mean_of(night) << " (" << mean_dn << "), std "
                        << render_test::std_of(night) << " (" << std::sqrt(var_dn) << ")");
      CHECK(render_test::mean_of(night) < 0.5 * render_test::mean_of(day));
      CHECK(std::abs(render_test::mean_of(night) - mean_dn) < 0.02 * mean_dn + 0.05);
      CHECK(std::abs(render_test::std_of(night) - std::sqrt(var_dn)) < 0.06 * std::sqrt(var_dn));
    }
  }
}

TEST_CASE("motion blur: a still camera's sub-frames equal one render; motion smooths the image") {
  const scene s = photo_wall("building");
  const auto rig = quadnav::render::go1_stereo_rig(188, 120);
  exposure_params one, four;
  one.subframes = 1;
  four.subframes = 4;
  four.day_exposure = 0.02;  // a long day exposure, to see the blur at light 1 (no sensor noise)
  four.max_exposure = 0.02;
  auto c1 = stereo_camera::make(s, rig, one, 1);
  auto c4 = stereo_camera::make(s, rig, four, 1);
  REQUIRE(c1.has_value());
  REQUIRE(c4.has_value());
  gray8_image a(188, 120), b(188, 120), m(188, 120);
  const walker still{0.0, 0.0};
  REQUIRE(c1->capture(still, 0.5, 1.0, 0, 0, a.view()).ok());
  REQUIRE(c4->capture(still, 0.5, 1.0, 0, 0, b.view()).ok());
  CHECK(same(a, b));
  // sideways at 1.5 m/s plus a yaw rate: 3 cm in 20 ms, 1.7 px at 2 m
  const walker moving{1.5, 0.5};
  REQUIRE(c1->capture(moving, 0.5, 1.0, 0, 0, a.view()).ok());
  REQUIRE(c4->capture(moving, 0.5, 1.0, 0, 0, m.view()).ok());
  CHECK(gradient_energy(m) < 0.8 * gradient_energy(a));
  // the blurred frame is the mean of the four sub-frame renders (rounded once)
  auto& r = c4->camera_renderer(0);
  std::vector<gray8_image> subs;
  for (int i = 0; i < 4; ++i) {
    const double t = 0.5 + 0.02 * ((i + 0.5) / 4.0 - 0.5);
    const Eigen::Isometry3d T = moving(t) * rig.cam0.body_T_cam;
    subs.emplace_back(188, 120);
    REQUIRE(r.render(span<const Eigen::Isometry3d>(&T, 1), subs.back().view()).ok());
  }
  int off = 0;
  for (int y = 0; y < 120; ++y)
    for (int x = 0; x < 188; ++x) {
      const double mean = 0.25 * (subs[0](x, y) + subs[1](x, y) + subs[2](x, y) + subs[3](x, y));
      if (std::abs(m(x, y) - mean) > 1.0 + 1e-9)
        ++off;  // 0.5 for the sub-frames' rounding, 0.5 for the frame's
    }
  CHECK(off == 0);
}

TEST_CASE("mip-mapping removes the aliasing of a far, fine checkerboard") {
  gray8_image checks(64, 64);
  for (int y = 0; y < 64; ++y)
    for (int x = 0; x < 64; ++x) checks(x, y) = ((x + y) & 1) ? 250 : 5;
  scene s;
  auto t = quadnav::render::mip_texture::make(checks.cview());
  REQUIRE(t.has_value());
  s.add_texture(std::move(t.value()));
  s.quads.push_back(render_test::fronto_quad(0.0, 0.0, 8.0, 40.0, 40.0, 0, 0.003));
  const auto rig = quadnav::render::go1_stereo_rig(188, 120);
  quadnav::render::render_options with, without;
  without.mip_mapping = false;
  auto r1 = renderer::make(s, rig.cam0.model, 188, 120, with);
  auto r0 = renderer::make(s, rig.cam0.model, 188, 120, without);
  REQUIRE(r1.has_value());
  REQUIRE(r0.has_value());
  gray8_image a(188, 120), b(188, 120);
  const Eigen::Isometry3d I = Eigen::Isometry3d::Identity();
  REQUIRE(r1->render(span<const Eigen::Isometry3d>(&I, 1), a.view()).ok());
  REQUIRE(r0->render(span<const Eigen::Isometry3d>(&I, 1), b.view()).ok());
  // ~23 texels per pixel: the true pixel mean is the checkerboard's mean, 127.5
  INFO("mip: mean " << render_test::mean_of(a) << " std " << render_test::std_of(a)
                    << "; level 0 only: std " << render_test::std_of(b));
  CHECK(std::abs(render_test::mean_of(a) - 127.5) < 1.5);
  CHECK(render_test::std_of(a) < 2.0);
  CHECK(render_test::std_of(b) > 30.0);
}

TEST_CASE("capture allocates nothing per frame and refuses bad arguments") {
  const scene s = photo_wall("home");
  const auto rig = quadnav::render::go1_stereo_rig(94, 60);
  auto cam = stereo_camera::make(s, rig, exposure_params{}, 9);
  REQUIRE(cam.has_value());
  gray8_image img(94, 60);
  const walker w;
  REQUIRE(cam->capture(w, 0.0, 0.2, 0, 0, img.view()).ok());
  {
    quadnav_test::alloc_counter allocs;
    for (std::uint64_t f = 1; f < 6; ++f) {
      REQUIRE(cam->capture(w, 0.05 * static_cast<double>(f), f % 2 ? 0.05 : 1.0, f,
                           static_cast<int>(f % 2), img.view())
                  .ok());
    }
    CHECK(allocs.count() == 0);
  }
  CHECK(cam->capture(w, 0.0, 0.0, 0, 0, img.view()) == quadnav::errc::invalid_argument);
  CHECK(cam->capture(w, 0.0, 1.5, 0, 0, img.view()) == quadnav::errc::invalid_argument);
  CHECK(cam->capture(w, std::nan(""), 1.0, 0, 0, img.view()) == quadnav::errc::not_finite);
  CHECK(cam->capture(w, 0.0, 1.0, 0, 2, img.view()) == quadnav::errc::invalid_argument);
  gray8_image small(90, 60);
  CHECK(cam->capture(w, 0.0, 1.0, 0, 0, small.view()) == quadnav::errc::bad_size);
  exposure_params bad;
  bad.subframes = 40;
  CHECK(stereo_camera::make(s, rig, bad, 1).error() == quadnav::errc::invalid_argument);
}
