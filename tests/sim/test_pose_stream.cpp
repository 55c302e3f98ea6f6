// The pose-stream generator: seeds reproduce, each error term has the statistics its parameters
// say and does not disturb the others, dark stretches and frames are where they should be, bad
// models are refused by name, and the family's draws stay in their ranges. Real EuRoC ground
// truth is used where present (the shipped 20-Hz cut always, MH_01 at 200 Hz when found).
#include <doctest/doctest.h>

#include <algorithm>
#include <cmath>
#include <complex>
#include <cstring>
#include <string>
#include <vector>

#include <Eigen/Dense>

#include "quadnav/metrics/stream_error.hpp"
#include "quadnav/sim/pose_stream.hpp"
#include "test_support.hpp"

using namespace quadnav;
using namespace quadnav::sim;
using metrics::stamped_pose;
using metrics::trajectory;

namespace {

/// A relative tolerance (doctest's Approx adds an absolute scale of 1 by default, which would
/// make every check on millimetre-sized values pass).
doctest::Approx rel(double value, double epsilon) {
  return doctest::Approx(value).epsilon(epsilon).scale(0.0);
}

constexpr double k_pi = 3.14159265358979323846;

/// A smooth 3-D loop turning about every axis, sampled at `hz` for `seconds`, starting at `t0`.
trajectory synthetic_truth(double seconds, double hz = 200.0, double t0 = 1000.0) {
  trajectory tr;
  const int n = static_cast<int>(seconds * hz) + 1;
  for (int i = 0; i < n; ++i) {
    const double s = static_cast<double>(i) / hz;
    stamped_pose p;
    p.t = t0 + s;
    p.p = Eigen::Vector3d(2.0 * std::cos(0.2 * s), 1.5 * std::sin(0.3 * s),
                          1.0 + 0.3 * std::sin(0.5 * s));
    p.q = Eigen::Quaterniond(Eigen::AngleAxisd(0.25 * s + 0.4, Eigen::Vector3d::UnitZ()) *
                             Eigen::AngleAxisd(0.2 * std::sin(0.4 * s), Eigen::Vector3d::UnitY()) *
                             Eigen::AngleAxisd(0.1 * std::sin(0.7 * s), Eigen::Vector3d::UnitX()));
    tr.poses.push_back(p);
  }
  return tr;
}

/// EuRoC cam0 extrinsic T_BS (body = IMU), from mav0/cam0/sensor.yaml.
Eigen::Isometry3d euroc_imu_T_cam0() {
  Eigen::Matrix4d m;
  m << 0.0148655429818, -0.999880929698, 0.00414029679422, -0.0216401454975,  //
      0.999557249008, 0.0149672133247, 0.025715529948, -0.064676986768,       //
      -0.0257744366974, 0.00375618835797, 0.999660727178, 0.00981073058949,   //
      0.0, 0.0, 0.0, 1.0;
  Eigen::Isometry3d t = Eigen::Isometry3d::Identity();
  t.linear() =
      Eigen::Quaterniond(Eigen::Matrix3d(m.block<3, 3>(0, 0))).normalized().toRotationMatrix();
  t.translation() = m.block<3, 1>(0, 3);
  return t;
}

/// Every error term off.
pose_error_model perfect_model() {
  pose_error_model m;
  m.white_position = m.white_rotation = 0.0;
  m.vibration_position = m.vibration_rotation = 0.0;
  m.drift_density = 0.0;
  m.outlier_share = 0.0;
  m.dropouts = 0;
  m.latency = 0.0;
  return m;
}

/// The true map_T_frame at `t` (the test's own composition of the truth).
Eigen::Isometry3d true_map_T_frame(const pose_stream& s, const trajectory& truth, double t,
                                   bool camera, const Eigen::Isometry3d& imu_T_cam) {
  auto p = metrics::interpolate(truth, t);
  REQUIRE(p.has_value());
  Eigen::Isometry3d w = Eigen::Isometry3d::Identity();
  w.linear() = p->q.toRotationMatrix();
  w.translation() = p->p;
  if (camera) w = w * imu_T_cam;
  return s.map_T_world * w;
}

/// Position error (map frame) and rotation error vector log(R_true^T R_meas) of each pose.
struct pose_errors {
  std::vector<double> t;
  std::vector<Eigen::Vector3d> dp, dr;
  std::vector<bool> outlier;
};
pose_errors errors_of(const pose_stream& s, const trajectory& truth, bool camera = false,
                      const Eigen::Isometry3d& imu_T_cam = Eigen::Isometry3d::Identity()) {
  pose_errors e;
  for (const stream_pose& sp : s.poses) {
    const Eigen::Isometry3d T = true_map_T_frame(s, truth, sp.t_meas, camera, imu_T_cam);
    const Eigen::AngleAxisd aa(Eigen::Quaterniond(T.linear()).conjugate() * sp.q);
    e.t.push_back(sp.t_meas);
    e.dp.push_back(sp.p - T.translation());
    e.dr.push_back(aa.angle() * aa.axis());
    e.outlier.push_back(sp.outlier);
  }
  return e;
}

double axis_std(const std::vector<Eigen::Vector3d>& v, int axis, double* mean_out = nullptr) {
  double s = 0, s2 = 0;
  for (const auto& x : v) s += x[axis];
  const double mean = s / static_cast<double>(v.size());
  for (const auto& x : v) s2 += (x[axis] - mean) * (x[axis] - mean);
  if (mean_out != nullptr) *mean_out = mean;
  return std::sqrt(s2 / static_cast<double>(v.size()));
}

/// Least-squares fit of a sin(w t) + b cos(w t) + c; returns the amplitude and the RMS residual.
struct sine_fit {
  double amplitude = 0, residual = 0, phase = 0;
};
sine_fit fit_sine(const std::vector<double>& t, const std::vector<double>& y, double hz) {
  const double w = 2.0 * k_pi * hz;
  Eigen::MatrixXd a(static_cast<Eigen::Index>(t.size()), 3);
  Eigen::VectorXd b(static_cast<Eigen::Index>(t.size()));
  for (std::size_t i = 0; i < t.size(); ++i) {
    const auto r = static_cast<Eigen::Index>(i);
    a(r, 0) = std::sin(w * t[i]);
    a(r, 1) = std::cos(w * t[i]);
    a(r, 2) = 1.0;
    b(r) = y[i];
  }
  const Eigen::Vector3d x = a.colPivHouseholderQr().solve(b);
  sine_fit f;
  f.amplitude = std::hypot(x[0], x[1]);
  f.phase = std::atan2(x[1], x[0]);
  f.residual = std::sqrt((a * x - b).squaredNorm() / static_cast<double>(t.size()));
  return f;
}

/// Frequency of the largest DFT magnitude of y(t) over 0.2..10 Hz in steps of 0.05 Hz.
double spectrum_peak(const std::vector<double>& t, const std::vector<double>& y) {
  double best = 0, best_f = 0;
  for (int k = 4; k <= 200; ++k) {
    const double f = 0.05 * k;
    std::complex<double> acc(0.0, 0.0);
    for (std::size_t i = 0; i < t.size(); ++i) {
      acc += y[i] * std::exp(std::complex<double>(0.0, -2.0 * k_pi * f * t[i]));
    }
    if (std::abs(acc) > best) {
      best = std::abs(acc);
      best_f = f;
    }
  }
  return best_f;
}

bool same_bits(const pose_stream& a, const pose_stream& b) {
  if (a.poses.size() != b.poses.size() || a.dropouts.size() != b.dropouts.size()) return false;
  for (std::size_t i = 0; i < a.poses.size(); ++i) {
    const stream_pose& x = a.poses[i];
    const stream_pose& y = b.poses[i];
    if (x.t_meas != y.t_meas || x.t_arrival != y.t_arrival || x.outlier != y.outlier) return false;
    if (std::memcmp(x.p.data(), y.p.data(), sizeof(double) * 3) != 0) return false;
    if (std::memcmp(x.q.coeffs().data(), y.q.coeffs().data(), sizeof(double) * 4) != 0)
      return false;
  }
  for (std::size_t i = 0; i < a.dropouts.size(); ++i) {
    if (a.dropouts[i].begin != b.dropouts[i].begin || a.dropouts[i].end != b.dropouts[i].end) {
      return false;
    }
  }
  return true;
}

const std::string k_shipped = "fusion/mh01_groundtruth_41s_71s_20hz.txt";
const std::string k_mh01 = "euroc/MH_01_easy/groundtruth_tum.txt";

}  // namespace

