// The patrol simulator: a C2 route, analytic derivatives that agree with finite differences, an
// IMU that integrates back to the ground truth (exactly without noise, within its noise with
// it), the configured gait peak in the simulated IMU spectrum, and reproducibility per seed;
// the reader of the visual_poses.csv files it writes.
#include <doctest/doctest.h>

#include <cmath>
#include <cstring>
#include <vector>

#include "quadnav/sim/patrol.hpp"
#include "quadnav/sim/patrol_io.hpp"
#include "test_support.hpp"

using namespace quadnav;
using namespace quadnav::sim;

namespace {

Eigen::Quaterniond exp_q(const Eigen::Vector3d& w) {
  const double a = w.norm();
  if (a < 1e-15) return Eigen::Quaterniond::Identity();
  return Eigen::Quaterniond(Eigen::AngleAxisd(a, w / a));
}

struct nav_state {
  Eigen::Vector3d p, v;
  Eigen::Quaterniond q;
};

/// Second-order strapdown integration of IMU samples [first, last] from the true state at
/// `first` (biases `ba`, `bg` subtracted).
nav_state integrate(const std::vector<imu::imu_sample<double>>& imu, std::size_t first,
                    std::size_t last, const nav_state& start, const Eigen::Vector3d& ba,
                    const Eigen::Vector3d& bg, double gravity = 9.81) {
  nav_state s = start;
  const Eigen::Vector3d g(0, 0, -gravity);
  for (std::size_t k = first; k < last; ++k) {
    const double dt = static_cast<double>(imu[k + 1].t_ns - imu[k].t_ns) * 1e-9;
    const Eigen::Vector3d w = 0.5 * (imu[k].gyro + imu[k + 1].gyro) - bg;
    const Eigen::Vector3d a0 = s.q * (imu[k].accel - ba) + g;
    const Eigen::Quaterniond q1 = (s.q * exp_q(w * dt)).normalized();
    const Eigen::Vector3d a1 = q1 * (imu[k + 1].accel - ba) + g;
    s.p += s.v * dt + dt * dt / 6.0 * (2.0 * a0 + a1);
    s.v += 0.5 * dt * (a0 + a1);
    s.q = q1;
  }
  return s;
}

nav_state truth_state(const patrol_data& d, std::size_t k) {
  return {d.ground_truth.poses[k].p, d.ground_truth.extras[k].v, d.ground_truth.poses[k].q};
}

patrol_config noise_free(double seconds, double rate = 400.0) {
  patrol_config c;
  c.duration = seconds;
  c.imu_rate = rate;
  c.imu_noise.accel_noise_density = 1e-300;  // valid() wants positive densities
  c.imu_noise.gyro_noise_density = 1e-300;
  c.imu_noise.accel_random_walk = 0.0;
  c.imu_noise.gyro_random_walk = 0.0;
  c.gyro_bias_initial = c.accel_bias_initial = 0.0;
  c.visual = visual_pose_params::perfect();
  return c;
}

}  // namespace

