// quadnav-test: imgcodecs
// The renderer draws things where the camera model says they are: a dark marker's image
// region against its forward projection (with the real EuRoC cam0 distortion), a texture blob
// at a known texel against the projection of its world point, depth against geometry, and
// stereo disparity of fronto-parallel and floor planes against f b / Z.
#include <doctest/doctest.h>

#include <algorithm>
#include <cmath>
#include <vector>

#include "quadnav/camera/calibration.hpp"
#include "quadnav/render/renderer.hpp"
#include "quadnav/render/stereo_camera.hpp"
#include "render_fixtures.hpp"
#include "test_support.hpp"

using quadnav::gray8_image;
using quadnav::span;
using quadnav::render::renderer;
using quadnav::render::scene;

namespace {

/// The real EuRoC cam0 model (radial-tangential) scaled to half resolution (376 x 240).
quadnav::camera::any_camera<double> euroc_cam0_half() {
  auto cal = quadnav::camera::read_euroc_sensor_yaml(
      quadnav_test::test_data("euroc/V1_01_easy_mini/mav0/cam0/sensor.yaml"));
  REQUIRE(cal.has_value());
  auto m = cal->model;
  // pixel centres at integers: u' = (u + 0.5) / 2 - 0.5
  m.params[0] *= 0.5;
  m.params[1] *= 0.5;
  m.params[2] = (m.params[2] + 0.5) * 0.5 - 0.5;
  m.params[3] = (m.params[3] + 0.5) * 0.5 - 0.5;
  return m;
}

struct region {
  double cx = 0.0, cy = 0.0, area = 0.0;
  int xmin = 1 << 30, xmax = -1, ymin = 1 << 30, ymax = -1;
};

region dark_region(const gray8_image& img, int threshold) {
  region r;
  double sx = 0.0, sy = 0.0;
  for (int y = 0; y < img.height(); ++y)
    for (int x = 0; x < img.width(); ++x)
      if (img(x, y) < threshold) {
        sx += x;
        sy += y;
        r.area += 1.0;
        r.xmin = std::min(r.xmin, x);
        r.xmax = std::max(r.xmax, x);
        r.ymin = std::min(r.ymin, y);
        r.ymax = std::max(r.ymax, y);
      }
  if (r.area > 0) {
    r.cx = sx / r.area;
    r.cy = sy / r.area;
  }
  return r;
}

/// Area-weighted centroid and area of the image of a quad, from the FORWARD projection only:
/// a fine grid of cells on the quad, each projected and weighted by its image area.
region projected_region(const quadnav::camera::any_camera<double>& cam,
                        const quadnav::render::textured_quad& q,
                        const Eigen::Isometry3d& cam_T_world) {
  const int n = 200;
  region r;
  double sx = 0.0, sy = 0.0;
  for (int i = 0; i < n; ++i) {
    for (int j = 0; j < n; ++j) {
      const double a0 = q.size_u * i / n, a1 = q.size_u * (i + 1) / n;
      const double b0 = q.size_v * j / n, b1 = q.size_v * (j + 1) / n;
      Eigen::Vector2d p[4];
      const double as[4] = {a0, a1, a1, a0}, bs[4] = {b0, b0, b1, b1};
      for (int k = 0; k < 4; ++k)
        REQUIRE(cam.project(cam_T_world * q.point(as[k], bs[k]), p[k]).ok());
      // shoelace area of the projected cell
      double area = 0.0;
      for (int k = 0; k < 4; ++k) {
        const Eigen::Vector2d& u = p[k];
        const Eigen::Vector2d& v = p[(k + 1) % 4];
        area += u.x() * v.y() - v.x() * u.y();
      }
      area = 0.5 * std::abs(area);
      const Eigen::Vector2d c = 0.25 * (p[0] + p[1] + p[2] + p[3]);
      sx += area * c.x();
      sy += area * c.y();
      r.area += area;
    }
  }
  r.cx = sx / r.area;
  r.cy = sy / r.area;
  return r;
}

}  // namespace

