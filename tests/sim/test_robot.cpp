// The closed-loop robot: velocity responses, circles, the gait while walking, an IMU consistent
// with the motion under changing commands, bad input refused, no allocation.
#include <doctest/doctest.h>

#include <cmath>
#include <vector>

#include <Eigen/Cholesky>

#include "quadnav/sim/robot.hpp"
#include "test_support.hpp"

using namespace quadnav;
using namespace quadnav::sim;

namespace {

struct command {
  double vx = 0, vy = 0, yaw_rate = 0;
};

struct collect {
  std::vector<imu::imu_sample<double>> samples;
  void on_sample(const imu::imu_sample<double>& s) { samples.push_back(s); }
};

struct count_only {
  long n = 0;
  void on_sample(const imu::imu_sample<double>&) noexcept { ++n; }
};

robot_params noise_free() {
  robot_params p;
  p.imu_noise.accel_noise_density = 1e-300;
  p.imu_noise.gyro_noise_density = 1e-300;
  p.imu_noise.accel_random_walk = 0.0;
  p.imu_noise.gyro_random_walk = 0.0;
  p.gyro_bias_initial = p.accel_bias_initial = 0.0;
  return p;
}

Eigen::Quaterniond exp_q(const Eigen::Vector3d& w) {
  const double a = w.norm();
  return a < 1e-15 ? Eigen::Quaterniond::Identity()
                   : Eigen::Quaterniond(Eigen::AngleAxisd(a, w / a));
}

}  // namespace

