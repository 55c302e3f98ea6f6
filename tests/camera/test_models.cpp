// quadnav-test: scalar-twin
// Camera models: projection/unprojection round trips, Jacobians against central finite
// differences (double), float against double, failure statuses, no allocation.
#include <doctest/doctest.h>

#include <cmath>
#include <random>

#include "quadnav/camera/camera.hpp"
#include "quadnav/camera/equidistant.hpp"
#include "quadnav/camera/pinhole_radtan.hpp"
#include "test_support.hpp"

using namespace quadnav;
using namespace quadnav::camera;

// Every member of the class templates compiles (Sophus idiom).
template struct quadnav::camera::pinhole_radtan<float>;
template struct quadnav::camera::pinhole_radtan<double>;
template struct quadnav::camera::equidistant<float>;
template struct quadnav::camera::equidistant<double>;
template struct quadnav::camera::any_camera<float>;
template struct quadnav::camera::any_camera<double>;

namespace {

// EuRoC V1 cam0 (tests/data/euroc/.../cam0/sensor.yaml).
pinhole_radtan_d euroc_cam0() {
  return pinhole_radtan_d{458.654,     457.296,    367.215,    248.375,
                          -0.28340811, 0.07395907, 0.00019359, 1.76187114e-05};
}
// A wide-angle equidistant lens of the kind Kalibr fits to 180-degree cameras (coefficients of
// the size such fits give; the test does not depend on the exact values).
equidistant_d fisheye() {
  equidistant_d c;
  c.fx = 285.7, c.fy = 286.1, c.cx = 418.3, c.cy = 401.9;
  c.k1 = -0.0105, c.k2 = 0.0474, c.k3 = -0.0442, c.k4 = 0.0079;
  return c;
}

// Random points in front of the camera within `half_angle` of the axis, 0.3 .. 20 m away.
Eigen::Vector3d random_point(std::mt19937& rng, double half_angle) {
  std::uniform_real_distribution<double> U(0.0, 1.0);
  const double theta = half_angle * std::sqrt(U(rng)), phi = 2 * M_PI * U(rng);
  const double r = 0.3 + 19.7 * U(rng);
  return r * Eigen::Vector3d(std::sin(theta) * std::cos(phi), std::sin(theta) * std::sin(phi),
                             std::cos(theta));
}

template <class Cam>
void check_jacobians(const Cam& cam, const Eigen::Vector3d& P) {
  typename Cam::jac_point_t Jp = Cam::jac_point_t::Zero();
  typename Cam::jac_params_t Jk = Cam::jac_params_t::Zero();
  Eigen::Vector2d uv = Eigen::Vector2d::Zero();
  REQUIRE(cam.project(P, uv, &Jp, &Jk).ok());
  const double h = 1e-6 * std::max(1.0, P.norm());
  for (int j = 0; j < 3; ++j) {
    Eigen::Vector3d Pp = P, Pm = P;
    Pp[j] += h;
    Pm[j] -= h;
    Eigen::Vector2d up = Eigen::Vector2d::Zero(), um = Eigen::Vector2d::Zero();
    REQUIRE(cam.project(Pp, up).ok());
    REQUIRE(cam.project(Pm, um).ok());
    const Eigen::Vector2d fd = (up - um) / (2 * h);
    CHECK((fd - Jp.col(j)).norm() <= 1e-5 * (1.0 + Jp.col(j).norm()));
  }
  const auto p0 = cam.params();
  for (int j = 0; j < Cam::num_params; ++j) {
    const double hk = 1e-7 * std::max(1.0, std::abs(p0[j]));
    auto pp = p0, pm = p0;
    pp[j] += hk;
    pm[j] -= hk;
    Eigen::Vector2d up = Eigen::Vector2d::Zero(), um = Eigen::Vector2d::Zero();
    REQUIRE(Cam::from_params(pp).project(P, up).ok());
    REQUIRE(Cam::from_params(pm).project(P, um).ok());
    const Eigen::Vector2d fd = (up - um) / (2 * hk);
    CHECK((fd - Jk.col(j)).norm() <= 1e-4 * (1.0 + Jk.col(j).norm()));
  }
}

}  // namespace

