// The visual pose error model: each term has the statistics its parameters say, seeds reproduce,
// bad input is refused without changing state, and measuring never allocates.
#include <doctest/doctest.h>

#include <cmath>
#include <cstring>
#include <vector>

#include "quadnav/sim/visual_pose_model.hpp"
#include "test_support.hpp"

using namespace quadnav;
using namespace quadnav::sim;
using metrics::stamped_pose;

namespace {

constexpr double k_pi = 3.14159265358979323846;

stamped_pose truth_at(double t) {
  stamped_pose s;
  s.t = t;
  s.p = Eigen::Vector3d(std::cos(0.3 * t), std::sin(0.3 * t), 0.3 + 0.01 * std::sin(12.0 * t));
  s.q = Eigen::Quaterniond(Eigen::AngleAxisd(0.3 * t + 1.5, Eigen::Vector3d::UnitZ()));
  return s;
}

double rotation_angle(const Eigen::Quaterniond& a, const Eigen::Quaterniond& b) {
  return a.angularDistance(b);
}

struct stats {
  double sum = 0, sum2 = 0;
  long n = 0;
  void add(double x) {
    sum += x;
    sum2 += x * x;
    ++n;
  }
  double mean() const { return sum / static_cast<double>(n); }
  double std() const { return std::sqrt(sum2 / static_cast<double>(n) - mean() * mean()); }
};

}  // namespace