TEST_SUITE("sim/robot") {
  TEST_CASE("standing still: no motion, the IMU reads gravity") {
    robot r(noise_free(), 1);
    collect c;
    REQUIRE(r.advance(command{}, 1.0, c).ok());
    CHECK(c.samples.size() == 401);  // t = 0, 2.5 ms, ..., 1 s
    CHECK(r.time() == doctest::Approx(1.0));
    CHECK(r.state().p.head<2>().norm() < 1e-15);
    CHECK(r.state().p.z() == doctest::Approx(0.30));
    for (const auto& s : c.samples) {
      CHECK((s.accel - Eigen::Vector3d(0, 0, 9.81)).norm() < 1e-12);
      CHECK(s.gyro.norm() < 1e-12);
    }
  }

  TEST_CASE("a velocity step follows the critically damped response; circles have radius v/r") {
    robot_params p = noise_free();
    robot r(p, 2);
    count_only sink;
    const double tau = p.response_time;
    for (int k = 1; k <= 40; ++k) {
      REQUIRE(r.advance(command{0.4, 0.0, 0.0}, 0.025, sink).ok());
      const double t = 0.025 * k;
      const double want = 0.4 * (1.0 - (1.0 + t / tau) * std::exp(-t / tau));
      // the world velocity of the base (the gait adds only height and sway terms)
      CHECK(r.state().v.x() == doctest::Approx(want).epsilon(0.02).scale(0.4));
    }
    // forward distance: integral of the response
    const double t = 1.0;
    const double dist = 0.4 * (t - 2.0 * tau + (t + 2.0 * tau) * std::exp(-t / tau));
    CHECK(r.state().p.x() == doctest::Approx(dist).epsilon(1e-3));
    // circle: after the transient the distance to the centre stays v / r
    robot c(noise_free(), 3);
    REQUIRE(c.advance(command{0.4, 0.0, 0.5}, 3.0, sink).ok());
    std::vector<Eigen::Vector2d> pts;
    for (int k = 0; k < 40; ++k) {
      REQUIRE(c.advance(command{0.4, 0.0, 0.5}, 0.25, sink).ok());
      pts.push_back(c.state().p.head<2>());
    }
    // least-squares circle (Kasa): x^2 + y^2 = 2 cx x + 2 cy y + c; the mm sway averages out
    Eigen::Matrix3d ata = Eigen::Matrix3d::Zero();
    Eigen::Vector3d atb = Eigen::Vector3d::Zero();
    for (const auto& q : pts) {
      const Eigen::Vector3d row(2.0 * q.x(), 2.0 * q.y(), 1.0);
      ata += row * row.transpose();
      atb += row * q.squaredNorm();
    }
    const Eigen::Vector3d sol = ata.ldlt().solve(atb);
    const double radius = std::sqrt(sol(2) + sol(0) * sol(0) + sol(1) * sol(1));
    CHECK(radius == doctest::Approx(0.8).epsilon(0.005));
    CHECK(sink.n > 0);
  }

  TEST_CASE("walking brings the gait in: ~1 cm height oscillation at the bob frequency") {
    robot r(noise_free(), 4);
    count_only sink;
    REQUIRE(r.advance(command{0.4, 0.0, 0.0}, 2.0, sink).ok());
    double zmin = 1e9, zmax = -1e9;
    for (int k = 0; k < 400; ++k) {
      REQUIRE(r.advance(command{0.4, 0.0, 0.0}, 0.005, sink).ok());
      zmin = std::min(zmin, r.state().p.z());
      zmax = std::max(zmax, r.state().p.z());
    }
    CHECK(zmax - zmin > 0.005);
    CHECK(zmax - zmin < 0.02);
    // stopping fades it out
    REQUIRE(r.advance(command{}, 3.0, sink).ok());
    zmin = 1e9, zmax = -1e9;
    for (int k = 0; k < 200; ++k) {
      REQUIRE(r.advance(command{}, 0.005, sink).ok());
      zmin = std::min(zmin, r.state().p.z());
      zmax = std::max(zmax, r.state().p.z());
    }
    CHECK(zmax - zmin < 1e-4);
  }

  TEST_CASE("the IMU integrates back to the motion under changing commands") {
    robot r(noise_free(), 5);
    collect c;
    std::vector<metrics::stamped_pose> truth;
    std::vector<Eigen::Vector3d> vel;
    struct both {
      collect* c;
      void on_sample(const imu::imu_sample<double>& s) { c->on_sample(s); }
    } sink{&c};
    rng cmd_rng(9);
    const Eigen::Vector3d p0 = r.state().p, v0 = r.state().v;
    const Eigen::Quaterniond q0 = r.state().q;
    for (int k = 0; k < 200; ++k) {  // 10 s, a new command every 50 ms
      command u{0.3 + 0.2 * cmd_rng.normal(), 0.1 * cmd_rng.normal(), 0.4 * cmd_rng.normal()};
      REQUIRE(r.advance(u, 0.05, sink).ok());
    }
    // strapdown integration (second order) from the true initial state
    Eigen::Vector3d p = p0, v = v0;
    Eigen::Quaterniond q = q0;
    const Eigen::Vector3d g(0, 0, -9.81);
    for (std::size_t k = 0; k + 1 < c.samples.size(); ++k) {
      const double dt = static_cast<double>(c.samples[k + 1].t_ns - c.samples[k].t_ns) * 1e-9;
      const Eigen::Vector3d a0 = q * c.samples[k].accel + g;
      const Eigen::Quaterniond q1 =
          (q * exp_q(0.5 * (c.samples[k].gyro + c.samples[k + 1].gyro) * dt)).normalized();
      const Eigen::Vector3d a1 = q1 * c.samples[k + 1].accel + g;
      p += v * dt + dt * dt / 6.0 * (2.0 * a0 + a1);
      v += 0.5 * dt * (a0 + a1);
      q = q1;
    }
    MESSAGE("10 s dead reckoning on the ideal IMU: " << (p - r.state().p).norm() << " m");
    CHECK((p - r.state().p).norm() < 0.01);
    CHECK(q.angularDistance(r.state().q) < 1e-3);
  }

  TEST_CASE("bad input is refused with the state unchanged; advance does not allocate") {
    robot r(robot_params{}, 6);
    count_only sink;
    REQUIRE(r.advance(command{0.2, 0, 0}, 0.5, sink).ok());
    const body_state before = r.state();
    CHECK(r.advance(command{NAN, 0, 0}, 0.05, sink) == errc::not_finite);
    CHECK(r.advance(command{0.2, 0, 0}, 0.0, sink) == errc::invalid_argument);
    CHECK(r.advance(command{0.2, 0, 0}, -1.0, sink) == errc::invalid_argument);
    CHECK(r.state().p == before.p);
    CHECK(r.time() == before.t);
    quadnav_test::alloc_counter allocs;
    for (int k = 0; k < 100; ++k) REQUIRE(r.advance(command{0.3, 0.1, 0.2}, 0.05, sink).ok());
    CHECK(allocs.count() == 0);
    CHECK(sink.n == 201 + 2000);
  }
}
