// Association, alignment, ATE and RPE on synthetic trajectories with known answers.
#include <doctest/doctest.h>

#include <cmath>
#include <random>
#include <vector>

#include "quadnav/metrics/trajectory_error.hpp"
#include "test_support.hpp"

using namespace quadnav;
using namespace quadnav::metrics;

namespace {

constexpr double k_pi = 3.14159265358979323846;

/// A 3-D wiggly loop with turning orientation, `n` poses at `rate` Hz.
trajectory wiggly(int n, double rate = 20.0, double t0 = 100.0) {
  trajectory t;
  for (int i = 0; i < n; ++i) {
    const double s = static_cast<double>(i) / rate;
    stamped_pose p;
    p.t = t0 + s;
    p.p =
        Eigen::Vector3d(2.0 * std::cos(0.2 * s), 1.5 * std::sin(0.3 * s), 0.4 * std::sin(0.7 * s));
    p.q = Eigen::Quaterniond(Eigen::AngleAxisd(0.2 * s, Eigen::Vector3d::UnitZ()) *
                             Eigen::AngleAxisd(0.1 * std::sin(s), Eigen::Vector3d::UnitX()));
    t.poses.push_back(p);
  }
  return t;
}

/// Applies x -> s R x + t, q -> R q to every pose.
trajectory transformed(const trajectory& in, const Eigen::Matrix3d& r, const Eigen::Vector3d& t,
                       double s = 1.0) {
  trajectory out = in;
  for (auto& p : out.poses) {
    p.p = s * (r * p.p) + t;
    p.q = Eigen::Quaterniond(r * p.q.toRotationMatrix());
  }
  return out;
}

Eigen::Matrix3d some_rotation() {
  return (Eigen::AngleAxisd(0.7, Eigen::Vector3d::UnitZ()) *
          Eigen::AngleAxisd(-0.4, Eigen::Vector3d::UnitY()) *
          Eigen::AngleAxisd(0.25, Eigen::Vector3d::UnitX()))
      .toRotationMatrix();
}

trajectory noisy(const trajectory& in, std::uint32_t seed, double sigma_p, double sigma_r) {
  std::mt19937 rng(seed);
  std::normal_distribution<double> n(0.0, 1.0);
  trajectory out = in;
  for (auto& p : out.poses) {
    p.p += sigma_p * Eigen::Vector3d(n(rng), n(rng), n(rng));
    const Eigen::Vector3d w = sigma_r * Eigen::Vector3d(n(rng), n(rng), n(rng));
    p.q = p.q * Eigen::Quaterniond(Eigen::AngleAxisd(w.norm(), w.normalized()));
  }
  return out;
}

double sse_after(const trajectory& est, const trajectory& gt, const similarity& tf) {
  double sse = 0.0;
  for (std::size_t i = 0; i < est.size(); ++i)
    sse += (gt.poses[i].p - tf.apply(est.poses[i].p)).squaredNorm();
  return sse;
}

}  // namespace