TEST_SUITE("sim/visual_pose_model") {
  TEST_CASE("all terms off: the stream is the truth") {
    visual_pose_model m(visual_pose_params::perfect(), 7);
    for (int i = 0; i < 100; ++i) {
      const stamped_pose s = truth_at(0.05 * i);
      visual_pose_measurement out;
      REQUIRE(m.measure(s, 0.1 * i, out).ok());
      CHECK(out.valid);
      CHECK(out.t_meas == s.t);
      CHECK(out.t_arrival == s.t);
      CHECK((out.p - s.p).norm() < 1e-15);
      CHECK(rotation_angle(out.q, s.q) < 1e-7);
      CHECK(out.flags == visual_flag_none);
    }
  }

  TEST_CASE("same seed, same stream bit for bit; other seed, other stream; reset replays") {
    visual_pose_params p;  // defaults: every term on
    visual_pose_model a(p, 42), b(p, 42), c(p, 43);
    std::vector<visual_pose_measurement> first;
    bool any_difference = false;
    for (int i = 0; i < 4000; ++i) {
      const stamped_pose s = truth_at(0.05 * i);
      visual_pose_measurement ma, mb, mc;
      REQUIRE(a.measure(s, 0.7 * i, ma).ok());
      REQUIRE(b.measure(s, 0.7 * i, mb).ok());
      REQUIRE(c.measure(s, 0.7 * i, mc).ok());
      CHECK(std::memcmp(ma.p.data(), mb.p.data(), sizeof(double) * 3) == 0);
      CHECK(std::memcmp(ma.q.coeffs().data(), mb.q.coeffs().data(), sizeof(double) * 4) == 0);
      CHECK(ma.t_arrival == mb.t_arrival);
      CHECK(ma.valid == mb.valid);
      if (ma.valid && mc.valid && ma.p != mc.p) any_difference = true;
      first.push_back(ma);
    }
    CHECK(any_difference);
    a.reset();
    for (int i = 0; i < 4000; ++i) {
      visual_pose_measurement ma;
      REQUIRE(a.measure(truth_at(0.05 * i), 0.7 * i, ma).ok());
      CHECK(ma.p == first[static_cast<std::size_t>(i)].p);
    }
  }

  TEST_CASE("white noise has the configured sigma") {
    visual_pose_params p = visual_pose_params::perfect();
    p.position_noise = 0.004;
    p.rotation_noise = 0.003;
    visual_pose_model m(p, 1);
    stats ex, ez, er;
    for (int i = 0; i < 40000; ++i) {
      const stamped_pose s = truth_at(0.05 * i);
      visual_pose_measurement out;
      REQUIRE(m.measure(s, std::nan(""), out).ok());
      ex.add(out.p.x() - s.p.x());
      ez.add(out.p.z() - s.p.z());
      // body-frame rotation error vector
      const Eigen::AngleAxisd aa(s.q.conjugate() * out.q);
      er.add((aa.angle() * aa.axis()).x());
    }
    CHECK(std::abs(ex.mean()) < 0.0001);
    CHECK(ex.std() == doctest::Approx(0.004).epsilon(0.03));
    CHECK(ez.std() == doctest::Approx(0.004).epsilon(0.03));
    CHECK(er.std() == doctest::Approx(0.003).epsilon(0.03));
  }

  TEST_CASE("drift is Ornstein-Uhlenbeck with the stationary sigma density*sqrt(tau/2)") {
    visual_pose_params p = visual_pose_params::perfect();
    p.drift_position_density = 0.004;
    p.drift_time_constant = 10.0;
    stats d;
    // many independent runs, sampled after 5 time constants
    for (std::uint64_t seed = 0; seed < 400; ++seed) {
      visual_pose_model m(p, seed);
      visual_pose_measurement out;
      for (int i = 0; i < 1000; ++i) REQUIRE(m.measure(truth_at(0.05 * i), 0.0, out).ok());
      d.add(m.drift_position().x());
      d.add(m.drift_position().y());
    }
    const double expected_sigma = 0.004 * std::sqrt(10.0 / 2.0);
    CHECK(d.std() == doctest::Approx(expected_sigma).epsilon(0.08));

    // tau = 0: a random walk whose variance grows as density^2 t
    p.drift_time_constant = 0.0;
    stats w;
    for (std::uint64_t seed = 0; seed < 400; ++seed) {
      visual_pose_model m(p, seed);
      visual_pose_measurement out;
      for (int i = 0; i <= 400; ++i) REQUIRE(m.measure(truth_at(0.05 * i), 0.0, out).ok());
      w.add(m.drift_position().x());
      w.add(m.drift_position().z());
    }
    CHECK(w.std() == doctest::Approx(0.004 * std::sqrt(20.0)).epsilon(0.08));
  }

  TEST_CASE("latency: arrival = exposure + delay, in order, mean as configured") {
    visual_pose_params p = visual_pose_params::perfect();
    p.latency = 0.06;
    p.latency_jitter = 0.005;
    p.latency_min = 0.02;
    visual_pose_model m(p, 3);
    stats lat;
    double prev = -1.0;
    for (int i = 0; i < 20000; ++i) {
      visual_pose_measurement out;
      REQUIRE(m.measure(truth_at(0.05 * i), 0.0, out).ok());
      CHECK(out.t_arrival >= out.t_meas + 0.02);
      CHECK(out.t_arrival >= prev);
      prev = out.t_arrival;
      lat.add(out.t_arrival - out.t_meas);
    }
    CHECK(lat.mean() == doctest::Approx(0.06).epsilon(0.01));
    CHECK(lat.std() == doctest::Approx(0.005).epsilon(0.05));
  }

  TEST_CASE("vibration jitter is locked to the gait phase") {
    visual_pose_params p = visual_pose_params::perfect();
    p.vibration_position = 0.002;
    visual_pose_model m(p, 5);
    // The error projected on sin/cos of the phase has amplitude 0.002 on every body axis.
    Eigen::Vector3d s_sum = Eigen::Vector3d::Zero(), c_sum = Eigen::Vector3d::Zero();
    const int n = 10000;
    for (int i = 0; i < n; ++i) {
      const stamped_pose s = truth_at(0.05 * i);
      const double phase = 2.0 * k_pi * 0.37 * i;  // not commensurate with the frame rate
      visual_pose_measurement out;
      REQUIRE(m.measure(s, phase, out).ok());
      const Eigen::Vector3d e_body = s.q.conjugate() * (out.p - s.p);
      s_sum += e_body * std::sin(phase);
      c_sum += e_body * std::cos(phase);
    }
    for (int k = 0; k < 3; ++k) {
      const double amp = 2.0 / n * std::hypot(s_sum[k], c_sum[k]);
      CHECK(amp == doctest::Approx(0.002).epsilon(0.02));
    }
    // Without a phase there is no vibration term.
    visual_pose_model m2(p, 5);
    visual_pose_measurement out;
    REQUIRE(m2.measure(truth_at(1.0), std::nan(""), out).ok());
    CHECK((out.p - truth_at(1.0).p).norm() < 1e-15);
  }

  TEST_CASE("outliers are rare, large and flagged") {
    visual_pose_params p = visual_pose_params::perfect();
    p.outlier_probability = 0.01;
    p.outlier_position = 0.2;
    visual_pose_model m(p, 11);
    int outliers = 0;
    const int n = 50000;
    for (int i = 0; i < n; ++i) {
      const stamped_pose s = truth_at(0.05 * i);
      visual_pose_measurement out;
      REQUIRE(m.measure(s, 0.0, out).ok());
      const bool flagged = (out.flags & visual_flag_outlier) != 0;
      if (flagged) ++outliers;
      if (!flagged) CHECK((out.p - s.p).norm() < 1e-15);
    }
    CHECK(outliers == doctest::Approx(0.01 * n).epsilon(0.1));
  }

  TEST_CASE("dark stretches: no pose inside, a relocalisation jump after") {
    visual_pose_params p = visual_pose_params::perfect();
    REQUIRE(p.dark_intervals.push_back(time_interval{10.0, 12.0}));
    p.relocalisation_position = 0.05;
    visual_pose_model m(p, 9);
    int dark = 0;
    for (int i = 0; i < 400; ++i) {
      const stamped_pose s = truth_at(0.05 * i);
      visual_pose_measurement out;
      REQUIRE(m.measure(s, 0.0, out).ok());
      const bool inside = s.t >= 10.0 && s.t < 12.0;
      CHECK(out.valid == !inside);
      if (inside) ++dark;
      if (i == 240) {  // t = 12.0, the first frame after
        CHECK((out.flags & visual_flag_after_dropout) != 0);
        CHECK((out.flags & visual_flag_relocalised) != 0);
        CHECK((out.p - s.p).norm() > 1e-4);
      }
      if (i < 200) CHECK((out.p - s.p).norm() < 1e-15);
    }
    CHECK(dark == 40);

    // Random dropouts: the share of dark time is about rate * duration / (1 + rate * duration).
    visual_pose_params r = visual_pose_params::perfect();
    r.dropout_rate = 0.05;
    r.dropout_duration = 2.0;
    visual_pose_model mr(r, 13);
    int dark_frames = 0;
    const int n = 200000;
    for (int i = 0; i < n; ++i) {
      visual_pose_measurement out;
      REQUIRE(mr.measure(truth_at(0.05 * i), 0.0, out).ok());
      if (!out.valid) ++dark_frames;
    }
    const double share = static_cast<double>(dark_frames) / n;
    CHECK(share == doctest::Approx(0.1 / 1.1).epsilon(0.12));
  }

  TEST_CASE("bad input is refused and leaves the state intact; no allocation") {
    visual_pose_params p;
    visual_pose_model a(p, 77), b(p, 77);
    visual_pose_measurement out, ref;
    REQUIRE(a.measure(truth_at(0.0), 0.0, out).ok());
    REQUIRE(b.measure(truth_at(0.0), 0.0, ref).ok());
    stamped_pose nan_pose = truth_at(0.05);
    nan_pose.p.x() = std::nan("");
    CHECK(a.measure(nan_pose, 0.0, out) == errc::not_finite);
    CHECK(a.measure(truth_at(0.0), 0.0, out) == errc::out_of_order);
    CHECK(a.measure(truth_at(-1.0), 0.0, out) == errc::out_of_order);
    quadnav_test::alloc_counter allocs;
    for (int i = 1; i < 500; ++i) {
      REQUIRE(a.measure(truth_at(0.05 * i), 0.3 * i, out).ok());
      REQUIRE(b.measure(truth_at(0.05 * i), 0.3 * i, ref).ok());
      CHECK(out.p == ref.p);
    }
    CHECK(allocs.count() == 0);
  }

  TEST_CASE("simulate_visual_poses decimates ground truth to the camera rate") {
    metrics::trajectory gt;
    for (int i = 0; i < 2000; ++i) gt.poses.push_back(truth_at(0.005 * i));  // 200 Hz, 10 s
    auto frames = simulate_visual_poses(gt, visual_pose_params::perfect(), 1, 20.0);
    REQUIRE(frames.has_value());
    CHECK(frames->size() == 200);
    for (std::size_t i = 1; i < frames->size(); ++i)
      CHECK((*frames)[i].t_meas - (*frames)[i - 1].t_meas == doctest::Approx(0.05).epsilon(1e-6));
    std::vector<double> wrong(3, 0.0);
    CHECK(simulate_visual_poses(gt, visual_pose_params{}, 1, 20.0, &wrong).error() ==
          errc::bad_size);
  }
}
