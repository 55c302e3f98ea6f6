// Stereo rectification: geometry against independent math (rows of projected 3-D points, the
// disparity-depth relation, rotations) and the remap tables. The real EuRoC pairs are in
// test_rectify_euroc.cpp.
#include <doctest/doctest.h>

#include <algorithm>
#include <cmath>
#include <random>
#include <string>
#include <vector>

#include "quadnav/camera/calibration.hpp"
#include "quadnav/camera/rectify.hpp"
#include "quadnav/image/remap.hpp"
#include "test_support.hpp"

using namespace quadnav;
using namespace quadnav::camera;

namespace {

std::string euroc_mini() { return quadnav_test::test_data("euroc/V1_01_easy_mini/mav0"); }

stereo_calibration euroc_calib() {
  auto s = read_euroc_stereo(euroc_mini());
  REQUIRE(s.has_value());
  return *s;
}

// An equidistant (fisheye) pair with a 6.4 cm baseline and a small relative rotation.
stereo_calibration fisheye_calib() {
  stereo_calibration s;
  any_camera<double>::params_t p0, p1;
  p0 << 285.7, 286.1, 418.3, 401.9, -0.0105, 0.0474, -0.0442, 0.0079;
  p1 << 284.9, 285.3, 425.2, 398.4, -0.0110, 0.0480, -0.0450, 0.0081;
  s.cam0.model = any_camera<double>(model_kind::equidistant, p0);
  s.cam1.model = any_camera<double>(model_kind::equidistant, p1);
  s.cam0.width = s.cam1.width = 848;
  s.cam0.height = s.cam1.height = 800;
  s.cam1_T_cam0 = Eigen::Isometry3d::Identity();
  s.cam1_T_cam0.linear() =
      Eigen::AngleAxisd(0.02, Eigen::Vector3d(0.3, 1.0, -0.2).normalized()).toRotationMatrix();
  s.cam1_T_cam0.translation() = Eigen::Vector3d(-0.064, 0.0015, -0.001);
  return s;
}

// Random points seen by both cameras; checks rows, depth and disparity through rectify_point.
void check_rectified_geometry(const stereo_calibration& s, const stereo_rectification& r) {
  std::mt19937 rng(9);
  std::uniform_real_distribution<double> U(-1.0, 1.0);
  int checked = 0;
  double worst_row = 0.0, worst_depth = 0.0;
  for (int i = 0; i < 3000 && checked < 500; ++i) {
    const double z = 0.5 + 9.5 * (0.5 + 0.5 * U(rng));
    const Eigen::Vector3d P0(U(rng) * z * 0.8, U(rng) * z * 0.6, z);
    const Eigen::Vector3d P1 = s.cam1_T_cam0 * P0;
    Eigen::Vector2d a = Eigen::Vector2d::Zero(), b = Eigen::Vector2d::Zero();
    if (!s.cam0.model.project(P0, a).ok() || !s.cam1.model.project(P1, b).ok()) continue;
    if (a.x() < 0 || a.y() < 0 || a.x() > s.cam0.width - 1 || a.y() > s.cam0.height - 1) continue;
    if (b.x() < 0 || b.y() < 0 || b.x() > s.cam1.width - 1 || b.y() > s.cam1.height - 1) continue;
    Eigen::Vector2d ra = Eigen::Vector2d::Zero(), rb = Eigen::Vector2d::Zero();
    REQUIRE(rectify_point(r, s.cam0, 0, a, ra).ok());
    REQUIRE(rectify_point(r, s.cam1, 1, b, rb).ok());
    worst_row = std::max(worst_row, std::abs(ra.y() - rb.y()));
    const double depth = (r.rect0_R_cam0 * P0).z();
    worst_depth =
        std::max(worst_depth, std::abs(r.depth_from_disparity(ra.x() - rb.x()) - depth) / depth);
    ++checked;
  }
  CHECK(checked == 500);
  CHECK(worst_row < 1e-6);
  CHECK(worst_depth < 1e-6);
  // Both rectifying matrices are rotations and the rectified pair differs by a pure x shift.
  for (const Eigen::Matrix3d& R : {r.rect0_R_cam0, r.rect1_R_cam1}) {
    CHECK((R.transpose() * R - Eigen::Matrix3d::Identity()).norm() < 1e-12);
    CHECK(R.determinant() == doctest::Approx(1.0));
  }
  const Eigen::Matrix3d rel = r.rect1_R_cam1 * s.cam1_T_cam0.linear() * r.rect0_R_cam0.transpose();
  CHECK((rel - Eigen::Matrix3d::Identity()).norm() < 1e-12);
  const Eigen::Vector3d c1 = r.rect0_R_cam0 * (s.cam1_T_cam0.inverse().translation());
  CHECK(c1.x() == doctest::Approx(r.baseline).epsilon(1e-12));
  CHECK(std::abs(c1.y()) < 1e-12);
  CHECK(std::abs(c1.z()) < 1e-12);
}

}  // namespace

