// Stream scoring: pose interpolation on a trajectory (exact where it must be, refused outside
// the span and across gaps) and the aligned RMSE / jitter of a position stream with known
// answers. Real EuRoC ground truth checks the interpolation where present.
#include <doctest/doctest.h>

#include <cmath>
#include <cstring>
#include <limits>
#include <string>
#include <vector>

#include "quadnav/metrics/stream_error.hpp"
#include "test_support.hpp"

using namespace quadnav;
using namespace quadnav::metrics;

namespace {

/// A relative tolerance (doctest's Approx adds an absolute scale of 1 by default, which would
/// make every check on millimetre-sized values pass).
doctest::Approx rel(double value, double epsilon) {
  return doctest::Approx(value).epsilon(epsilon).scale(0.0);
}

const Eigen::Vector3d k_p0(0.5, -1.0, 2.0);
const Eigen::Vector3d k_v(0.3, -0.2, 0.1);
const Eigen::Vector3d k_axis = Eigen::Vector3d(1.0, 2.0, -0.5).normalized();
constexpr double k_rate = 0.4;  // rad/s about k_axis
const Eigen::Quaterniond k_q0(Eigen::AngleAxisd(0.7, Eigen::Vector3d(0.2, -1.0, 0.3).normalized()));

/// Constant velocity and constant angular rate about a fixed axis: linear interpolation and
/// slerp are exact on it.
stamped_pose linear_motion(double t) {
  stamped_pose s;
  s.t = t;
  s.p = k_p0 + k_v * (t - 50.0);
  s.q = k_q0 * Eigen::Quaterniond(Eigen::AngleAxisd(k_rate * (t - 50.0), k_axis));
  return s;
}

trajectory sampled(double t0, double t1, double dt) {
  trajectory tr;
  for (int i = 0;; ++i) {
    const double t = t0 + dt * i;
    if (t > t1 + 1e-12) break;
    tr.poses.push_back(linear_motion(t));
  }
  return tr;
}

/// A 3-D curve (positions only) at `hz` for `seconds`.
void curve(std::size_t n, double hz, std::vector<double>& t, std::vector<Eigen::Vector3d>& p) {
  t.clear();
  p.clear();
  for (std::size_t i = 0; i < n; ++i) {
    const double s = static_cast<double>(i) / hz;
    t.push_back(200.0 + s);
    p.emplace_back(2.0 * std::cos(0.3 * s), 1.5 * std::sin(0.2 * s), 0.5 * std::sin(0.7 * s));
  }
}

}  // namespace