TEST_CASE("a dark marker lands where the distorted EuRoC camera model projects it") {
  const auto cam = euroc_cam0_half();
  scene s;
  const int bright = s.add_texture(render_test::flat_texture(200));
  const int dark = s.add_texture(render_test::flat_texture(10));
  s.quads.push_back(render_test::fronto_quad(0.0, 0.0, 4.0, 12.0, 12.0, bright, 0.01));
  // a tilted, rotated marker, off centre (where the distortion is strong)
  const Eigen::Vector3d positions[3] = {{0.35, -0.22, 1.6}, {-0.5, 0.3, 2.1}, {0.0, 0.0, 1.2}};
  for (const Eigen::Vector3d& c : positions) {
    scene sc = s;
    quadnav::render::textured_quad m;
    const Eigen::Matrix3d R = (Eigen::AngleAxisd(0.5, Eigen::Vector3d::UnitZ()) *
                               Eigen::AngleAxisd(0.4, Eigen::Vector3d::UnitY()))
                                  .toRotationMatrix();
    m.axis_u = R.col(0);
    m.axis_v = R.col(1);
    m.size_u = 0.25;
    m.size_v = 0.18;
    m.origin = c - 0.5 * m.size_u * m.axis_u - 0.5 * m.size_v * m.axis_v;
    m.texture = dark;
    m.texel_size = 0.01;
    sc.quads.push_back(m);
    auto r = renderer::make(sc, cam, 376, 240);
    REQUIRE(r.has_value());
    gray8_image img(376, 240);
    const Eigen::Isometry3d I = Eigen::Isometry3d::Identity();
    REQUIRE(r->render(span<const Eigen::Isometry3d>(&I, 1), img.view()).ok());
    const region got = dark_region(img, 100);
    const region want = projected_region(cam, m, I);
    INFO("marker at " << c.transpose() << ": drawn (" << got.cx << ", " << got.cy << ") area "
                      << got.area << ", projected (" << want.cx << ", " << want.cy << ") area "
                      << want.area);
    CHECK(got.area > 300.0);
    CHECK(std::abs(got.cx - want.cx) < 0.1);
    CHECK(std::abs(got.cy - want.cy) < 0.1);
    CHECK(std::abs(got.area - want.area) < 0.02 * want.area);
    // the four corners: projected corners lie within 2 px of the drawn region's bounds (a sharp
    // corner's tip can fall between pixel centres)
    for (int k = 0; k < 4; ++k) {
      Eigen::Vector2d p;
      REQUIRE(
          cam.project(m.point(k == 1 || k == 2 ? m.size_u : 0.0, k >= 2 ? m.size_v : 0.0), p).ok());
      CHECK(p.x() > got.xmin - 2.0);
      CHECK(p.x() < got.xmax + 2.0);
      CHECK(p.y() > got.ymin - 2.0);
      CHECK(p.y() < got.ymax + 2.0);
    }
  }
}