TEST_SUITE("camera/rectify") {
  TEST_CASE("EuRoC pair: rows, depth and rotations agree with the projective geometry") {
    const auto s = euroc_calib();
    for (double alpha : {0.0, 0.5, 1.0}) {
      CAPTURE(alpha);
      rectify_options o;
      o.alpha = alpha;
      auto r = stereo_rectify(s, o);
      REQUIRE(r.has_value());
      CHECK(r->baseline == doctest::Approx(0.1101).epsilon(0.01));
      CHECK(r->width == 752);
      CHECK(r->height == 480);
      check_rectified_geometry(s, *r);
      // P matrices (OpenCV convention): P1 projects rectified-cam0 points into image 1.
      const Eigen::Vector4d X(0.3, -0.2, 4.0, 1.0);
      const Eigen::Vector3d p0 = r->P0() * X, p1 = r->P1() * X;
      CHECK(p0.y() / p0.z() == doctest::Approx(p1.y() / p1.z()));
      CHECK(p0.x() / p0.z() - p1.x() / p1.z() == doctest::Approx(r->f * r->baseline / 4.0));
    }
  }

  TEST_CASE("equidistant pair with rotation: rows and depth agree") {
    const auto s = fisheye_calib();
    auto r = stereo_rectify(s);
    REQUIRE(r.has_value());
    CHECK(r->baseline == doctest::Approx(0.0640).epsilon(0.02));
    check_rectified_geometry(s, *r);
  }

  TEST_CASE("alpha 0 leaves no hole; alpha 1 keeps every source pixel") {
    const auto s = euroc_calib();
    rectify_options o;
    o.alpha = 0.0;
    auto r0 = stereo_rectify(s, o);
    REQUIRE(r0.has_value());
    for (int which : {0, 1}) {
      auto t = make_rectify_table(*r0, which == 0 ? s.cam0 : s.cam1, which);
      REQUIRE(t.has_value());
      const double frac = static_cast<double>(t->valid_count()) / (752.0 * 480.0);
      CHECK(frac > 0.999);
    }
    o.alpha = 1.0;
    auto r1 = stereo_rectify(s, o);
    REQUIRE(r1.has_value());
    CHECK(r1->f < r0->f);
    for (int which : {0, 1}) {
      const auto& cam = which == 0 ? s.cam0 : s.cam1;
      for (double u : {0.0, 375.0, 751.0})
        for (double v : {0.0, 240.0, 479.0}) {
          Eigen::Vector2d q = Eigen::Vector2d::Zero();
          REQUIRE(rectify_point(*r1, cam, which, Eigen::Vector2d(u, v), q).ok());
          CHECK(q.x() >= -1.0);
          CHECK(q.x() <= 752.0);
          CHECK(q.y() >= -1.0);
          CHECK(q.y() <= 480.0);
        }
    }
  }

  TEST_CASE("the rectify table samples where the camera model projects") {
    const auto s = euroc_calib();
    auto r = stereo_rectify(s);
    REQUIRE(r.has_value());
    auto t = make_rectify_table(*r, s.cam1, 1);
    REQUIRE(t.has_value());
    // A linear ramp image: the remapped value at rectified pixel (u, v) must equal the ramp at
    // the distorted position of the same ray (within the 1/64 px and 8-bit rounding).
    std::vector<std::uint8_t> ramp(752 * 480);
    for (int y = 0; y < 480; ++y)
      for (int x = 0; x < 752; ++x)
        ramp[static_cast<std::size_t>(y * 752 + x)] = static_cast<std::uint8_t>((x / 3) % 256);
    std::vector<std::uint8_t> out(752 * 480);
    REQUIRE(
        image::remap(*t, const_gray8_view(ramp.data(), 752, 480), gray8_view(out.data(), 752, 480))
            .ok());
    int checked = 0;
    for (int v = 20; v < 480; v += 37) {
      for (int u = 20; u < 752; u += 41) {
        const Eigen::Vector3d ray((u - r->cx) / r->f, (v - r->cy) / r->f, 1.0);
        Eigen::Vector2d uv = Eigen::Vector2d::Zero();
        REQUIRE(s.cam1.model.project(r->rect1_R_cam1.transpose() * ray, uv).ok());
        if (uv.x() < 0 || uv.x() >= 751 || uv.y() < 0 || uv.y() >= 479) continue;
        const double x0 = std::floor(uv.x());
        if (static_cast<int>(x0) % 3 == 2) continue;  // skip the ramp's steps
        CHECK(std::abs(out[static_cast<std::size_t>(v * 752 + u)] -
                       (static_cast<int>(x0) / 3) % 256) <= 1);
        ++checked;
      }
    }
    CHECK(checked > 100);
  }

  TEST_CASE("a folding distortion polynomial gives no ghost pixels") {
    // Strong barrel distortion with k1 alone: r (1 + k1 r^2) peaks at r = sqrt(-1 / (3 k1)) =
    // 0.816; rays beyond it would project back inside the image, mirrored. With alpha = 1 the
    // rectified field reaches past the fold.
    stereo_calibration s;
    any_camera<double>::params_t p;
    p << 200, 200, 160, 120, -0.5, 0.0, 0.0, 0.0;
    s.cam0.model = s.cam1.model = any_camera<double>(model_kind::pinhole_radtan, p);
    s.cam0.width = s.cam1.width = 320;
    s.cam0.height = s.cam1.height = 240;
    s.cam1_T_cam0.translation() = Eigen::Vector3d(-0.1, 0.0, 0.0);
    rectify_options o;
    o.alpha = 1.0;
    o.width = 160;
    o.height = 120;
    auto r = stereo_rectify(s, o);
    REQUIRE_MESSAGE(r.has_value(), std::string(r.error().message()));
    auto t = make_rectify_table(*r, s.cam0, 0);
    REQUIRE(t.has_value());
    // Independent check, pixel by pixel: a rectified pixel has a source only if its ray is the
    // unprojection of that source (the round trip holds), and every pixel whose ray lies inside
    // the fold has one.
    int with_source = 0, ghosts = 0, missing = 0;
    for (int v = 0; v < 120; ++v)
      for (int u = 0; u < 160; ++u) {
        const std::size_t k = static_cast<std::size_t>(v * 160 + u);
        const bool has = (t->wx()[2 * k] | t->wx()[2 * k + 1]) != 0;
        const Eigen::Vector3d ray = r->rect0_R_cam0.transpose() *
                                    Eigen::Vector3d((u - r->cx) / r->f, (v - r->cy) / r->f, 1.0);
        const bool inside_fold = std::hypot(ray.x(), ray.y()) / ray.z() < 0.80;
        Eigen::Vector2d uv = Eigen::Vector2d::Zero();
        const bool in_image = s.cam0.model.project(ray, uv).ok() && uv.x() >= 0 && uv.y() >= 0 &&
                              uv.x() <= 319 && uv.y() <= 239;
        if (has) {
          ++with_source;
          Eigen::Vector3d back = Eigen::Vector3d::Zero();
          if (!s.cam0.model.unproject(uv, back).ok() || (back - ray.normalized()).norm() > 1e-6)
            ++ghosts;
        } else if (inside_fold && in_image) {
          ++missing;
        }
      }
    CHECK(with_source > 1000);
    CHECK(ghosts == 0);
    CHECK(missing == 0);
  }

  TEST_CASE("bad calibrations are refused") {
    auto s = euroc_calib();
    rectify_options o;
    o.alpha = 1.5;
    CHECK(stereo_rectify(s, o).error() == errc::invalid_argument);
    auto z = s;
    z.cam1_T_cam0.translation().setZero();
    CHECK(stereo_rectify(z).error() == errc::invalid_argument);
    auto vert = s;
    vert.cam1_T_cam0.translation() = Eigen::Vector3d(0.001, -0.1, 0.0);
    CHECK(stereo_rectify(vert).error() == errc::invalid_argument);
    auto bad = s;
    bad.cam0.model.params[0] = -1;
    CHECK(stereo_rectify(bad).error() == errc::invalid_argument);
    auto small = s;
    small.cam1.width = 1;
    CHECK(stereo_rectify(small).error() == errc::bad_size);
    auto r = stereo_rectify(s);
    REQUIRE(r.has_value());
    CHECK(make_rectify_table(*r, s.cam0, 2).error() == errc::invalid_argument);
    // rectify_point allocates nothing.
    quadnav_test::alloc_counter allocs;
    Eigen::Vector2d q = Eigen::Vector2d::Zero();
    CHECK(rectify_point(*r, s.cam0, 0, Eigen::Vector2d(100, 100), q).ok());
    CHECK(allocs.count() == 0);
  }
  TEST_CASE("refined_row_offset measures a known sub-pixel row shift and refuses what it cannot") {
    // A smooth texture and a copy sampled 0.4 px lower: right(x, y) = f(x, y + 0.4), so a left
    // point at row y matches the right image at row y - 0.4 and the offset is +0.4 px.
    const int w = 96, h = 64;
    auto f = [](double x, double y) {
      return 128.0 + 60.0 * std::sin(0.31 * x + 0.2 * y) + 50.0 * std::cos(0.27 * y - 0.1 * x);
    };
    gray8_image L(w, h), R(w, h);
    for (int y = 0; y < h; ++y)
      for (int x = 0; x < w; ++x) {
        L(x, y) = static_cast<std::uint8_t>(std::lround(f(x, y)));
        R(x, y) = static_cast<std::uint8_t>(std::lround(f(x, y + 0.4)));
      }
    for (const int x : {20, 40, 60})
      for (const int y : {20, 30, 40}) {
        CAPTURE(x);
        CAPTURE(y);
        const auto off = camera::refined_row_offset(L.view(), R.view(), x, y, x, y);
        REQUIRE(off.has_value());
        CHECK(*off == doctest::Approx(0.4).epsilon(0.25));
      }
    CHECK(camera::refined_row_offset(L.view(), R.view(), 2, 30, 40, 30).error() == errc::bad_size);
    CHECK(camera::refined_row_offset(L.view(), R.view(), 40, 30, 40, h - 3).error() ==
          errc::bad_size);
    CHECK(camera::refined_row_offset(L.view(), R.view(), std::nan(""), 30, 40, 30).error() ==
          errc::not_finite);
    gray8_image flat(w, h);
    for (int y = 0; y < h; ++y)
      for (int x = 0; x < w; ++x) flat(x, y) = 100;
    CHECK(camera::refined_row_offset(flat.view(), flat.view(), 40, 30, 40, 30).error() ==
          errc::not_converged);
  }
}