TEST_SUITE("metrics/trajectory_error") {
  TEST_CASE("identical trajectories give zero error for every alignment") {
    const trajectory gt = wiggly(300);
    for (auto m : {alignment_method::se3, alignment_method::sim3, alignment_method::posyaw,
                   alignment_method::origin, alignment_method::none}) {
      ate_options o;
      o.alignment = m;
      auto r = compute_ate(gt, gt, o);
      REQUIRE(r.has_value());
      CHECK(r->translation.n == 300);
      CHECK(r->translation.max < 1e-12);
      CHECK(r->rotation_deg.max < 1e-6);
      CHECK(r->transform.s == doctest::Approx(1.0).epsilon(1e-12));
    }
    rpe_options ro;
    auto rpe = compute_rpe(gt, gt, ro);
    REQUIRE(rpe.has_value());
    CHECK(rpe->translation.max < 1e-12);
  }

  TEST_CASE("errors are invariant under a rigid transform of the estimate after SE(3)/Sim(3)") {
    const trajectory gt = wiggly(400);
    const trajectory est = noisy(gt, 5, 0.03, 0.01);
    auto base = compute_ate(est, gt, ate_options{});
    REQUIRE(base.has_value());
    const trajectory moved = transformed(est, some_rotation(), Eigen::Vector3d(10.0, -3.0, 2.0));
    auto r = compute_ate(moved, gt, ate_options{});
    REQUIRE(r.has_value());
    CHECK(r->translation.rmse == doctest::Approx(base->translation.rmse).epsilon(1e-10));
    CHECK(r->translation.max == doctest::Approx(base->translation.max).epsilon(1e-9));
    CHECK(r->rotation_deg.rmse == doctest::Approx(base->rotation_deg.rmse).epsilon(1e-8));
    // Sim(3): also invariant to a scale of the estimate
    ate_options s;
    s.alignment = alignment_method::sim3;
    auto bs = compute_ate(est, gt, s);
    auto ms = compute_ate(transformed(est, some_rotation(), Eigen::Vector3d(1, 2, 3), 2.5), gt, s);
    REQUIRE(bs.has_value());
    REQUIRE(ms.has_value());
    CHECK(ms->translation.rmse == doctest::Approx(bs->translation.rmse).epsilon(1e-10));
    CHECK(ms->transform.s == doctest::Approx(bs->transform.s / 2.5).epsilon(1e-10));
    // position + yaw: invariant under a yaw rotation and a translation
    ate_options y;
    y.alignment = alignment_method::posyaw;
    auto by = compute_ate(est, gt, y);
    const Eigen::Matrix3d yaw = Eigen::AngleAxisd(2.0, Eigen::Vector3d::UnitZ()).toRotationMatrix();
    auto my = compute_ate(transformed(est, yaw, Eigen::Vector3d(-4, 5, 1)), gt, y);
    REQUIRE(by.has_value());
    REQUIRE(my.has_value());
    CHECK(my->translation.rmse == doctest::Approx(by->translation.rmse).epsilon(1e-10));
    // RPE needs no alignment: invariant under any rigid transform
    auto rb = compute_rpe(est, gt, rpe_options{});
    auto rm = compute_rpe(moved, gt, rpe_options{});
    REQUIRE(rb.has_value());
    REQUIRE(rm.has_value());
    CHECK(rm->translation.rmse == doctest::Approx(rb->translation.rmse).epsilon(1e-9));
  }

  TEST_CASE("known answers per alignment") {
    const trajectory gt = wiggly(200);
    const Eigen::Matrix3d r = some_rotation();
    const Eigen::Vector3d t(0.5, -1.0, 2.0);

    SUBCASE("se3 recovers the inverse transform exactly") {
      auto a = compute_ate(transformed(gt, r, t), gt, ate_options{});
      REQUIRE(a.has_value());
      CHECK(a->translation.max < 1e-12);
      CHECK((a->transform.R - r.transpose()).norm() < 1e-12);
      CHECK((a->transform.t + r.transpose() * t).norm() < 1e-12);
      CHECK(a->transform.s == 1.0);
    }
    SUBCASE("sim3 recovers the scale; se3 cannot") {
      const trajectory est = transformed(gt, r, t, 0.8);
      ate_options o;
      o.alignment = alignment_method::sim3;
      auto a = compute_ate(est, gt, o);
      REQUIRE(a.has_value());
      CHECK(a->translation.max < 1e-12);
      CHECK(a->transform.s == doctest::Approx(1.25).epsilon(1e-12));
      auto b = compute_ate(est, gt, ate_options{});
      REQUIRE(b.has_value());
      CHECK(b->translation.rmse > 0.05);
    }
    SUBCASE("posyaw removes yaw and translation, not roll") {
      const Eigen::Matrix3d yaw =
          Eigen::AngleAxisd(-1.1, Eigen::Vector3d::UnitZ()).toRotationMatrix();
      ate_options o;
      o.alignment = alignment_method::posyaw;
      auto a = compute_ate(transformed(gt, yaw, t), gt, o);
      REQUIRE(a.has_value());
      CHECK(a->translation.max < 1e-12);
      CHECK((a->transform.R - yaw.transpose()).norm() < 1e-12);
      auto b = compute_ate(transformed(gt, r, t), gt, o);  // has roll and pitch too
      REQUIRE(b.has_value());
      CHECK(b->translation.rmse > 0.05);
    }
    SUBCASE("origin: a constant offset after the first pose gives |d| on n-1 poses") {
      trajectory est = gt;
      const Eigen::Vector3d d(0.03, -0.04, 0.0);  // |d| = 0.05
      for (std::size_t i = 1; i < est.size(); ++i) est.poses[i].p += d;
      ate_options o;
      o.alignment = alignment_method::origin;
      auto a = compute_ate(transformed(est, r, t), gt, o);
      REQUIRE(a.has_value());
      const double n = static_cast<double>(gt.size());
      CHECK(a->translation.rmse == doctest::Approx(0.05 * std::sqrt((n - 1) / n)).epsilon(1e-10));
      CHECK(a->translation.min < 1e-12);
      CHECK(a->translation.max == doctest::Approx(0.05).epsilon(1e-10));
      CHECK(a->translation.median == doctest::Approx(0.05).epsilon(1e-10));
      CHECK(a->translation.sse == doctest::Approx(0.0025 * (n - 1)).epsilon(1e-10));
    }
    SUBCASE("none: a constant offset is the error; std 0") {
      trajectory est = gt;
      for (auto& p : est.poses) p.p += Eigen::Vector3d(0.0, 0.0, 0.1);
      ate_options o;
      o.alignment = alignment_method::none;
      auto a = compute_ate(est, gt, o);
      REQUIRE(a.has_value());
      CHECK(a->translation.rmse == doctest::Approx(0.1).epsilon(1e-12));
      CHECK(a->translation.std < 1e-12);
      auto b = compute_ate(est, gt, ate_options{});  // se3 removes it
      REQUIRE(b.has_value());
      CHECK(b->translation.max < 1e-12);
    }
    SUBCASE("a known rotation error: every pose turned by 2 degrees about its own x") {
      trajectory est = gt;
      for (auto& p : est.poses)
        p.q = p.q *
              Eigen::Quaterniond(Eigen::AngleAxisd(2.0 * k_pi / 180.0, Eigen::Vector3d::UnitX()));
      ate_options o;
      o.alignment = alignment_method::none;
      auto a = compute_ate(est, gt, o);
      REQUIRE(a.has_value());
      CHECK(a->rotation_deg.min == doctest::Approx(2.0).epsilon(1e-10));
      CHECK(a->rotation_deg.max == doctest::Approx(2.0).epsilon(1e-10));
    }
  }

  TEST_CASE("the Umeyama solution is optimal: perturbing it only raises the squared error") {
    const trajectory gt = wiggly(250);
    const trajectory est =
        transformed(noisy(gt, 17, 0.05, 0.0), some_rotation(), Eigen::Vector3d(1, 1, 1), 1.3);
    for (auto m : {alignment_method::se3, alignment_method::sim3, alignment_method::posyaw}) {
      ate_options o;
      o.alignment = m;
      auto a = compute_ate(est, gt, o);
      REQUIRE(a.has_value());
      const double best = sse_after(est, gt, a->transform);
      CHECK(best == doctest::Approx(a->translation.sse).epsilon(1e-12));
      const double h = 1e-4;
      for (int k = 0; k < 3; ++k) {
        for (double sign : {-1.0, 1.0}) {
          similarity p = a->transform;
          p.t[k] += sign * h;
          CHECK(sse_after(est, gt, p) > best);
          if (m == alignment_method::posyaw && k != 2) continue;  // only yaw is free
          p = a->transform;
          p.R = Eigen::AngleAxisd(sign * h, Eigen::Vector3d::Unit(k)).toRotationMatrix() * p.R;
          CHECK(sse_after(est, gt, p) > best);
        }
      }
      if (m == alignment_method::sim3) {
        similarity p = a->transform;
        p.s *= 1.0 + h;
        CHECK(sse_after(est, gt, p) > best);
        p.s = a->transform.s * (1.0 - h);
        CHECK(sse_after(est, gt, p) > best);
      }
    }
  }

  TEST_CASE("statistics: median of even counts, population std") {
    const error_statistics s = compute_statistics({4.0, 1.0, 3.0, 2.0});
    CHECK(s.n == 4);
    CHECK(s.median == 2.5);
    CHECK(s.mean == 2.5);
    CHECK(s.std == doctest::Approx(std::sqrt(1.25)));
    CHECK(s.min == 1.0);
    CHECK(s.max == 4.0);
    CHECK(s.sse == 30.0);
    CHECK(s.rmse == doctest::Approx(std::sqrt(7.5)));
    CHECK(compute_statistics({}).n == 0);
  }

  TEST_CASE("association: greedy unique (TUM/rpg) against nearest (evo)") {
    auto make = [](std::vector<double> ts) {
      trajectory t;
      for (double x : ts) {
        stamped_pose p;
        p.t = x;
        t.poses.push_back(p);
      }
      return t;
    };
    // two estimates near one ground-truth pose: greedy gives it to the closer only
    const trajectory est = make({0.0, 0.004, 1.0});
    const trajectory gt = make({0.003, 0.5, 0.6, 0.999, 2.0});
    association_options g;
    g.max_dt = 0.02;
    auto mg = associate(est, gt, g);
    REQUIRE(mg.has_value());
    REQUIRE(mg->size() == 2);
    CHECK(mg->est[0] == 1);  // |0.004 - 0.003| < |0.0 - 0.003|
    CHECK(mg->gt[0] == 0);
    CHECK(mg->est[1] == 2);
    CHECK(mg->gt[1] == 3);
    association_options n = g;
    n.method = association_method::nearest;
    auto mn = associate(est, gt, n);  // the estimate is shorter: every estimate pose finds one
    REQUIRE(mn.has_value());
    REQUIRE(mn->size() == 3);
    CHECK(mn->gt[0] == 0);
    CHECK(mn->gt[1] == 0);
    CHECK(mn->gt[2] == 3);
    // strict < for greedy, <= for nearest, at an exactly representable max_dt
    const trajectory e2 = make({0.0});
    const trajectory g2 = make({0.25});
    association_options edge;
    edge.max_dt = 0.25;
    CHECK(associate(e2, g2, edge).error() == errc::empty_input);
    edge.method = association_method::nearest;
    CHECK(associate(e2, g2, edge).has_value());
    // a time offset shifts the estimate
    association_options off;
    off.max_dt = 0.01;
    off.time_offset = 0.5;
    auto mo = associate(make({0.0, 0.1}), make({0.5, 0.6}), off);
    REQUIRE(mo.has_value());
    CHECK(mo->size() == 2);
    // by index
    auto mi = associate_by_index(make({0, 1, 2}), make({5, 6}));
    REQUIRE(mi.has_value());
    CHECK(mi->size() == 2);
    // errors
    CHECK(associate(trajectory{}, gt, g).error() == errc::empty_input);
    association_options bad;
    bad.max_dt = -1.0;
    CHECK(associate(est, gt, bad).error() == errc::invalid_argument);
  }

  TEST_CASE("RPE: a constant velocity drift gives |v| * delta for seconds, frames and metres") {
    const trajectory gt = wiggly(1000);  // 20 Hz, 50 s
    trajectory est = gt;
    const Eigen::Vector3d v(0.01, 0.0, -0.005);  // m/s world drift, orientation exact
    for (auto& p : est.poses) p.p += v * (p.t - gt.poses.front().t);
    rpe_options o;
    o.unit = delta_unit::seconds;
    o.delta = 2.0;
    auto r = compute_rpe(est, gt, o);
    REQUIRE(r.has_value());
    CHECK(r->translation.n == 24);  // ids at 0, 2, ..., 48 s -> 24 segments
    CHECK(r->translation.min == doctest::Approx(v.norm() * 2.0).epsilon(1e-6));
    CHECK(r->translation.max == doctest::Approx(v.norm() * 2.0).epsilon(1e-6));
    CHECK(r->rotation_deg.max < 1e-6);
    o.unit = delta_unit::frames;
    o.delta = 10;
    r = compute_rpe(est, gt, o);
    REQUIRE(r.has_value());
    CHECK(r->translation.n == 99);
    CHECK(r->translation.rmse == doctest::Approx(v.norm() * 0.5).epsilon(1e-9));
    o.all_pairs = true;
    r = compute_rpe(est, gt, o);
    REQUIRE(r.has_value());
    CHECK(r->translation.n == 990);
    // metres: segments where the estimate (evo's default) or the ground truth (pairs_from
    // reference) travelled >= 1 m; the segment ends at the first pose that reaches it
    o.unit = delta_unit::meters;
    o.delta = 1.0;
    o.all_pairs = false;
    for (const auto source : {rpe_pair_source::estimate, rpe_pair_source::reference}) {
      o.pairs_from = source;
      const trajectory& path = source == rpe_pair_source::estimate ? est : gt;
      r = compute_rpe(est, gt, o);
      REQUIRE(r.has_value());
      for (const auto& [i, j] : r->index_pairs) {
        double len = 0.0;
        for (std::size_t k = i + 1; k <= j; ++k)
          len += (path.poses[k].p - path.poses[k - 1].p).norm();
        const double last = (path.poses[j].p - path.poses[j - 1].p).norm();
        CHECK(len >= 1.0 - 1e-12);
        CHECK(len - last < 1.0);
      }
      CHECK(r->translation.n >= 15);
    }
    // the two sources differ when the estimate's path is longer than the ground truth's
    {
      trajectory fast = gt;
      for (std::size_t k = 0; k < fast.poses.size(); ++k) fast.poses[k].p *= 1.5;
      rpe_options oe = o, og = o;
      oe.pairs_from = rpe_pair_source::estimate;
      og.pairs_from = rpe_pair_source::reference;
      auto re = compute_rpe(fast, gt, oe);
      auto rg = compute_rpe(fast, gt, og);
      REQUIRE(re.has_value());
      REQUIRE(rg.has_value());
      CHECK(re->translation.n > rg->translation.n);
    }
    // all pairs in metres: every kept pair is within rel_delta_tol * delta of the delta
    o.pairs_from = rpe_pair_source::estimate;
    o.all_pairs = true;
    o.rel_delta_tol = 0.05;
    r = compute_rpe(est, gt, o);
    REQUIRE(r.has_value());
    CHECK(r->translation.n > 100);
    for (const auto& [i, j] : r->index_pairs) {
      double len = 0.0;
      for (std::size_t k = i + 1; k <= j; ++k) len += (est.poses[k].p - est.poses[k - 1].p).norm();
      CHECK(std::abs(len - 1.0) <= 0.05 + 1e-12);
    }
    o.rel_delta_tol = -1.0;
    CHECK(compute_rpe(est, gt, o).error() == errc::invalid_argument);
    o.rel_delta_tol = 0.1;
    o.all_pairs = false;
    CHECK(compute_rpe(est, gt, rpe_options{{}, alignment_method::none, 0.0}).error() ==
          errc::invalid_argument);
  }
}