TEST_CASE("a texture blob at a known texel is drawn at the projection of its world point") {
  // a 64x64 texture, white with a dark 4x4 blob whose centre is texel (40, 20)
  gray8_image tex(64, 64);
  for (int y = 0; y < 64; ++y)
    for (int x = 0; x < 64; ++x) tex(x, y) = (x >= 38 && x < 42 && y >= 18 && y < 22) ? 0 : 230;
  scene s;
  auto t = quadnav::render::mip_texture::make(tex.cview());
  REQUIRE(t.has_value());
  s.add_texture(std::move(t.value()));
  // a floor-like plane seen obliquely from a moving camera, with a texture offset
  quadnav::render::textured_quad q;
  q.origin = Eigen::Vector3d(-1.0, -1.0, 0.0);
  q.axis_u = Eigen::Vector3d::UnitX();
  q.axis_v = Eigen::Vector3d::UnitY();
  q.size_u = 2.0;
  q.size_v = 2.0;
  q.texel_size = 0.005;  // the texture tiles every 0.32 m
  q.offset_u = 0.013;
  q.offset_v = 0.071;
  q.texture = 0;
  s.quads.push_back(q);
  const auto rig = quadnav::render::go1_stereo_rig(376, 240);
  auto r = renderer::make(s, rig.cam0.model, 376, 240);
  REQUIRE(r.has_value());
  // world point of the blob centre in the tile holding a = 0.4..0.72: texel (40, 20) -> a =
  // 40 * texel - offset_u + k * 0.32
  const double a = 40.0 * 0.005 - q.offset_u + 0.32 * 3;
  const double b = 20.0 * 0.005 - q.offset_v + 0.32 * 3;
  const Eigen::Vector3d P = q.point(a, b);
  // camera 0.8 m above, looking down at 60 degrees, at the blob from 1 m away horizontally
  Eigen::Isometry3d wc = Eigen::Isometry3d::Identity();
  const Eigen::Matrix3d look_fwd = quadnav::render::body_R_forward_camera();  // body x fwd
  wc.linear() = Eigen::AngleAxisd(0.3, Eigen::Vector3d::UnitZ()).toRotationMatrix() *
                Eigen::AngleAxisd(0.9, Eigen::Vector3d::UnitY()).toRotationMatrix() * look_fwd;
  const Eigen::Vector3d fwd = wc.linear().col(2);
  wc.translation() = P - 1.3 * fwd;
  gray8_image img(376, 240);
  REQUIRE(r->render(span<const Eigen::Isometry3d>(&wc, 1), img.view()).ok());
  Eigen::Vector2d want;
  REQUIRE(rig.cam0.model.project(wc.inverse() * P, want).ok());
  REQUIRE(want.x() > 20);
  REQUIRE(want.x() < 356);
  REQUIRE(want.y() > 20);
  REQUIRE(want.y() < 220);
  // centroid of darkness within a window around the prediction (other tiles' blobs are far)
  double sw = 0.0, sx = 0.0, sy = 0.0;
  const int wx0 = static_cast<int>(want.x()), wy0 = static_cast<int>(want.y());
  for (int y = wy0 - 8; y <= wy0 + 8; ++y)
    for (int x = wx0 - 8; x <= wx0 + 8; ++x) {
      const double w = std::max(0.0, 230.0 - img(x, y));
      sw += w;
      sx += w * x;
      sy += w * y;
    }
  REQUIRE(sw > 1000.0);
  INFO("blob drawn at (" << sx / sw << ", " << sy / sw << "), projected at " << want.transpose());
  CHECK(std::abs(sx / sw - want.x()) < 0.3);
  CHECK(std::abs(sy / sw - want.y()) < 0.3);
}

TEST_CASE("depth_at equals the plane geometry") {
  scene s;
  s.add_texture(render_test::flat_texture(120));
  s.quads.push_back(render_test::fronto_quad(0.0, 0.0, 2.5, 10.0, 10.0, 0, 0.01));
  const auto rig = quadnav::render::go1_stereo_rig(188, 120);
  auto r = renderer::make(s, rig.cam0.model, 188, 120);
  REQUIRE(r.has_value());
  Eigen::Isometry3d wc = Eigen::Isometry3d::Identity();
  CHECK(r->depth_at(wc, 10, 100) == doctest::Approx(2.5).epsilon(1e-12));
  // rotate the camera by 20 degrees about y: depth of the centre ray = 2.5 / cos(20 deg)... the
  // camera z then makes the angle with the plane normal; for the ray through the principal
  // point (93.5, 59.5), Z_cam = 2.5 / cos(20 deg)
  wc.linear() = Eigen::AngleAxisd(0.349, Eigen::Vector3d::UnitY()).toRotationMatrix();
  // pixel (93.5, 59.5) is not an integer; use the neighbouring pixels' mean
  const double z = 0.25 * (r->depth_at(wc, 93, 59) + r->depth_at(wc, 94, 59) +
                           r->depth_at(wc, 93, 60) + r->depth_at(wc, 94, 60));
  CHECK(z == doctest::Approx(2.5 / std::cos(0.349)).epsilon(1e-4));
  CHECK(std::isinf(r->depth_at(wc, -1, 3)));
}