TEST_SUITE("sim/patrol") {
  TEST_CASE("the square route closes, stays near the polyline and has continuous curvature") {
    auto r = smooth_route::make(square_route(3.0), true, 0.4);
    REQUIRE(r.has_value());
    const path_point a = r->at(0.0), b = r->at(r->length());
    CHECK((a.p - b.p).norm() < 1e-12);
    CHECK(b.heading - a.heading == doctest::Approx(2.0 * 3.14159265358979323846).epsilon(1e-12));
    double max_jump = 0.0, max_dist = 0.0;
    const double ds = 1e-3;
    for (double s = ds; s < r->length(); s += ds) {
      const path_point p0 = r->at(s - ds), p1 = r->at(s), p2 = r->at(s + ds);
      max_jump = std::max(max_jump, std::abs(p1.curvature - p0.curvature));
      // d position / ds is the unit tangent; d heading / ds the curvature
      const Eigen::Vector2d tan = (p2.p - p0.p) / (2.0 * ds);
      CHECK(tan.x() == doctest::Approx(std::cos(p1.heading)).epsilon(1e-5));
      CHECK((p2.heading - p0.heading) / (2.0 * ds) ==
            doctest::Approx(p1.curvature).epsilon(1e-4).scale(1.0));
      // distance to the square's outline
      const double x = p1.p.x(), y = p1.p.y();
      const double d = std::min({std::abs(y), std::abs(x - 3.0), std::abs(y - 3.0), std::abs(x)});
      max_dist = std::max(max_dist, d);
    }
    CHECK(max_jump < 0.01);  // curvature changes by < 0.01 1/m per mm: no steps
    CHECK(max_dist < 0.2);   // the corner cut of a 0.4 m turn radius
    // bad routes
    CHECK(smooth_route::make({Eigen::Vector2d(0, 0)}, false, 0.4).error() ==
          errc::invalid_argument);
    CHECK(
        smooth_route::make(
            {Eigen::Vector2d(0, 0), Eigen::Vector2d(0.5, 0), Eigen::Vector2d(0.5, 0.5)}, true, 0.4)
            .error() == errc::invalid_argument);  // too short for turns
    CHECK(
        smooth_route::make({Eigen::Vector2d(0, 0), Eigen::Vector2d(NAN, 0)}, false, 0.4).error() ==
        errc::not_finite);
  }

  TEST_CASE("analytic velocity, acceleration and body rate agree with finite differences") {
    patrol_config c;
    auto m = patrol_motion::make(c);
    REQUIRE(m.has_value());
    const double h = 1e-4;
    for (double t : {0.7, 1.5, 3.3, 9.1, 12.25, 17.8, 31.4, 47.0}) {
      const body_state s0 = m->state_at(t - h), s1 = m->state_at(t), s2 = m->state_at(t + h);
      const Eigen::Vector3d v_fd = (s2.p - s0.p) / (2.0 * h);
      const Eigen::Vector3d a_fd = (s2.p - 2.0 * s1.p + s0.p) / (h * h);
      INFO("t = " << t);
      CHECK((v_fd - s1.v).norm() < 1e-6);
      CHECK((a_fd - s1.a).norm() < 1e-3);
      const Eigen::Quaterniond dq = s0.q.conjugate() * s2.q;
      const Eigen::AngleAxisd aa(dq);
      const Eigen::Vector3d w_fd = aa.angle() * aa.axis() / (2.0 * h);
      CHECK((w_fd - s1.omega).norm() < 1e-5);
    }
  }

  TEST_CASE("noise-free IMU integrates back to the ground truth, with second-order convergence") {
    double err[2] = {0, 0}, rot[2] = {0, 0};
    const double rates[2] = {250.0, 500.0};
    for (int i = 0; i < 2; ++i) {
      auto d = simulate_patrol(noise_free(20.0, rates[i]), 1);
      REQUIRE(d.has_value());
      const std::size_t last = d->imu.size() - 1;
      const nav_state s = integrate(d->imu, 0, last, truth_state(*d, 0), Eigen::Vector3d::Zero(),
                                    Eigen::Vector3d::Zero());
      err[i] = (s.p - d->ground_truth.poses[last].p).norm();
      rot[i] = s.q.angularDistance(d->ground_truth.poses[last].q);
    }
    MESSAGE("20 s dead reckoning on ideal IMU: " << err[0] << " m at 250 Hz, " << err[1]
                                                 << " m at 500 Hz; attitude " << rot[0] << ", "
                                                 << rot[1] << " rad");
    CHECK(rot[0] < 1e-3);
    CHECK(rot[1] < 0.25 * rot[0] * 1.5);
    CHECK(err[0] < 0.02);
    CHECK(err[1] < 0.25 * err[0] * 1.5);  // halving dt cuts the error about 4x
  }

  TEST_CASE("noisy IMU integrates back within its noise (eq. 13 statistics over seeds)") {
    patrol_config c;
    c.duration = 4.0;
    c.visual = visual_pose_params::perfect();
    const double t_int = 3.0;  // integrate from t = 1 s to 4 s
    double sum_h = 0.0, sum_v = 0.0;
    const int seeds = 40;
    for (int seed = 0; seed < seeds; ++seed) {
      auto d = simulate_patrol(c, static_cast<std::uint64_t>(seed));
      REQUIRE(d.has_value());
      const std::size_t k0 = 400, k1 = 1600;
      // the biases at the start are known (from the ground-truth extras), their walk is not
      const nav_state s = integrate(d->imu, k0, k1, truth_state(*d, k0),
                                    d->ground_truth.extras[k0].ba, d->ground_truth.extras[k0].bw);
      const Eigen::Vector3d e = s.p - d->ground_truth.poses[k1].p;
      sum_h += e.x() * e.x() + e.y() * e.y();
      sum_v += e.z() * e.z();
    }
    const double rms_h = std::sqrt(sum_h / (2.0 * seeds)), rms_v = std::sqrt(sum_v / seeds);
    // predicted per-axis sigma: accel white sigma_a^2 T^3 / 3 + accel walk sigma_ba^2 T^5 / 20;
    // horizontal axes also get the tilt error from the gyro: g^2 (sigma_g^2 T^5 / 20 +
    // sigma_bg^2 T^7 / 252)
    const auto& n = c.imu_noise;
    const double T = t_int, g = 9.81;
    const double var_v = n.accel_noise_density * n.accel_noise_density * T * T * T / 3.0 +
                         n.accel_random_walk * n.accel_random_walk * std::pow(T, 5) / 20.0;
    const double var_h =
        var_v + g * g *
                    (n.gyro_noise_density * n.gyro_noise_density * std::pow(T, 5) / 20.0 +
                     n.gyro_random_walk * n.gyro_random_walk * std::pow(T, 7) / 252.0);
    MESSAGE("3 s dead reckoning: horizontal rms " << rms_h << " m (predicted " << std::sqrt(var_h)
                                                  << "), vertical " << rms_v << " m (predicted "
                                                  << std::sqrt(var_v) << ")");
    CHECK(rms_h > 0.6 * std::sqrt(var_h));
    CHECK(rms_h < 1.6 * std::sqrt(var_h));
    CHECK(rms_v > 0.6 * std::sqrt(var_v));
    CHECK(rms_v < 1.6 * std::sqrt(var_v));
  }

  TEST_CASE("the simulated IMU spectrum has the configured gait peak") {
    patrol_config c = noise_free(14.0);
    c.route = {Eigen::Vector2d(0, 0), Eigen::Vector2d(100, 0)};  // straight: no turns
    c.closed = false;
    auto d = simulate_patrol(c, 3);
    REQUIRE(d.has_value());
    // measure on the steady walk (after the 2 s ramp)
    std::vector<double> t, ax, ay, az, wx, wy;
    for (std::size_t k = 1000; k < d->imu.size(); ++k) {
      t.push_back(d->imu[k].t());
      ax.push_back(d->imu[k].accel.x());
      ay.push_back(d->imu[k].accel.y());
      az.push_back(d->imu[k].accel.z());
      wx.push_back(d->imu[k].gyro.x());
      wy.push_back(d->imu[k].gyro.y());
    }
    const gait_params m =
        measure_gait(t.data(), ax.data(), ay.data(), az.data(), wx.data(), wy.data(), t.size());
    CHECK(m.stride_frequency == doctest::Approx(c.gait.stride_frequency).epsilon(1e-3));
    for (auto ch : {gait_channel::height, gait_channel::roll, gait_channel::pitch}) {
      const gait_component want = find_component(c.gait, ch, 2);
      const gait_component got = find_component(m, ch, 2);
      CHECK(got.amplitude == doctest::Approx(want.amplitude).epsilon(0.05));
    }
    // the fundamental bob peak is where the configuration puts it
    const double peak = peak_frequency(t.data(), az.data(), t.size(), 2.5, 6.0);
    CHECK(peak == doctest::Approx(2.0 * c.gait.stride_frequency).epsilon(1e-3));
  }

  TEST_CASE("same seed, same bits; another seed, other noise") {
    patrol_config c;
    c.duration = 10.0;
    auto a = simulate_patrol(c, 11), b = simulate_patrol(c, 11), x = simulate_patrol(c, 12);
    REQUIRE(a.has_value());
    REQUIRE(b.has_value());
    REQUIRE(x.has_value());
    REQUIRE(a->imu.size() == b->imu.size());
    REQUIRE(a->visual.size() == b->visual.size());
    CHECK(a->imu.size() == 4001);
    CHECK(a->visual.size() == 201);
    bool same = true;
    for (std::size_t k = 0; k < a->imu.size(); ++k) {
      same = same && std::memcmp(a->imu[k].accel.data(), b->imu[k].accel.data(), 24) == 0 &&
             std::memcmp(a->imu[k].gyro.data(), b->imu[k].gyro.data(), 24) == 0;
    }
    for (std::size_t k = 0; k < a->visual.size(); ++k)
      same = same && a->visual[k].p == b->visual[k].p &&
             a->visual[k].t_arrival == b->visual[k].t_arrival;
    CHECK(same);
    CHECK(a->imu[100].accel != x->imu[100].accel);
    CHECK(a->ground_truth.poses[100].p == x->ground_truth.poses[100].p);  // truth is not random
  }

  TEST_CASE(
      "the patrol walks the square at the configured speed with ~1 cm of height oscillation") {
    patrol_config c;
    c.duration = 60.0;
    auto d = simulate_patrol(c, 5);
    REQUIRE(d.has_value());
    double zmin = 1e9, zmax = -1e9;
    for (std::size_t k = 4000; k < 8000; ++k) {
      zmin = std::min(zmin, d->ground_truth.poses[k].p.z());
      zmax = std::max(zmax, d->ground_truth.poses[k].p.z());
    }
    MESSAGE("body height peak to peak " << (zmax - zmin) * 100.0 << " cm");
    CHECK(zmax - zmin > 0.005);
    CHECK(zmax - zmin < 0.02);
    double len = 0.0;  // horizontal path length
    for (std::size_t k = 1; k < d->ground_truth.size(); ++k) {
      Eigen::Vector3d p = d->ground_truth.poses[k].p, q = d->ground_truth.poses[k - 1].p;
      p.z() = q.z() = 0.0;
      len += (p - q).norm();
    }
    CHECK(len == doctest::Approx(0.4 * (60.0 - 1.0)).epsilon(0.01));  // ramp costs 1 s
    patrol_config bad;
    bad.route.clear();
    CHECK(simulate_patrol(bad, 1).error() == errc::invalid_argument);
    bad = patrol_config{};
    bad.imu_rate = 10.0;
    CHECK(simulate_patrol(bad, 1).error() == errc::invalid_argument);
  }

  TEST_CASE(
      "visual_poses.csv reader: a valid row, and rows the fuzzer found that name their line") {
    const std::string head =
        "#t_meas [ns],t_arrival [ns],valid,flags,p_x,p_y,p_z,q_w,q_x,q_y,q_z,camera_z\n";
    metrics::error_text err;
    auto ok = parse_visual_csv(head + "1000,31000,1,2,0.5,1,0.9,1,0,0,0,nan\n", "v.csv", &err);
    REQUIRE(ok.has_value());
    REQUIRE(ok->size() == 1);
    CHECK((*ok)[0].flags == 2);
    CHECK((*ok)[0].t_arrival == doctest::Approx(31e-6));
    struct bad_case {
      const char* row;
      errc code;
      const char* what;
    };
    const bad_case cases[] = {
        // tests/fuzz/regressions/visual_csv/flags_out_of_uint8_range.csv: was a float-to-uint8
        // conversion out of range (undefined behaviour)
        {"1000,31000,1,5015,0.5,1,0.9,1,0,0,0,nan", errc::parse_error, "flags"},
        {"1000,31000,1,1.5,0.5,1,0.9,1,0,0,0,nan", errc::parse_error, "flags"},
        // tests/fuzz/regressions/visual_csv/time_not_finite.csv: an infinite time was accepted
        {"1403715525e+18172140000,31000,1,0,0.5,1,0.9,1,0,0,0,nan", errc::not_finite,
         "NaN or infinite"},
        // a quaternion too long to normalise (its norm overflows) was accepted as a zero one
        {"1000,31000,1,0,0.5,1,0.9,1e200,0,0,0,nan", errc::invalid_argument, "norm"},
    };
    for (const auto& c : cases) {
      CAPTURE(c.row);
      auto r = parse_visual_csv(head + c.row + "\n", "v.csv", &err);
      REQUIRE_FALSE(r.has_value());
      CHECK(r.error().code() == c.code);
      CHECK(std::strstr(err.c_str(), "v.csv:2: ") == err.c_str());
      CHECK(std::strstr(err.c_str(), c.what) != nullptr);
    }
  }

  TEST_CASE("parse_route_points reads x y waypoints and names the file and line of a bad one") {
    metrics::error_text err;
    auto ok = parse_route_points("# square\n0 0\n3,0\n\n% note\n3\t3\n", "r.txt", &err);
    REQUIRE(ok.has_value());
    REQUIRE(ok->size() == 3);
    CHECK((*ok)[1].x() == 3.0);
    CHECK((*ok)[2].y() == 3.0);
    struct bad_case {
      const char* text;
      errc code;
      const char* where;
    };
    const bad_case cases[] = {
        {"0 0\n2.5\n1 1\n", errc::parse_error, "r.txt:2: "},
        {"0 0\n1 2 3\n", errc::parse_error, "r.txt:2: "},
        {"0 0\n1 x\n", errc::parse_error, "r.txt:2: "},
        {"0 0\nnan 1\n", errc::not_finite, "r.txt:2: "},
        {"0 0\n1e999 1\n", errc::not_finite, "r.txt:2: "},
        {"# only one\n0 0\n", errc::empty_input, "r.txt: "},
        {"", errc::empty_input, "r.txt: "},
    };
    for (const auto& c : cases) {
      CAPTURE(c.text);
      auto r = parse_route_points(c.text, "r.txt", &err);
      REQUIRE_FALSE(r.has_value());
      CHECK(r.error().code() == c.code);
      CHECK(std::strstr(err.c_str(), c.where) == err.c_str());
    }
    CHECK(read_route_points("/no/such/route.txt", &err).error().code() == errc::io_error);
  }
}