TEST_SUITE("sim/pose_stream") {
  TEST_CASE("same seed, same stream bit for bit; other seed, other stream") {
    const trajectory truth = synthetic_truth(120.0);
    pose_error_model m;  // white and vibration on by default
    m.drift_density = 0.0005;
    m.outlier_share = 0.05;
    m.dropouts = 2;
    m.latency = 0.04;
    auto a = make_pose_stream(truth, m, Eigen::Isometry3d::Identity(), 11);
    auto b = make_pose_stream(truth, m, Eigen::Isometry3d::Identity(), 11);
    auto c = make_pose_stream(truth, m, Eigen::Isometry3d::Identity(), 12);
    REQUIRE(a.has_value());
    REQUIRE(b.has_value());
    REQUIRE(c.has_value());
    CHECK(a->poses.size() > 2000);
    CHECK(same_bits(*a, *b));
    CHECK_FALSE(same_bits(*a, *c));
    CHECK(a->dropouts[0].begin != c->dropouts[0].begin);
    std::size_t differ = 0;
    for (std::size_t i = 0; i < std::min(a->poses.size(), c->poses.size()); ++i) {
      if (a->poses[i].p != c->poses[i].p) ++differ;
    }
    CHECK(differ > a->poses.size() / 2);
  }

  TEST_CASE("every term off: the poses are the interpolated truth in the map frame (real data)") {
    const Eigen::Isometry3d x = euroc_imu_T_cam0();
    std::vector<std::string> files = {quadnav_test::test_data(k_shipped)};
    if (quadnav_test::file_exists(quadnav_test::shared_data(k_mh01))) {
      files.push_back(quadnav_test::shared_data(k_mh01));
    } else {
      MESSAGE("skipped the 200-Hz part: optional data not found: "
              << quadnav_test::shared_data(k_mh01));
    }
    for (const std::string& f : files) {
      CAPTURE(f);
      auto truth = metrics::read_tum(f);
      REQUIRE(truth.has_value());
      for (bool camera : {false, true}) {
        CAPTURE(camera);
        pose_error_model m = perfect_model();
        m.camera_frame = camera;
        m.start = 1.33;
        auto s = make_pose_stream(*truth, m, x, 5);
        REQUIRE(s.has_value());
        const double t0 = truth->poses.front().t;
        const double span = truth->poses.back().t - t0 - 1.33;
        CHECK(s->poses.size() == static_cast<std::size_t>(std::floor(span * 20.0 + 1e-6)) + 1);
        CHECK(s->grid_poses == s->poses.size());
        CHECK(s->poses.front().t_meas == rel(t0 + 1.33, 1e-15));
        double worst_p = 0, worst_r = 0, worst_dt = 0;
        for (std::size_t i = 0; i < s->poses.size(); ++i) {
          const stream_pose& sp = s->poses[i];
          const Eigen::Isometry3d T = true_map_T_frame(*s, *truth, sp.t_meas, camera, x);
          worst_p = std::max(worst_p, (sp.p - T.translation()).norm());
          worst_r = std::max(worst_r, sp.q.angularDistance(Eigen::Quaterniond(T.linear())));
          worst_dt =
              std::max(worst_dt, std::abs(sp.t_meas - (t0 + 1.33 + static_cast<double>(i) / 20.0)));
          CHECK_FALSE(sp.outlier);
          CHECK(sp.t_arrival == sp.t_meas);
        }
        CHECK(worst_p < 1e-9);
        CHECK(worst_r < 1e-9);
        CHECK(worst_dt < 1e-6);
        // The map is the first true pose: the first pose is the identity.
        CHECK(s->poses.front().p.norm() < 1e-9);
        CHECK(s->poses.front().q.angularDistance(Eigen::Quaterniond::Identity()) < 1e-9);
        // ... which is not the world frame (EuRoC's body starts turned and tilted).
        CHECK(Eigen::AngleAxisd(s->map_T_world.linear()).angle() > 0.1);
      }
    }
  }

  TEST_CASE("start and duration select the poses; rate sets their spacing") {
    const trajectory truth = synthetic_truth(30.0);
    pose_error_model m = perfect_model();
    m.start = 2.5;
    m.duration = 10.0;
    m.rate = 15.0;
    m.vibration_hz = 2.0;
    auto s = make_pose_stream(truth, m, Eigen::Isometry3d::Identity(), 1);
    REQUIRE(s.has_value());
    CHECK(s->poses.size() == 150);
    CHECK(s->poses.front().t_meas == rel(1002.5, 1e-12));
    CHECK(s->poses.back().t_meas == rel(1002.5 + 149.0 / 15.0, 1e-12));
    CHECK(s->t_begin == s->poses.front().t_meas);
    CHECK(s->t_end == s->poses.back().t_meas);
  }

  TEST_CASE("white noise has the model's standard deviation (synthetic and real)") {
    std::vector<trajectory> truths = {synthetic_truth(400.0)};
    auto mh01 = metrics::read_tum(quadnav_test::shared_data(k_mh01));
    if (mh01.has_value()) {
      truths.push_back(*mh01);
    } else {
      MESSAGE(
          "skipped the real part: optional data not found: " << quadnav_test::shared_data(k_mh01));
    }
    for (const trajectory& truth : truths) {
      pose_error_model m = perfect_model();
      m.white_position = 0.007;
      m.white_rotation = 0.004;
      auto s = make_pose_stream(truth, m, Eigen::Isometry3d::Identity(), 21);
      REQUIRE(s.has_value());
      REQUIRE(s->poses.size() > 3000);
      const pose_errors e = errors_of(*s, truth);
      for (int a = 0; a < 3; ++a) {
        double mp = 0, mr = 0;
        CHECK(axis_std(e.dp, a, &mp) == rel(0.007, 0.10));
        CHECK(axis_std(e.dr, a, &mr) == rel(0.004, 0.10));
        CHECK(std::abs(mp) < 4.0 * 0.007 / std::sqrt(static_cast<double>(e.dp.size())));
        CHECK(std::abs(mr) < 4.0 * 0.004 / std::sqrt(static_cast<double>(e.dr.size())));
      }
      // White: consecutive errors uncorrelated.
      double c = 0, v = 0;
      for (std::size_t i = 1; i < e.dp.size(); ++i) {
        c += e.dp[i].dot(e.dp[i - 1]);
        v += e.dp[i].squaredNorm();
      }
      CHECK(std::abs(c / v) < 0.05);
    }
  }

  TEST_CASE("vibration is a sinusoid of vibration_hz with the model's amplitude per axis") {
    const trajectory truth = synthetic_truth(60.0);
    pose_error_model m = perfect_model();
    m.vibration_hz = 3.3;
    m.vibration_position = 0.004;
    m.vibration_rotation = 0.005;
    auto s = make_pose_stream(truth, m, Eigen::Isometry3d::Identity(), 3);
    REQUIRE(s.has_value());
    const pose_errors e = errors_of(*s, truth);
    std::vector<double> tr;
    for (double t : e.t) tr.push_back(t - truth.poses.front().t);
    std::vector<double> phases;
    for (int a = 0; a < 6; ++a) {
      CAPTURE(a);
      std::vector<double> y;
      for (std::size_t i = 0; i < e.t.size(); ++i) y.push_back(a < 3 ? e.dp[i][a] : e.dr[i][a - 3]);
      const double amp = a < 3 ? 0.004 : 0.005;
      const sine_fit f = fit_sine(tr, y, 3.3);
      CHECK(f.amplitude == rel(amp, 1e-6));
      CHECK(f.residual < 1e-9);
      CHECK(fit_sine(tr, y, 2.9).residual > 0.3 * amp);  // another frequency does not fit
      CHECK(spectrum_peak(tr, y) == rel(3.3, 1e-9));
      phases.push_back(f.phase);
    }
    // Independent random phase per axis.
    for (std::size_t i = 0; i < phases.size(); ++i)
      for (std::size_t j = i + 1; j < phases.size(); ++j)
        CHECK(std::abs(phases[i] - phases[j]) > 1e-3);
  }

  TEST_CASE("vibration under white noise still peaks at vibration_hz") {
    const trajectory truth = synthetic_truth(60.0);
    for (double hz : {1.0, 4.5, 8.0}) {
      pose_error_model m;  // white 5 mm, vibration 3 mm
      m.vibration_hz = hz;
      auto s = make_pose_stream(truth, m, Eigen::Isometry3d::Identity(), 8);
      REQUIRE(s.has_value());
      const pose_errors e = errors_of(*s, truth);
      std::vector<double> tr, y;
      for (std::size_t i = 0; i < e.t.size(); ++i) {
        tr.push_back(e.t[i] - truth.poses.front().t);
        y.push_back(e.dp[i][1]);
      }
      CHECK(spectrum_peak(tr, y) == rel(hz, 1e-9));
    }
  }

  TEST_CASE("outliers: share within binomial bounds, offsets and rotations in range, flagged") {
    const trajectory truth = synthetic_truth(400.0);
    pose_error_model m = perfect_model();
    m.outlier_share = 0.1;
    m.outlier_min = 0.08;
    m.outlier_max = 0.4;
    auto s = make_pose_stream(truth, m, Eigen::Isometry3d::Identity(), 99);
    REQUIRE(s.has_value());
    const pose_errors e = errors_of(*s, truth);
    const double n = static_cast<double>(e.t.size());
    std::size_t count = 0;
    double lo = 1e9, hi = 0, rmax = 0;
    bool clean_exact = true;
    for (std::size_t i = 0; i < e.t.size(); ++i) {
      if (e.outlier[i]) {
        ++count;
        lo = std::min(lo, e.dp[i].norm());
        hi = std::max(hi, e.dp[i].norm());
        rmax = std::max(rmax, e.dr[i].norm());
      } else if (e.dp[i].norm() > 1e-9 || e.dr[i].norm() > 1e-9) {
        clean_exact = false;
      }
    }
    const double sd = std::sqrt(n * 0.1 * 0.9);
    CHECK(static_cast<double>(count) > n * 0.1 - 4.0 * sd);
    CHECK(static_cast<double>(count) < n * 0.1 + 4.0 * sd);
    CHECK(lo >= 0.08 - 1e-9);
    CHECK(hi <= 0.4 + 1e-9);
    CHECK(lo < 0.08 + 0.03);  // the norms spread over the range
    CHECK(hi > 0.4 - 0.03);
    CHECK(rmax <= 5.0 * k_pi / 180.0 + 1e-9);
    CHECK(rmax > 4.5 * k_pi / 180.0);
    CHECK(clean_exact);
    // Random directions: the mean offset is small against the offsets.
    Eigen::Vector3d mean = Eigen::Vector3d::Zero();
    for (std::size_t i = 0; i < e.t.size(); ++i)
      if (e.outlier[i]) mean += e.dp[i];
    CHECK((mean / static_cast<double>(count)).norm() < 0.03);
  }

  TEST_CASE("dropouts: count, lengths, placement, and no poses inside") {
    const trajectory truth = synthetic_truth(40.0);
    std::vector<double> first_lengths;
    for (std::uint64_t seed = 1; seed <= 25; ++seed) {
      CAPTURE(seed);
      pose_error_model m = perfect_model();
      m.dropouts = 3;
      m.dropout_min = 0.5;
      m.dropout_max = 3.0;
      auto s = make_pose_stream(truth, m, Eigen::Isometry3d::Identity(), seed);
      REQUIRE(s.has_value());
      REQUIRE(s->dropouts.size() == 3);
      first_lengths.push_back(s->dropouts[0].end - s->dropouts[0].begin);
      for (std::size_t i = 0; i < 3; ++i) {
        const time_interval& d = s->dropouts[i];
        CHECK(d.end - d.begin >= 0.5 - 1e-12);
        CHECK(d.end - d.begin <= 3.0 + 1e-12);
        CHECK(d.begin >= s->t_begin + 2.0);
        CHECK(d.end <= s->t_end - 1.0 + 1e-9);
        if (i > 0) CHECK(d.begin >= s->dropouts[i - 1].end);
      }
      std::size_t dark = 0;
      for (std::size_t k = 0; k < s->grid_poses; ++k) {
        const double t = s->t_begin + static_cast<double>(k) / 20.0;
        for (const time_interval& d : s->dropouts)
          if (t >= d.begin + 1e-9 && t < d.end - 1e-9) ++dark;
      }
      std::size_t inside = 0;
      for (const stream_pose& p : s->poses)
        for (const time_interval& d : s->dropouts)
          if (p.t_meas >= d.begin && p.t_meas < d.end) ++inside;
      CHECK(inside == 0);
      // Every grid pose outside the stretches is published (within one pose per stretch edge).
      CHECK(s->poses.size() + dark <= s->grid_poses);
      CHECK(s->poses.size() + dark + 6 >= s->grid_poses);
      // The gaps in the published times are exactly the stretches.
      std::size_t gaps = 0;
      for (std::size_t i = 1; i < s->poses.size(); ++i)
        if (s->poses[i].t_meas - s->poses[i - 1].t_meas > 0.051) ++gaps;
      CHECK(gaps <= 3);
      CHECK(gaps >= 1);
    }
    std::sort(first_lengths.begin(), first_lengths.end());
    CHECK(first_lengths.back() - first_lengths.front() > 1.0);  // lengths vary with the seed

    pose_error_model too_many = perfect_model();
    too_many.dropouts = 20;  // 20 x >= 0.5 s > 40 s - 3 s
    too_many.dropout_min = 2.0;
    auto bad = make_pose_stream(truth, too_many, Eigen::Isometry3d::Identity(), 1);
    CHECK(bad.error() == errc::invalid_argument);
    CHECK(std::strstr(bad.error().message(), "dropouts") != nullptr);
  }

  TEST_CASE("latency: t_arrival - t_meas is the latency (real epoch times)") {
    auto truth = metrics::read_tum(quadnav_test::test_data(k_shipped));
    REQUIRE(truth.has_value());
    pose_error_model m;
    m.latency = 0.073;
    auto s = make_pose_stream(*truth, m, Eigen::Isometry3d::Identity(), 4);
    REQUIRE(s.has_value());
    double worst = 0;
    for (const stream_pose& p : s->poses)
      worst = std::max(worst, std::abs(p.t_arrival - p.t_meas - 0.073));
    CHECK(worst < 1e-6);  // epoch seconds ~1.4e9: the double spacing is 2.4e-7
    const trajectory syn = synthetic_truth(20.0);
    auto s2 = make_pose_stream(syn, m, Eigen::Isometry3d::Identity(), 4);
    REQUIRE(s2.has_value());
    worst = 0;
    for (const stream_pose& p : s2->poses)
      worst = std::max(worst, std::abs(p.t_arrival - p.t_meas - 0.073));
    CHECK(worst < 1e-12);
  }

  TEST_CASE("camera_frame gives cam0 poses through imu_T_cam (EuRoC extrinsic)") {
    auto truth = metrics::read_tum(quadnav_test::test_data(k_shipped));
    REQUIRE(truth.has_value());
    const Eigen::Isometry3d x = euroc_imu_T_cam0();
    pose_error_model m = perfect_model();
    auto imu = make_pose_stream(*truth, m, x, 2);
    m.camera_frame = true;
    auto cam = make_pose_stream(*truth, m, x, 2);
    REQUIRE(imu.has_value());
    REQUIRE(cam.has_value());
    REQUIRE(imu->poses.size() == cam->poses.size());
    // map_cam_T_cam_k = x^-1 (map_imu_T_imu_k) x
    double worst_p = 0, worst_r = 0, moved = 0;
    for (std::size_t i = 0; i < imu->poses.size(); ++i) {
      Eigen::Isometry3d ti = Eigen::Isometry3d::Identity();
      ti.linear() = imu->poses[i].q.toRotationMatrix();
      ti.translation() = imu->poses[i].p;
      const Eigen::Isometry3d want = x.inverse() * ti * x;
      worst_p = std::max(worst_p, (cam->poses[i].p - want.translation()).norm());
      worst_r =
          std::max(worst_r, cam->poses[i].q.angularDistance(Eigen::Quaterniond(want.linear())));
      moved = std::max(moved, (cam->poses[i].p - imu->poses[i].p).norm());
    }
    CHECK(worst_p < 1e-9);
    CHECK(worst_r < 1e-9);
    CHECK(moved > 0.05);  // the extrinsic matters
    // The camera map is the first camera pose.
    const Eigen::Isometry3d want_map = (imu->map_T_world.inverse() * x).inverse();
    CHECK((cam->map_T_world.matrix() - want_map.matrix()).norm() < 1e-9);
    // Without camera_frame, the extrinsic is ignored.
    m.camera_frame = false;
    auto imu2 = make_pose_stream(*truth, m, Eigen::Isometry3d::Identity(), 2);
    REQUIRE(imu2.has_value());
    CHECK(same_bits(*imu, *imu2));
  }

  TEST_CASE("each term has its own random stream") {
    const trajectory truth = synthetic_truth(60.0);
    pose_error_model a = perfect_model();
    a.white_position = 0.006;
    a.white_rotation = 0.003;
    auto sa = make_pose_stream(truth, a, Eigen::Isometry3d::Identity(), 77);
    REQUIRE(sa.has_value());
    const pose_errors ea = errors_of(*sa, truth);
    const double t0 = truth.poses.front().t;

    SUBCASE("changing the vibration leaves the white noise unchanged") {
      for (double hz : {2.0, 6.5}) {
        pose_error_model b = a;
        b.vibration_hz = hz;
        b.vibration_position = hz == 2.0 ? 0.003 : 0.001;
        b.vibration_rotation = 0.002;
        auto sb = make_pose_stream(truth, b, Eigen::Isometry3d::Identity(), 77);
        REQUIRE(sb.has_value());
        REQUIRE(sb->poses.size() == sa->poses.size());
        const pose_errors eb = errors_of(*sb, truth);
        std::vector<double> tr, yp, yr;
        for (std::size_t i = 0; i < ea.t.size(); ++i) {
          tr.push_back(ea.t[i] - t0);
          yp.push_back(eb.dp[i][0] - ea.dp[i][0]);
          yr.push_back(eb.dr[i][2] - ea.dr[i][2]);
        }
        // The difference is exactly the vibration: white realisation identical.
        CHECK(fit_sine(tr, yp, hz).residual < 1e-9);
        CHECK(fit_sine(tr, yp, hz).amplitude == rel(b.vibration_position, 1e-6));
        CHECK(fit_sine(tr, yr, hz).residual < 1e-9);  // one Exp of white + vibration
        CHECK(fit_sine(tr, yr, hz).amplitude == rel(0.002, 1e-6));
      }
    }
    SUBCASE("outliers, dropouts and latency leave the white noise of the other poses unchanged") {
      pose_error_model b = a;
      b.outlier_share = 0.05;
      b.dropouts = 3;
      b.latency = 0.05;
      auto sb = make_pose_stream(truth, b, Eigen::Isometry3d::Identity(), 77);
      REQUIRE(sb.has_value());
      std::size_t matched = 0, outliers = 0;
      std::size_t j = 0;
      for (const stream_pose& p : sb->poses) {
        while (j < sa->poses.size() && sa->poses[j].t_meas < p.t_meas) ++j;
        REQUIRE(j < sa->poses.size());
        REQUIRE(sa->poses[j].t_meas == p.t_meas);
        if (p.outlier) {
          ++outliers;
          continue;
        }
        CHECK((p.p == sa->poses[j].p));
        CHECK((p.q.coeffs() == sa->poses[j].q.coeffs()));
        ++matched;
      }
      CHECK(outliers > 0);
      CHECK(matched + outliers < sa->poses.size());  // some poses were dark
      CHECK(matched > 1000);
    }
    SUBCASE("drift is a random walk from zero added to the same white noise") {
      pose_error_model b = a;
      b.drift_density = 0.002;
      auto sb = make_pose_stream(truth, b, Eigen::Isometry3d::Identity(), 77);
      REQUIRE(sb.has_value());
      REQUIRE(sb->poses.size() == sa->poses.size());
      std::vector<Eigen::Vector3d> steps;
      Eigen::Vector3d prev = Eigen::Vector3d::Zero();
      double worst_rot = 0;
      for (std::size_t i = 0; i < sa->poses.size(); ++i) {
        const Eigen::Vector3d d = sb->poses[i].p - sa->poses[i].p;
        if (i == 0) CHECK(d.norm() < 1e-15);
        if (i > 0) steps.push_back(d - prev);
        prev = d;
        worst_rot = std::max(worst_rot, sb->poses[i].q.angularDistance(sa->poses[i].q));
      }
      CHECK(worst_rot < 1e-12);  // drift is position only
      for (int ax = 0; ax < 3; ++ax) {
        CHECK(axis_std(steps, ax) == rel(0.002 / std::sqrt(20.0), 0.10));
      }
    }
  }

  TEST_CASE("validate names each bad field; make_pose_stream refuses a bad model") {
    CHECK(pose_error_model{}.validate().ok());
    struct bad_case {
      const char* field;
      void (*spoil)(pose_error_model&);
    };
    const bad_case cases[] = {
        {"white_position", [](pose_error_model& m) { m.white_position = -0.001; }},
        {"white_position", [](pose_error_model& m) { m.white_position = std::nan(""); }},
        {"white_rotation", [](pose_error_model& m) { m.white_rotation = -1.0; }},
        {"vibration_hz", [](pose_error_model& m) { m.vibration_hz = 0.0; }},
        {"vibration_hz", [](pose_error_model& m) { m.vibration_hz = 10.5; }},  // > rate / 2
        {"vibration_position", [](pose_error_model& m) { m.vibration_position = -0.1; }},
        {"vibration_rotation", [](pose_error_model& m) { m.vibration_rotation = HUGE_VAL; }},
        {"drift_density", [](pose_error_model& m) { m.drift_density = -1e-4; }},
        {"outlier_share", [](pose_error_model& m) { m.outlier_share = 0.25; }},
        {"outlier_share", [](pose_error_model& m) { m.outlier_share = -0.01; }},
        {"outlier_min", [](pose_error_model& m) { m.outlier_min = -0.01; }},
        {"outlier_max", [](pose_error_model& m) { m.outlier_max = 0.01; }},  // < min
        {"dropouts", [](pose_error_model& m) { m.dropouts = -1; }},
        {"dropout_min", [](pose_error_model& m) { m.dropout_min = 0.0; }},
        {"dropout_max", [](pose_error_model& m) { m.dropout_max = 0.2; }},  // < min
        {"latency", [](pose_error_model& m) { m.latency = -0.01; }},
        {"rate", [](pose_error_model& m) { m.rate = 0.0; }},
        {"start", [](pose_error_model& m) { m.start = -1.0; }},
        {"duration", [](pose_error_model& m) { m.duration = -2.0; }},
    };
    const trajectory truth = synthetic_truth(10.0);
    for (const bad_case& c : cases) {
      CAPTURE(c.field);
      pose_error_model m;
      c.spoil(m);
      const status s = m.validate();
      CHECK(s == errc::invalid_argument);
      CHECK(std::strstr(s.message(), c.field) != nullptr);
      auto r = make_pose_stream(truth, m, Eigen::Isometry3d::Identity(), 1);
      CHECK(r.error() == errc::invalid_argument);
      CHECK(std::strstr(r.error().message(), c.field) != nullptr);
    }
  }

  TEST_CASE("too little truth is empty_input; unordered truth is refused") {
    pose_error_model m;
    trajectory one = synthetic_truth(0.0);
    CHECK(one.size() == 1);
    CHECK(make_pose_stream(one, m, Eigen::Isometry3d::Identity(), 1).error() == errc::empty_input);
    const trajectory shortt = synthetic_truth(0.9);
    CHECK(make_pose_stream(shortt, m, Eigen::Isometry3d::Identity(), 1).error() ==
          errc::empty_input);
    const trajectory ten = synthetic_truth(10.0);
    m.start = 9.2;
    CHECK(make_pose_stream(ten, m, Eigen::Isometry3d::Identity(), 1).error() == errc::empty_input);
    m.start = 8.9;
    CHECK(make_pose_stream(ten, m, Eigen::Isometry3d::Identity(), 1).has_value());
    m.start = 0.0;
    m.duration = 0.5;
    CHECK(make_pose_stream(ten, m, Eigen::Isometry3d::Identity(), 1).error() == errc::empty_input);
    trajectory swapped = ten;
    std::swap(swapped.poses[10], swapped.poses[11]);
    m.duration = 0.0;
    CHECK(make_pose_stream(swapped, m, Eigen::Isometry3d::Identity(), 1).error() ==
          errc::out_of_order);
  }

  TEST_CASE("poses across a truth gap are omitted and counted") {
    trajectory truth = synthetic_truth(20.0);
    // Remove 0.5 s of truth at 10 s.
    truth.poses.erase(truth.poses.begin() + 2000, truth.poses.begin() + 2100);
    auto s = make_pose_stream(truth, perfect_model(), Eigen::Isometry3d::Identity(), 1);
    REQUIRE(s.has_value());
    CHECK(s->truth_gap_poses >= 9);
    CHECK(s->truth_gap_poses <= 11);
    CHECK(s->poses.size() + s->truth_gap_poses == s->grid_poses);
  }

  TEST_CASE("family draws lie in their ranges, differ across seeds, and give valid models") {
    const pose_error_family fam;
    CHECK(fam.validate().ok());
    int dropout_counts[4] = {0, 0, 0, 0};
    int cameras = 0;
    std::vector<double> whites;
    for (std::uint64_t seed = 0; seed < 400; ++seed) {
      CAPTURE(seed);
      const pose_error_model m = fam.draw(seed);
      CHECK(m.validate().ok());
      CHECK(fam.white_position.contains(m.white_position));
      CHECK(fam.white_rotation.contains(m.white_rotation));
      CHECK(fam.vibration_hz.contains(m.vibration_hz));
      CHECK(fam.vibration_position.contains(m.vibration_position));
      CHECK(fam.vibration_rotation.contains(m.vibration_rotation));
      CHECK(fam.drift_density.contains(m.drift_density));
      CHECK(fam.outlier_share.contains(m.outlier_share));
      CHECK(fam.latency.contains(m.latency));
      CHECK(m.outlier_min == fam.outlier_size.lo);
      CHECK(m.outlier_max == fam.outlier_size.hi);
      CHECK(m.dropout_min == fam.dropout_length.lo);
      CHECK(m.dropout_max == fam.dropout_length.hi);
      REQUIRE(m.dropouts >= 0);
      REQUIRE(m.dropouts <= fam.max_dropouts);
      ++dropout_counts[m.dropouts];
      cameras += m.camera_frame ? 1 : 0;
      CHECK(m.start == 0.0);
      CHECK(m.duration == 0.0);
      CHECK(m.rate == 20.0);
      whites.push_back(m.white_position);
    }
    for (int c : dropout_counts) CHECK(c > 60);  // each of 0..3 about 100 times
    CHECK(cameras > 150);
    CHECK(cameras < 250);
    std::sort(whites.begin(), whites.end());
    CHECK(std::adjacent_find(whites.begin(), whites.end()) == whites.end());  // all differ
    CHECK(whites.front() < 0.0025);  // spread over the range
    CHECK(whites.back() > 0.0095);
    // Deterministic per seed; one range changes only its field.
    const pose_error_model a = fam.draw(5), b = fam.draw(5);
    CHECK(a.white_rotation == b.white_rotation);
    CHECK(a.latency == b.latency);
    pose_error_family f2 = fam;
    f2.latency = range{0.2, 0.3};
    const pose_error_model c = f2.draw(5);
    CHECK(c.latency >= 0.2);
    CHECK(c.white_rotation == a.white_rotation);
    CHECK(c.vibration_hz == a.vibration_hz);
    CHECK(c.camera_frame == a.camera_frame);
    // A bad family is refused by name.
    pose_error_family bad = fam;
    bad.outlier_share = range{0.0, 0.3};
    CHECK(bad.validate() == errc::invalid_argument);
    CHECK(std::strstr(bad.validate().message(), "outlier_share") != nullptr);
    bad = fam;
    bad.vibration_hz = range{3.0, 2.0};
    CHECK(std::strstr(bad.validate().message(), "vibration_hz") != nullptr);
    bad = fam;
    bad.camera_frame_share = 1.5;
    CHECK(std::strstr(bad.validate().message(), "camera_frame_share") != nullptr);
  }

  TEST_CASE("scored on real ground truth, white and vibration give their known rmse and jitter") {
    const std::string path = quadnav_test::shared_data(k_mh01);
    QUADNAV_REQUIRE_DATA(path);
    auto truth = metrics::read_tum(path);
    REQUIRE(truth.has_value());
    SUBCASE("white noise: rmse sqrt(3) sigma, jitter sqrt(18) sigma") {
      pose_error_model m = perfect_model();
      m.white_position = 0.005;
      m.dropouts = 2;
      auto s = make_pose_stream(*truth, m, Eigen::Isometry3d::Identity(), 31);
      REQUIRE(s.has_value());
      std::vector<double> t;
      std::vector<Eigen::Vector3d> est, gt;
      for (const stream_pose& p : s->poses) {
        auto g = metrics::interpolate(*truth, p.t_meas);
        REQUIRE(g.has_value());
        t.push_back(p.t_meas);
        est.push_back(p.p);  // map frame: the alignment finds world_T_map
        gt.push_back(g->p);
      }
      auto f = metrics::aligned_error(t, est, gt);
      REQUIRE(f.has_value());
      CHECK(f->rmse == rel(std::sqrt(3.0) * 0.005, 0.05));
      CHECK(f->jitter == rel(std::sqrt(18.0) * 0.005, 0.05));
      CHECK(f->jitter_terms == s->poses.size() - 2 - 2 * s->dropouts.size());
    }
    SUBCASE("vibration: jitter sqrt(3/2) A 2 (1 - cos(2 pi f / rate))") {
      pose_error_model m = perfect_model();
      m.vibration_hz = 5.0;
      m.vibration_position = 0.004;
      m.camera_frame = true;
      auto s = make_pose_stream(*truth, m, euroc_imu_T_cam0(), 31);
      REQUIRE(s.has_value());
      std::vector<double> t;
      std::vector<Eigen::Vector3d> est, gt;
      for (const stream_pose& p : s->poses) {
        const Eigen::Isometry3d T =
            s->map_T_world.inverse() *
            true_map_T_frame(*s, *truth, p.t_meas, true, euroc_imu_T_cam0());
        t.push_back(p.t_meas);
        est.push_back(p.p);
        gt.push_back(T.translation());
      }
      auto f = metrics::aligned_error(t, est, gt);
      REQUIRE(f.has_value());
      const double want = std::sqrt(1.5) * 0.004 * 2.0 * (1.0 - std::cos(2.0 * k_pi * 5.0 / 20.0));
      CHECK(f->jitter == rel(want, 0.02));
      CHECK(f->rmse == rel(std::sqrt(1.5) * 0.004, 0.02));
    }
  }
}