namespace {

/// Sub-pixel disparity of the (2 hx + 1) x (2 hy + 1) patch at (x, y) of `left` in `right`
/// (SAD over integer disparities, then a parabola through the best three).
double match_disparity(const gray8_image& left, const gray8_image& right, int x, int y, int dmax,
                       int hx = 5, int hy = 5) {
  double best = 1e300, costs[128] = {};
  int bd = -1;
  for (int d = 0; d <= dmax; ++d) {
    double c = 0.0;
    for (int j = -hy; j <= hy; ++j)
      for (int i = -hx; i <= hx; ++i) c += std::abs(left(x + i, y + j) - right(x + i - d, y + j));
    costs[d] = c;
    if (c < best) {
      best = c;
      bd = d;
    }
  }
  if (bd <= 0 || bd >= dmax) return static_cast<double>(bd);
  const double a = costs[bd - 1], b = costs[bd], c = costs[bd + 1];
  const double den = a - 2.0 * b + c;
  return den > 0.0 ? bd + 0.5 * (a - c) / den : bd;
}

double median(std::vector<double> v) {
  std::sort(v.begin(), v.end());
  return v[v.size() / 2];
}

}  // namespace

TEST_CASE("stereo: disparity of a fronto-parallel photo plane equals f b / Z") {
  scene s;
  s.add_texture(render_test::load_photo("graf1"));
  s.quads.push_back(render_test::fronto_quad(0.0, 0.0, 0.0, 20.0, 20.0, 0, 0.01));
  const auto rig = quadnav::render::go1_stereo_rig(376, 240, 0.11);
  const double f = rig.cam0.model.params[0];
  for (double Z : {1.2, 2.0, 3.5}) {
    scene sc = s;
    sc.quads[0].origin.z() = Z;
    auto r0 = renderer::make(sc, rig.cam0.model, 376, 240);
    auto r1 = renderer::make(sc, rig.cam1.model, 376, 240);
    REQUIRE(r0.has_value());
    REQUIRE(r1.has_value());
    const Eigen::Isometry3d w_c0 = Eigen::Isometry3d::Identity();
    const Eigen::Isometry3d w_c1 = w_c0 * rig.cam1_T_cam0.inverse();
    gray8_image L(376, 240), R(376, 240);
    REQUIRE(r0->render(span<const Eigen::Isometry3d>(&w_c0, 1), L.view()).ok());
    REQUIRE(r1->render(span<const Eigen::Isometry3d>(&w_c1, 1), R.view()).ok());
    std::vector<double> d;
    for (int y = 20; y < 220; y += 20)
      for (int x = 100; x < 360; x += 20) d.push_back(match_disparity(L, R, x, y, 60));
    const double expect = f * 0.11 / Z;
    INFO("Z = " << Z << ": median disparity " << median(d) << ", f b / Z = " << expect);
    CHECK(std::abs(median(d) - expect) < 0.15);
  }
}