TEST_SUITE("metrics/stream_error") {
  TEST_CASE("interpolation is exact on linear motion and at the sample times") {
    const trajectory tr = sampled(50.0, 60.0, 0.05);
    double worst_p = 0, worst_q = 0;
    for (int k = 0; k <= 1000; ++k) {
      const double t = 50.0 + 0.01 * k + 0.0031 * std::sin(k);  // between samples
      if (t < 50.0 || t > 60.0) continue;
      auto got = interpolate(tr, t);
      REQUIRE(got.has_value());
      const stamped_pose want = linear_motion(t);
      CHECK(got->t == t);
      worst_p = std::max(worst_p, (got->p - want.p).norm());
      worst_q = std::max(worst_q, got->q.angularDistance(want.q));
    }
    CHECK(worst_p < 1e-12);
    CHECK(worst_q < 1e-9);
    for (const stamped_pose& s : tr.poses) {
      auto got = interpolate(tr, s.t);
      REQUIRE(got.has_value());
      CHECK((got->p == s.p));
      CHECK(got->q.angularDistance(s.q) < 1e-15);
    }
    // Midway between two samples of a rotation about a fixed axis: half the angle.
    trajectory two;
    two.poses.push_back(stamped_pose{0.0, Eigen::Vector3d::Zero(), Eigen::Quaterniond::Identity()});
    two.poses.push_back(
        stamped_pose{0.1, Eigen::Vector3d(1, 2, 3),
                     Eigen::Quaterniond(Eigen::AngleAxisd(0.8, Eigen::Vector3d::UnitZ()))});
    auto mid = interpolate(two, 0.025);
    REQUIRE(mid.has_value());
    CHECK((mid->p - Eigen::Vector3d(0.25, 0.5, 0.75)).norm() < 1e-15);
    CHECK(mid->q.angularDistance(
              Eigen::Quaterniond(Eigen::AngleAxisd(0.2, Eigen::Vector3d::UnitZ()))) < 1e-12);
  }

  TEST_CASE("interpolation takes the shorter arc for sign-flipped quaternions") {
    trajectory tr;
    const Eigen::Quaterniond a(Eigen::AngleAxisd(0.2, Eigen::Vector3d::UnitX()));
    const Eigen::Quaterniond b(Eigen::AngleAxisd(0.4, Eigen::Vector3d::UnitX()));
    tr.poses.push_back(stamped_pose{0.0, Eigen::Vector3d::Zero(), a});
    tr.poses.push_back(stamped_pose{0.1, Eigen::Vector3d::Zero(), Eigen::Quaterniond(-b.coeffs())});
    auto mid = interpolate(tr, 0.05);
    REQUIRE(mid.has_value());
    CHECK(mid->q.angularDistance(
              Eigen::Quaterniond(Eigen::AngleAxisd(0.3, Eigen::Vector3d::UnitX()))) < 1e-12);
  }

  TEST_CASE("interpolation fails outside the span, across gaps and on bad input") {
    trajectory tr = sampled(50.0, 60.0, 0.05);
    CHECK(interpolate(tr, 49.999).error() == errc::invalid_argument);
    CHECK(std::strstr(interpolate(tr, 60.001).error().message(), "outside") != nullptr);
    CHECK(interpolate(tr, 50.0).has_value());
    CHECK(interpolate(tr, 60.0).has_value());
    CHECK(interpolate(tr, std::nan("")).error() == errc::not_finite);
    CHECK(interpolate(trajectory{}, 1.0).error() == errc::empty_input);
    CHECK(interpolate(tr, 55.0, 0.0).error() == errc::invalid_argument);
    // A 0.3 s gap between 55.0 and 55.3.
    trajectory gap;
    for (const stamped_pose& s : tr.poses)
      if (s.t < 55.0 - 1e-9 || s.t > 55.3 - 1e-9) gap.poses.push_back(s);
    CHECK(interpolate(gap, 55.1).error() == errc::time_gap);
    CHECK(interpolate(gap, 55.1, 0.5).has_value());                // a larger max_gap bridges it
    CHECK(interpolate(gap, 54.94).has_value());                    // before the gap, still fine
    CHECK(interpolate(gap, 54.96).error() == errc::time_gap);      // 54.95 .. 55.3 is the gap
    CHECK(interpolate(tr, 55.1, 0.04).error() == errc::time_gap);  // 0.05 s spacing > 0.04
  }

  TEST_CASE("interpolation on real EuRoC ground truth reproduces the 20-Hz cut") {
    const std::string full = quadnav_test::shared_data("euroc/MH_01_easy/groundtruth_tum.txt");
    QUADNAV_REQUIRE_DATA(full);
    auto gt = read_tum(full);
    auto cut = read_tum(quadnav_test::test_data("fusion/mh01_groundtruth_41s_71s_20hz.txt"));
    REQUIRE(gt.has_value());
    REQUIRE(cut.has_value());
    // The cut is every 10th row of the full file: at its times the interpolation is the row.
    for (const stamped_pose& s : cut->poses) {
      auto got = interpolate(*gt, s.t);
      REQUIRE(got.has_value());
      CHECK((got->p - s.p).norm() < 1e-12);
      CHECK(got->q.angularDistance(s.q) < 1e-12);
    }
    // Between the cut's rows, interpolating the 20-Hz cut stays close to the 200-Hz truth.
    double worst = 0;
    for (std::size_t i = 0; i + 1 < cut->poses.size(); ++i) {
      const double t = 0.5 * (cut->poses[i].t + cut->poses[i + 1].t);
      auto coarse = interpolate(*cut, t);
      auto fine = interpolate(*gt, t);
      REQUIRE(coarse.has_value());
      REQUIRE(fine.has_value());
      worst = std::max(worst, (coarse->p - fine->p).norm());
    }
    CHECK(worst > 0.0);
    CHECK(worst < 0.005);
  }

  TEST_CASE("aligned_error is zero for the truth under any rigid transform") {
    std::vector<double> t;
    std::vector<Eigen::Vector3d> truth;
    curve(600, 20.0, t, truth);
    for (int k = 0; k < 5; ++k) {
      const Eigen::Matrix3d r =
          Eigen::AngleAxisd(0.9 * k - 1.7, Eigen::Vector3d(1.0, -0.5 * k, 2.0).normalized())
              .toRotationMatrix();
      const Eigen::Vector3d d(3.0 * k, -20.0, 0.5);
      std::vector<Eigen::Vector3d> est;
      for (const auto& p : truth) est.push_back(r * p + d);
      auto f = aligned_error(t, est, truth);
      REQUIRE(f.has_value());
      CHECK(f->samples == 600);
      CHECK(f->rmse < 1e-9);
      CHECK(f->jitter < 1e-9);
      CHECK(f->jitter_terms == 598);
      CHECK(f->max_error < 1e-9);
      CHECK((f->alignment.R * r - Eigen::Matrix3d::Identity()).norm() < 1e-9);
    }
  }

  TEST_CASE("known jitter: alternating +-d on one axis gives 4 d; a ramp gives none") {
    std::vector<double> t;
    std::vector<Eigen::Vector3d> truth;
    curve(1000, 20.0, t, truth);
    const double d = 0.004;
    std::vector<Eigen::Vector3d> est = truth;
    for (std::size_t i = 0; i < est.size(); ++i) est[i].y() += (i % 2 == 0 ? d : -d);
    auto f = aligned_error(t, est, truth);
    REQUIRE(f.has_value());
    CHECK(f->jitter == rel(4.0 * d, 1e-5));
    CHECK(f->rmse == rel(d, 1e-5));
    CHECK(f->jitter_terms == 998);
    // An error linear in time has zero second difference (it is not jitter) but an rmse.
    std::vector<Eigen::Vector3d> ramp = truth;
    for (std::size_t i = 0; i < ramp.size(); ++i) ramp[i].z() += 0.0001 * static_cast<double>(i);
    auto g = aligned_error(t, ramp, truth);
    REQUIRE(g.has_value());
    CHECK(g->jitter < 1e-4 * g->rmse);
    CHECK(g->rmse > 0.001);
  }

  TEST_CASE("the spacing rule: triples across a longer gap are left out") {
    std::vector<double> t;
    std::vector<Eigen::Vector3d> truth;
    curve(200, 20.0, t, truth);
    // A 1-s dark stretch before sample 100, and the error steps by 5 cm across it.
    for (std::size_t i = 100; i < t.size(); ++i) t[i] += 1.0;
    std::vector<Eigen::Vector3d> est = truth;
    for (std::size_t i = 100; i < est.size(); ++i) est[i].x() += 0.05;
    auto f = aligned_error(t, est, truth);
    REQUIRE(f.has_value());
    CHECK(f->jitter_terms == 196);  // 198 triples, 2 span the gap
    CHECK(f->jitter < 1e-4);        // within each lit stretch the step is constant
    // With a max_step that bridges the gap the step counts as jitter.
    auto g = aligned_error(t, est, truth, 1.1);
    REQUIRE(g.has_value());
    CHECK(g->jitter_terms == 198);
    CHECK(g->jitter > 10.0 * f->jitter);
    CHECK(g->jitter > 0.003);
    // A spacing exactly max_step counts; just above does not.
    std::vector<double> t3 = {0.0, 0.075, 0.15, 0.2251};
    std::vector<Eigen::Vector3d> p3 = {Eigen::Vector3d(0, 0, 0), Eigen::Vector3d(1, 0, 0),
                                       Eigen::Vector3d(1, 1, 0), Eigen::Vector3d(0, 1, 1)};
    auto h = aligned_error(t3, p3, p3, 0.075);
    REQUIRE(h.has_value());
    CHECK(h->jitter_terms == 1);
    // No qualifying triple: jitter 0 with 0 terms.
    auto z = aligned_error(t3, p3, p3, 0.01);
    REQUIRE(z.has_value());
    CHECK(z->jitter_terms == 0);
    CHECK(z->jitter == 0.0);
  }

  TEST_CASE("bad input is refused") {
    std::vector<double> t;
    std::vector<Eigen::Vector3d> truth;
    curve(50, 20.0, t, truth);
    std::vector<Eigen::Vector3d> est = truth;
    std::vector<Eigen::Vector3d> shorter(truth.begin(), truth.end() - 1);
    CHECK(aligned_error(t, shorter, truth).error() == errc::bad_size);
    CHECK(aligned_error(t, est, shorter).error() == errc::bad_size);
    std::vector<double> t2(t.begin(), t.begin() + 2);
    std::vector<Eigen::Vector3d> e2(est.begin(), est.begin() + 2);
    CHECK(aligned_error(t2, e2, e2).error() == errc::bad_size);
    std::vector<Eigen::Vector3d> nan_est = est;
    nan_est[7].y() = std::numeric_limits<double>::quiet_NaN();
    CHECK(aligned_error(t, nan_est, truth).error() == errc::not_finite);
    std::vector<Eigen::Vector3d> inf_truth = truth;
    inf_truth[3].x() = std::numeric_limits<double>::infinity();
    CHECK(aligned_error(t, est, inf_truth).error() == errc::not_finite);
    std::vector<double> tn = t;
    tn[9] = std::nan("");
    CHECK(aligned_error(tn, est, truth).error() == errc::not_finite);
    std::vector<double> back = t;
    std::swap(back[10], back[11]);
    CHECK(aligned_error(back, est, truth).error() == errc::out_of_order);
    CHECK(aligned_error(t, est, truth, 0.0).error() == errc::invalid_argument);
    CHECK(aligned_error(t, est, truth, -1.0).error() == errc::invalid_argument);
    CHECK(aligned_error(t, est, truth).has_value());
  }

  TEST_CASE("error_jitter: a stored series, the spacing rule, and aligned_error's own figure") {
    std::vector<double> t;
    std::vector<Eigen::Vector3d> truth;
    curve(300, 20.0, t, truth);
    // Alternating +-d on x: each second difference is 4 d (the double reference below).
    const double d = 0.003;
    std::vector<Eigen::Vector3d> e(t.size(), Eigen::Vector3d::Zero());
    for (std::size_t i = 0; i < e.size(); ++i) e[i].x() = i % 2 == 0 ? d : -d;
    const jitter_figures j = error_jitter(t, e, 0.075);
    CHECK(j.terms == 298);
    CHECK(j.jitter == rel(4.0 * d, 1e-12));
    // A step of the spacing above max_step leaves out the two triples that span it.
    std::vector<double> gap = t;
    for (std::size_t i = 150; i < gap.size(); ++i) gap[i] += 0.5;
    CHECK(error_jitter(gap, e, 0.075).terms == 296);
    // Lengths that differ give no terms; fewer than 3 samples give none either.
    CHECK(error_jitter(t, std::vector<Eigen::Vector3d>(3, Eigen::Vector3d::Ones()), 0.075).terms ==
          0);
    CHECK(error_jitter(std::vector<double>(t.begin(), t.begin() + 2),
                       std::vector<Eigen::Vector3d>(e.begin(), e.begin() + 2), 0.075)
              .terms == 0);
    // aligned_error reports error_jitter of its aligned errors.
    std::vector<Eigen::Vector3d> est = truth;
    for (std::size_t i = 0; i < est.size(); ++i) est[i] += e[i];
    auto f = aligned_error(t, est, truth);
    REQUIRE(f.has_value());
    std::vector<Eigen::Vector3d> aligned(t.size());
    for (std::size_t i = 0; i < t.size(); ++i) aligned[i] = f->alignment.apply(est[i]) - truth[i];
    const jitter_figures k = error_jitter(t, aligned, 0.075);
    CHECK(f->jitter == k.jitter);
    CHECK(f->jitter_terms == k.terms);
  }
}
