// quadnav-test: imgcodecs
// Mip textures (pyramid against a double reference, bilinear and trilinear sampling, wrapping,
// bad input) and scenes (validation, the seeded patrol hall, the light schedule).
#include <doctest/doctest.h>

#include <cmath>
#include <cstdint>
#include <vector>

#include "quadnav/render/renderer.hpp"
#include "quadnav/render/scene.hpp"
#include "quadnav/render/stereo_camera.hpp"
#include "quadnav/render/texture.hpp"
#include "render_fixtures.hpp"
#include "test_support.hpp"

using quadnav::errc;
using quadnav::gray8_image;
using quadnav::render::mip_texture;

TEST_CASE("mip pyramid levels are rounded 2x2 means of a real photo (double reference)") {
  const mip_texture t = render_test::load_photo("building");
  REQUIRE(t.width() == 256);
  REQUIRE(t.levels() == 9);  // 256 .. 1
  // reference: each level-k texel is the mean of its 2^k x 2^k level-0 block, but computed
  // level by level with rounding, as documented; recompute independently in double
  std::vector<double> prev;
  int pw = 256;
  for (int y = 0; y < 256; ++y)
    for (int x = 0; x < 256; ++x) prev.push_back(t.level(0)(x, y));
  for (int k = 1; k < t.levels(); ++k) {
    const int w = pw / 2;
    std::vector<double> cur(static_cast<std::size_t>(w * w));
    const auto L = t.level(k);
    REQUIRE(L.width() == w);
    for (int y = 0; y < w; ++y) {
      for (int x = 0; x < w; ++x) {
        auto at = [&](int xx, int yy) { return prev[static_cast<std::size_t>(yy * pw + xx)]; };
        const double mean = (at(2 * x, 2 * y) + at(2 * x + 1, 2 * y) + at(2 * x, 2 * y + 1) +
                             at(2 * x + 1, 2 * y + 1)) /
                            4.0;
        const double expect = std::floor(mean + 0.5);
        CHECK(static_cast<double>(L(x, y)) == expect);
        cur[static_cast<std::size_t>(y * w + x)] = expect;
      }
    }
    prev = cur;
    pw = w;
  }
  // the 1x1 level is within rounding of the photo's mean
  double mean0 = 0.0;
  for (int y = 0; y < 256; ++y)
    for (int x = 0; x < 256; ++x) mean0 += t.level(0)(x, y);
  mean0 /= 65536.0;
  CHECK(std::abs(static_cast<double>(t.level(t.levels() - 1)(0, 0)) - mean0) < 2.0);
}

TEST_CASE("bilinear sampling: texel centres, midpoints, wrap-around, trilinear blend") {
  gray8_image img(4, 2);
  const std::uint8_t v[8] = {0, 40, 80, 120, 200, 160, 100, 60};
  for (int i = 0; i < 8; ++i) img(i % 4, i / 4) = v[i];
  auto t = mip_texture::make(img.cview());
  REQUIRE(t.has_value());
  CHECK(t->levels() == 3);  // 4x2, 2x1, 1x1
  CHECK(t->bilinear(0, 1.5, 0.5) == doctest::Approx(40.0));
  CHECK(t->bilinear(0, 2.0, 0.5) == doctest::Approx(60.0));
  CHECK(t->bilinear(0, 1.5, 1.0) == doctest::Approx(100.0));  // between 40 and 160
  CHECK(t->bilinear(0, 0.0, 0.5) == doctest::Approx(60.0));   // wraps: (0 + 120) / 2
  CHECK(t->bilinear(0, 1.5 + 4.0 * 7, 0.5 - 2.0 * 3) == doctest::Approx(40.0));
  CHECK(t->bilinear(0, -2.5, 0.5) == doctest::Approx(40.0));
  // level 1 texel (0, 0) covers level-0 texels x 0..1, y 0..1: (0 + 40 + 200 + 160 + 2) >> 2
  CHECK(t->level(1)(0, 0) == 100);
  CHECK(t->sample(1.0, 1.0, 1.0) == doctest::Approx(t->bilinear(0, 1.0, 1.0)));
  CHECK(t->sample(1.0, 1.0, 2.0) == doctest::Approx(t->bilinear(1, 1.0, 1.0)));
  const float mid = t->sample(1.0, 1.0, std::sqrt(8.0));  // lod 1.5
  CHECK(mid == doctest::Approx(0.5f * (t->bilinear(1, 1.0, 1.0) + t->bilinear(2, 1.0, 1.0))));
  CHECK(t->sample(1.0, 1.0, 1e9) == doctest::Approx(t->bilinear(2, 1.0, 1.0)));
}