TEST_CASE("stereo: disparity on the floor follows f b / Z(row) of a tilted plane") {
  scene s;
  s.add_texture(render_test::load_photo("board"));
  quadnav::render::textured_quad floor;
  floor.origin = Eigen::Vector3d(-10, -10, 0);
  floor.size_u = floor.size_v = 20.0;
  floor.texel_size = 0.006;  // the tile repeats every 1.5 m: no stereo ambiguity
  s.quads.push_back(floor);
  const auto rig = quadnav::render::go1_stereo_rig(376, 240, 0.11);
  Eigen::Isometry3d wb = Eigen::Isometry3d::Identity();
  wb.translation() = Eigen::Vector3d(0, 0, 0.30);
  const Eigen::Isometry3d w_c0 = wb * rig.cam0.body_T_cam;
  const Eigen::Isometry3d w_c1 = wb * rig.cam1.body_T_cam;
  auto r0 = renderer::make(s, rig.cam0.model, 376, 240);
  auto r1 = renderer::make(s, rig.cam1.model, 376, 240);
  REQUIRE(r0.has_value());
  REQUIRE(r1.has_value());
  gray8_image L(376, 240), R(376, 240);
  REQUIRE(r0->render(span<const Eigen::Isometry3d>(&w_c0, 1), L.view()).ok());
  REQUIRE(r1->render(span<const Eigen::Isometry3d>(&w_c1, 1), R.view()).ok());
  const double h = w_c0.translation().z();  // camera height; optical axis horizontal
  const double fx = rig.cam0.model.params[0], fy = rig.cam0.model.params[1];
  const double cy = rig.cam0.model.params[3];
  for (int y = 140; y < 236; y += 8) {
    std::vector<double> d;
    // thin patches: the disparity changes by ~0.3 px per row on the floor
    for (int x = 120; x < 350; x += 6) d.push_back(match_disparity(L, R, x, y, 60, 10, 1));
    const double Z = h * fy / (y - cy);  // floor point on row y: Y_cam = h = Z (y - cy) / fy
    const double expect = fx * 0.11 / Z;
    INFO("row " << y << ": median " << median(d) << ", expected " << expect);
    CHECK(std::abs(median(d) - expect) < 0.25);
  }
}

TEST_CASE("render refuses bad input and stays usable") {
  scene s;
  s.add_texture(render_test::flat_texture(90));
  s.quads.push_back(render_test::fronto_quad(0, 0, 2, 4, 4, 0, 0.01));
  const auto rig = quadnav::render::go1_stereo_rig(64, 40);
  CHECK(renderer::make(scene{}, rig.cam0.model, 64, 40).error() == quadnav::errc::empty_input);
  CHECK(renderer::make(s, rig.cam0.model, 1, 40).error() == quadnav::errc::bad_size);
  auto bad_cam = rig.cam0.model;
  bad_cam.params[0] = -1.0;
  CHECK_FALSE(renderer::make(s, bad_cam, 64, 40).has_value());
  quadnav::render::render_options o;
  o.near_clip = 0.0;
  CHECK(renderer::make(s, rig.cam0.model, 64, 40, o).error() == quadnav::errc::invalid_argument);
  auto r = renderer::make(s, rig.cam0.model, 64, 40);
  REQUIRE(r.has_value());
  gray8_image img(64, 40), wrong(63, 40);
  for (int y = 0; y < 40; ++y)
    for (int x = 0; x < 64; ++x) img(x, y) = 7;
  Eigen::Isometry3d I = Eigen::Isometry3d::Identity();
  CHECK(r->render(span<const Eigen::Isometry3d>(&I, 1), wrong.view()) == quadnav::errc::bad_size);
  CHECK(r->render(span<const Eigen::Isometry3d>(), img.view()) == quadnav::errc::invalid_argument);
  CHECK(r->render(span<const Eigen::Isometry3d>(&I, 1), quadnav::gray8_view()) ==
        quadnav::errc::empty_input);
  Eigen::Isometry3d nan_pose = I;
  nan_pose.translation().x() = std::nan("");
  CHECK(r->render(span<const Eigen::Isometry3d>(&nan_pose, 1), img.view()) ==
        quadnav::errc::not_finite);
  CHECK(img(5, 5) == 7);  // nothing written
  std::vector<Eigen::Isometry3d> many(33, I);
  CHECK(r->render(span<const Eigen::Isometry3d>(many.data(), many.size()), img.view()) ==
        quadnav::errc::invalid_argument);
  CHECK(r->render(span<const Eigen::Isometry3d>(&I, 1), img.view()).ok());
  CHECK(img(5, 5) == 90);
  renderer unprepared;
  CHECK(unprepared.render(span<const Eigen::Isometry3d>(&I, 1), img.view()) ==
        quadnav::errc::not_initialized);
}