TEST_SUITE("camera/models") {
  TEST_CASE("pinhole-radtan: distortion-free model is the pinhole projection") {
    pinhole_radtan_d c{400, 410, 320, 240, 0, 0, 0, 0};
    Eigen::Vector2d uv = Eigen::Vector2d::Zero();
    REQUIRE(c.project(Eigen::Vector3d(0.5, -0.25, 2.0), uv).ok());
    CHECK(uv.x() == doctest::Approx(320 + 400 * 0.25));
    CHECK(uv.y() == doctest::Approx(240 - 410 * 0.125));
  }

  TEST_CASE("pinhole-radtan: round trips over the EuRoC field of view") {
    const auto cam = euroc_cam0();
    std::mt19937 rng(1);
    int n = 0;
    for (int i = 0; i < 2000; ++i) {
      const Eigen::Vector3d P = random_point(rng, 0.9);  // ~52 degrees, past the image corners
      Eigen::Vector2d uv = Eigen::Vector2d::Zero();
      REQUIRE(cam.project(P, uv).ok());
      Eigen::Vector3d b = Eigen::Vector3d::Zero();
      REQUIRE(cam.unproject(uv, b).ok());
      CHECK(std::abs(b.norm() - 1.0) < 1e-12);
      CHECK((b - P.normalized()).norm() < 1e-9);
      ++n;
    }
    // Pixel -> ray -> pixel over the whole image.
    for (double v = 0; v <= 480; v += 40) {
      for (double u = 0; u <= 752; u += 47) {
        Eigen::Vector3d b = Eigen::Vector3d::Zero();
        REQUIRE(cam.unproject(Eigen::Vector2d(u, v), b).ok());
        Eigen::Vector2d uv = Eigen::Vector2d::Zero();
        REQUIRE(cam.project(b * 3.0, uv).ok());
        CHECK((uv - Eigen::Vector2d(u, v)).norm() < 1e-8);
      }
    }
    CHECK(n == 2000);
  }

  TEST_CASE("pinhole-radtan: Jacobians match central finite differences") {
    std::mt19937 rng(2);
    for (int i = 0; i < 200; ++i) check_jacobians(euroc_cam0(), random_point(rng, 0.8));
    // The distortion Jacobian on its own.
    const auto cam = euroc_cam0();
    Eigen::Matrix2d J = Eigen::Matrix2d::Zero();
    const Eigen::Vector2d n(0.31, -0.42);
    cam.distort(n, &J);
    for (int j = 0; j < 2; ++j) {
      Eigen::Vector2d e = Eigen::Vector2d::Zero();
      e[j] = 1e-7;
      const Eigen::Vector2d fd = (cam.distort(n + e) - cam.distort(n - e)) / 2e-7;
      CHECK((fd - J.col(j)).norm() < 1e-7);
    }
  }

  TEST_CASE("equidistant: round trips up to 95 degrees off axis") {
    const auto cam = fisheye();
    std::mt19937 rng(3);
    for (int i = 0; i < 2000; ++i) {
      const Eigen::Vector3d P = random_point(rng, 95.0 * M_PI / 180.0);
      Eigen::Vector2d uv = Eigen::Vector2d::Zero();
      REQUIRE(cam.project(P, uv).ok());
      Eigen::Vector3d b = Eigen::Vector3d::Zero();
      REQUIRE(cam.unproject(uv, b).ok());
      CHECK((b - P.normalized()).norm() < 1e-9);
    }
    // Exactly on the axis and very near it.
    Eigen::Vector2d uv = Eigen::Vector2d::Zero();
    REQUIRE(cam.project(Eigen::Vector3d(0, 0, 2), uv).ok());
    CHECK(uv.x() == doctest::Approx(cam.cx));
    CHECK(uv.y() == doctest::Approx(cam.cy));
    Eigen::Vector3d b = Eigen::Vector3d::Zero();
    REQUIRE(cam.unproject(Eigen::Vector2d(cam.cx, cam.cy), b).ok());
    CHECK((b - Eigen::Vector3d::UnitZ()).norm() < 1e-12);
    // theta_d = theta for zero coefficients: the image radius is f * angle.
    equidistant_d ideal;
    ideal.fx = ideal.fy = 300;
    REQUIRE(ideal.project(Eigen::Vector3d(1, 0, 0), uv).ok());  // 90 degrees
    CHECK(uv.x() == doctest::Approx(300 * M_PI / 2));
  }

  TEST_CASE("equidistant: Jacobians match finite differences, near the axis too") {
    std::mt19937 rng(4);
    for (int i = 0; i < 200; ++i) check_jacobians(fisheye(), random_point(rng, 1.5));
    check_jacobians(fisheye(), Eigen::Vector3d(1e-9, -2e-9, 1.0));  // the series branch
    check_jacobians(fisheye(), Eigen::Vector3d(2e-4, 1e-4, 1.5));   // just outside it
    check_jacobians(fisheye(), Eigen::Vector3d(0.3, 0.2, -0.05));   // behind the image plane
  }

  TEST_CASE_TEMPLATE("float models agree with double", T, float, double) {
    const auto rd = euroc_cam0();
    const auto rf = rd.cast<T>();
    const auto ed = fisheye();
    const auto ef = ed.template cast<T>();
    std::mt19937 rng(5);
    for (int i = 0; i < 500; ++i) {
      const Eigen::Vector3d P = random_point(rng, 0.8);
      const Eigen::Matrix<T, 3, 1> Pf = P.cast<T>();
      Eigen::Vector2d a = Eigen::Vector2d::Zero();
      Eigen::Matrix<T, 2, 1> b = Eigen::Matrix<T, 2, 1>::Zero();
      REQUIRE(rd.project(P, a).ok());
      REQUIRE(rf.project(Pf, b).ok());
      CHECK((a - b.template cast<double>()).norm() < 2e-3);
      Eigen::Matrix<T, 3, 1> ray = Eigen::Matrix<T, 3, 1>::Zero();
      REQUIRE(rf.unproject(b, ray).ok());
      CHECK((ray.template cast<double>() - P.normalized()).norm() < 2e-5);
      REQUIRE(ed.project(P, a).ok());
      REQUIRE(ef.project(Pf, b).ok());
      CHECK((a - b.template cast<double>()).norm() < 2e-3);
      REQUIRE(ef.unproject(b, ray).ok());
      CHECK((ray.template cast<double>() - P.normalized()).norm() < 2e-5);
    }
  }

  TEST_CASE("failures are statuses and leave outputs untouched") {
    const auto cam = euroc_cam0();
    Eigen::Vector2d uv(-7, -7);
    Eigen::Vector3d b(9, 9, 9);
    CHECK(cam.project(Eigen::Vector3d(0, 0, -1), uv) == errc::invalid_argument);
    CHECK(cam.project(Eigen::Vector3d(0, 0, 0), uv) == errc::invalid_argument);
    CHECK(cam.project(Eigen::Vector3d(NAN, 0, 1), uv) == errc::not_finite);
    CHECK(cam.unproject(Eigen::Vector2d(INFINITY, 0), b) == errc::not_finite);
    // With k1 < 0 alone the radial map r (1 + k1 r^2) peaks at r = sqrt(-1 / (3 k1)); distorted
    // radii above its maximum have no undistorted point.
    pinhole_radtan_d barrel{400, 400, 320, 240, -0.5, 0, 0, 0};
    const double r_max = std::sqrt(2.0 / 3.0) * (1 - 0.5 * 2.0 / 3.0);
    CHECK(barrel.unproject(Eigen::Vector2d(320 + 400 * 0.99 * r_max, 240), b).ok());
    b = Eigen::Vector3d(9, 9, 9);
    CHECK(barrel.unproject(Eigen::Vector2d(320 + 400 * 1.01 * r_max, 240), b) ==
          errc::not_converged);
    // Further out Newton can reach a point-mirrored root past the fold (both eigenvalues of
    // the distortion Jacobian negative); it must be refused as well.
    for (double rd : {0.6, 0.72, 0.9, 1.2})
      CHECK(barrel.unproject(Eigen::Vector2d(320 - 400 * 0.55 * rd, 240 - 400 * 0.83 * rd), b) ==
            errc::not_converged);
    CHECK(uv == Eigen::Vector2d(-7, -7));
    CHECK(b == Eigen::Vector3d(9, 9, 9));
    pinhole_radtan_d bad = cam;
    bad.fx = -1;
    CHECK(bad.validate() == errc::invalid_argument);
    bad.fx = NAN;
    CHECK(bad.validate() == errc::not_finite);

    const auto fe = fisheye();
    CHECK(fe.project(Eigen::Vector3d(0, 0, -1), uv) == errc::invalid_argument);  // 180 degrees
    CHECK(fe.project(Eigen::Vector3d(0, 0, 0), uv) == errc::invalid_argument);
    CHECK(fe.unproject(Eigen::Vector2d(1e5, 0), b) == errc::not_converged);
    CHECK(uv == Eigen::Vector2d(-7, -7));
    CHECK(b == Eigen::Vector3d(9, 9, 9));
    // Where theta_d(theta) decreases the model is not invertible: project refuses.
    equidistant_d folding = fe;
    folding.k1 = -0.5;
    folding.max_theta = 3.0;
    CHECK(folding.project(Eigen::Vector3d(2.0, 0, 0.2), uv) == errc::invalid_argument);
  }

  TEST_CASE("any_camera dispatches to the model it holds, without allocating") {
    const any_camera<double> a(euroc_cam0()), e(fisheye());
    CHECK(a.kind == model_kind::pinhole_radtan);
    CHECK(e.kind == model_kind::equidistant);
    quadnav_test::alloc_counter allocs;
    const Eigen::Vector3d P(0.2, -0.1, 1.3);
    Eigen::Vector2d u1 = Eigen::Vector2d::Zero(), u2 = Eigen::Vector2d::Zero();
    Eigen::Matrix<double, 2, 3> J1 = Eigen::Matrix<double, 2, 3>::Zero(), J2 = J1;
    REQUIRE(a.project(P, u1, &J1).ok());
    REQUIRE(euroc_cam0().project(P, u2, &J2).ok());
    CHECK(u1 == u2);
    CHECK(J1 == J2);
    REQUIRE(e.project(P, u1).ok());
    REQUIRE(fisheye().project(P, u2).ok());
    CHECK(u1 == u2);
    Eigen::Vector3d b = Eigen::Vector3d::Zero();
    REQUIRE(e.unproject(u1, b).ok());
    CHECK((b - P.normalized()).norm() < 1e-9);
    CHECK(allocs.count() == 0);
  }
}