TEST_CASE("mip_texture::make refuses bad input") {
  gray8_image odd(6, 4);
  CHECK(mip_texture::make(odd.cview()).error() == errc::bad_size);
  CHECK(mip_texture::make(quadnav::const_gray8_view()).error() == errc::empty_input);
  std::uint8_t px[16] = {};
  CHECK(mip_texture::make(quadnav::const_gray8_view(px, 4, 2, 3)).error() == errc::bad_stride);
  CHECK(mip_texture::make(quadnav::const_gray8_view(nullptr, 4, 4, 4)).error() ==
        errc::null_pointer);
}

TEST_CASE("scene validation names the fault") {
  quadnav::render::scene s;
  CHECK(s.validate() == errc::empty_input);
  s.add_texture(render_test::flat_texture(100));
  s.quads.push_back(render_test::fronto_quad(0, 0, 2, 1, 1, 0, 0.01));
  CHECK(s.validate().ok());
  s.quads[0].texture = 3;
  CHECK(s.validate() == errc::invalid_argument);
  s.quads[0].texture = 0;
  s.quads[0].axis_v = Eigen::Vector3d(1, 1, 0).normalized();
  CHECK(s.validate() == errc::invalid_argument);
  s.quads[0].axis_v = Eigen::Vector3d::UnitY();
  s.quads[0].size_u = -1.0;
  CHECK(s.validate() == errc::invalid_argument);
  s.quads[0].size_u = 1.0;
  s.quads[0].origin.x() = std::nan("");
  CHECK(s.validate() == errc::not_finite);
}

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

}  // namespace

TEST_CASE(
    "the patrol hall is closed: every ray from the route hits a surface at a plausible depth") {
  const quadnav::render::scene s = patrol_hall(7);
  CHECK(s.quads.size() > 30);
  const auto rig = quadnav::render::go1_stereo_rig(94, 60);
  auto r = quadnav::render::renderer::make(s, rig.cam0.model, 94, 60);
  REQUIRE(r.has_value());
  int checked = 0;
  for (int k = 0; k < 24; ++k) {
    // points along the square's edges, heading along the edge, camera height 0.36 m
    const double p = 12.0 * k / 24.0;
    const int side = static_cast<int>(p / 3.0);
    const double f = p - 3.0 * side;
    const double xs[4] = {f, 3.0, 3.0 - f, 0.0}, ys[4] = {0.0, f, 3.0, 3.0 - f};
    Eigen::Isometry3d wb = Eigen::Isometry3d::Identity();
    wb.linear() = Eigen::AngleAxisd(side * M_PI / 2, Eigen::Vector3d::UnitZ()).toRotationMatrix();
    wb.translation() = Eigen::Vector3d(xs[side], ys[side], 0.3);
    const Eigen::Isometry3d wc = wb * rig.cam0.body_T_cam;
    for (int y = 0; y < 60; y += 7) {
      for (int x = 0; x < 94; x += 9) {
        const double z = r->depth_at(wc, x, y);
        CHECK(std::isfinite(z));
        CHECK(z > 0.02);
        CHECK(z < 10.0);
        ++checked;
      }
    }
  }
  CHECK(checked > 1000);
}

TEST_CASE("the seed dresses the hall: same seed, same scene; another seed, other panels") {
  const auto a = patrol_hall(3), b = patrol_hall(3), c = patrol_hall(4);
  REQUIRE(a.quads.size() == b.quads.size());
  REQUIRE(a.quads.size() == c.quads.size());
  int differ = 0;
  for (std::size_t i = 0; i < a.quads.size(); ++i) {
    CHECK(a.quads[i].texture == b.quads[i].texture);
    CHECK(a.quads[i].offset_u == b.quads[i].offset_u);
    CHECK(a.quads[i].origin == b.quads[i].origin);
    CHECK(a.quads[i].origin == c.quads[i].origin);  // geometry does not depend on the seed
    if (a.quads[i].offset_u != c.quads[i].offset_u) ++differ;
  }
  CHECK(differ > static_cast<int>(a.quads.size()) / 2);
}

TEST_CASE("light schedule: per-segment levels with a linear ramp after each segment start") {
  quadnav::render::light_schedule L;
  CHECK(L.level(2, 0.3) == 1.0);
  L.segment_level = {1.0, 0.2, 0.05, 1.0};
  L.ramp = 0.5;
  CHECK(L.level(0, 2.0) == 1.0);
  CHECK(L.level(1, 0.0) == doctest::Approx(1.0));
  CHECK(L.level(1, 0.25) == doctest::Approx(0.6));
  CHECK(L.level(1, 0.6) == doctest::Approx(0.2));
  CHECK(L.level(2, 0.5) == doctest::Approx(0.05));
  CHECK(L.level(0, 0.25) == doctest::Approx(1.0));  // wraps from the last segment (1.0)
  CHECK(L.level(3, 0.1) == doctest::Approx(0.05 + 0.2 * 0.95));
}
