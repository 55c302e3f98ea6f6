// Tests of two parts of fusion::eskf: a pose delivered with its own 6x6
// covariance (used as R and in the gate), and the read-only equal-latency query
// state_at / pose_at on the filter's history.
#if defined(__GNUC__) && !defined(__clang__)
#pragma GCC diagnostic ignored \
    "-Wmaybe-uninitialized"  // GCC 12 false positive in AVX-512 intrinsics
#endif
#include <doctest/doctest.h>

#include <cmath>
#include <limits>
#include <memory>
#include <vector>

#include "quadnav/fusion/eskf.hpp"
#include "synthetic.hpp"
#include "test_support.hpp"

using namespace quadnav;
using namespace quadnav::fusion;

namespace {

using filter_t = eskf<double, 256>;
using mat6 = Eigen::Matrix<double, 6, 6>;

std::unique_ptr<filter_t> start(const qn_synth::dataset& d, const qn_synth::options& o,
                                std::uint64_t seed, const rigid<double>& anchor = rigid<double>{}) {
  auto f = std::make_unique<filter_t>(qn_synth::params_for<double>(o, d.imu_T_cam));
  const nominal_state<double> x0 = qn_synth::perturbed_start<double>(d.truth[0], seed);
  REQUIRE(f->initialize(d.imu[0], x0, qn_synth::initial_cov()).ok());
  REQUIRE(f->set_anchor(anchor).ok());
  return f;
}

bool same(const filter_t::filter_state& a, const filter_t::filter_state& b) {
  return a.t_ns == b.t_ns && a.x.p == b.x.p && a.x.v == b.x.v && a.x.q.coeffs() == b.x.q.coeffs() &&
         a.x.ba == b.x.ba && a.x.bg == b.x.bg && a.P == b.P &&
         a.stats.poses_accepted == b.stats.poses_accepted &&
         a.stats.poses_rejected == b.stats.poses_rejected;
}

/// The dataset's camera pose (in the world = synthetic map frame) expressed in a map frame
/// whose anchor is world_T_map.
rigid<double> in_map(const qn_synth::pose_meas& m, const rigid<double>& world_T_map) {
  rigid<double> w;
  w.q = m.q;
  w.p = m.p;
  return world_T_map.inverse() * w;
}

mat6 default_cov(const qn_synth::options& o) {
  mat6 C = mat6::Zero();
  const double vp = o.sigma_p * o.sigma_p, vr = o.sigma_r * o.sigma_r;
  C.diagonal() << vp, vp, vp, vr, vr, vr;
  return C;
}

/// Runs `f` over the first `n_imu` samples with each pose pushed right after its IMU sample.
void run_in_order(filter_t& f, const qn_synth::dataset& d, std::size_t n_imu,
                  const rigid<double>& anchor, const mat6* cov) {
  std::size_t next = 0;
  for (std::size_t k = 1; k < n_imu; ++k) {
    REQUIRE(f.push_imu(d.imu[k]).ok());
    while (next < d.poses.size() && d.poses[next].imu_index == k) {
      const rigid<double> z = in_map(d.poses[next], anchor);
      const status st = cov != nullptr ? f.push_pose(d.poses[next].t_ns, z, *cov)
                                       : f.push_pose(d.poses[next].t_ns, z);
      REQUIRE((st.ok() || st == errc::rejected_by_gate));
      ++next;
    }
  }
}

/// The first pose whose IMU sample is at or after index k.
const qn_synth::pose_meas& next_pose(const qn_synth::dataset& d, std::size_t k) {
  std::size_t i = 0;
  while (i + 1 < d.poses.size() && d.poses[i].imu_index < k) ++i;
  return d.poses[i];
}

}  // namespace

TEST_SUITE("fusion/eskf") {
  TEST_CASE("pose covariance: equal to the default overload when it equals the default R") {
    qn_synth::options o;
    o.duration = 15;
    const auto d = qn_synth::make(o, 77);
    // A map frame rotated and shifted against the world: the position block is rotated by it.
    rigid<double> anchor;
    anchor.q =
        Eigen::Quaterniond(Eigen::AngleAxisd(0.7, Eigen::Vector3d(0.2, -0.3, 1.0).normalized()));
    anchor.p = Eigen::Vector3d(1.5, -2.0, 0.3);
    auto a = start(d, o, 77, anchor);
    auto b = start(d, o, 77, anchor);
    const mat6 C = default_cov(o);
    run_in_order(*a, d, d.imu.size(), anchor, nullptr);
    {
      const quadnav_test::alloc_counter allocs;
      run_in_order(*b, d, d.imu.size(), anchor, &C);
      CHECK(allocs.count() == 0);  // the covariance overload allocates nothing either
    }
    CHECK(a->stats().poses_accepted == b->stats().poses_accepted);
    CHECK(a->stats().poses_accepted > 250);
    CHECK((a->state().p - b->state().p).norm() < 1e-9);
    CHECK((a->state().v - b->state().v).norm() < 1e-9);
    CHECK(a->state().q.angularDistance(b->state().q) < 1e-9);
    CHECK((a->covariance() - b->covariance()).cwiseAbs().maxCoeff() <
          1e-9 * a->covariance().cwiseAbs().maxCoeff());

    // An anisotropic covariance in the map frame means a different R in the world frame: a
    // large variance along the map's x axis lets the filter move less along world_R_map x.
    auto c = start(d, o, 77, anchor);
    run_in_order(*c, d, d.imu.size() / 2, anchor, nullptr);
    const std::size_t n2 = d.imu.size() / 2;
    const auto& m = next_pose(d, n2);
    for (std::size_t k = n2; k <= m.imu_index; ++k) REQUIRE(c->push_imu(d.imu[k]).ok());
    auto no_gate = c->params();
    no_gate.gate_probability = 1.0;  // this part is about the gain, not the gate
    REQUIRE(c->set_params(no_gate).ok());
    auto e = std::make_unique<filter_t>(*c);
    rigid<double> z = in_map(m, anchor);
    z.p += Eigen::Vector3d(0.01, 0.01, 0.0);  // 1 cm off along map x and map y
    mat6 Cx = C;
    Cx(0, 0) = 1.0;  // 1 m sigma along map x: that axis is not measured
    const auto p0 = c->state().p;
    REQUIRE(c->push_pose(m.t_ns, z, Cx).ok());
    REQUIRE(e->push_pose(m.t_ns, z).ok());
    const Eigen::Matrix3d wRm = anchor.q.toRotationMatrix();
    const Eigen::Vector3d dc = wRm.transpose() * (c->state().p - p0);  // move in map axes
    const Eigen::Vector3d de = wRm.transpose() * (e->state().p - p0);
    CHECK(std::abs(de.x()) > 1e-4);
    CHECK(std::abs(dc.x()) < 0.1 * std::abs(de.x()));
    CHECK(std::abs(dc.y() - de.y()) < 0.2 * std::abs(de.y()));
  }

  TEST_CASE(
      "pose covariance: a huge R barely moves the state; a wide R passes a pose the default gates "
      "out") {
    qn_synth::options o;
    o.duration = 12;
    const auto d = qn_synth::make(o, 78);
    auto f = start(d, o, 78);
    const std::size_t half = d.imu.size() / 2;
    run_in_order(*f, d, half, rigid<double>{}, nullptr);
    const auto& m = next_pose(d, half);
    for (std::size_t k = half; k <= m.imu_index; ++k) REQUIRE(f->push_imu(d.imu[k]).ok());
    rigid<double> z = in_map(m, rigid<double>{});
    z.p += Eigen::Vector3d(0.012, 0.0, 0.0);
    auto h = std::make_unique<filter_t>(*f);  // with the gate, for the gate part below
    auto no_gate = f->params();
    no_gate.gate_probability = 1.0;  // the first part is about the gain, not the gate
    REQUIRE(f->set_params(no_gate).ok());
    auto g = std::make_unique<filter_t>(*f);
    const auto p0 = f->state().p;
    pose_outcome oc{};
    REQUIRE(f->push_pose(m.t_ns, z).ok());  // the default R (5 mm)
    const double moved_default = (f->state().p - p0).norm();
    const mat6 huge = 1e6 * mat6::Identity();
    REQUIRE(g->push_pose(m.t_ns, z, huge, &oc).ok());
    CHECK(oc == pose_outcome::accepted);
    const double moved_huge = (g->state().p - p0).norm();
    CHECK(moved_default > 1e-3);
    CHECK(moved_huge < 1e-6 * moved_default * 1e3);  // 1e-3 of the default's move
    CHECK(g->stats().poses_accepted == f->stats().poses_accepted);
    // The gate uses the given R: 25 cm off is gated out with the default R, and accepted with
    // a 20-cm sigma.
    z.p += Eigen::Vector3d(0.0, 0.25, 0.0);
    auto k = std::make_unique<filter_t>(*h);
    CHECK(h->push_pose(m.t_ns, z) == errc::rejected_by_gate);
    mat6 wide = mat6::Identity() * 1e-4;
    wide.topLeftCorner<3, 3>() = Eigen::Matrix3d::Identity() * 0.04;
    CHECK(k->push_pose(m.t_ns, z, wide, &oc).ok());
    CHECK(oc == pose_outcome::accepted);
  }

  TEST_CASE(
      "pose covariance: non-finite, asymmetric or not positive definite is refused, state intact") {
    qn_synth::options o;
    o.duration = 3;
    const auto d = qn_synth::make(o, 79);
    auto f = start(d, o, 79);
    run_in_order(*f, d, 300, rigid<double>{}, nullptr);
    const auto before = f->current();
    const std::size_t hist = f->history_size();
    const auto& m = d.poses[20];
    const rigid<double> z = in_map(m, rigid<double>{});
    mat6 C = default_cov(o);
    mat6 bad = C;
    bad(2, 2) = std::numeric_limits<double>::quiet_NaN();
    CHECK(f->push_pose(m.t_ns, z, bad) == errc::not_finite);
    bad = C;
    bad(4, 1) = std::numeric_limits<double>::infinity();
    CHECK(f->push_pose(m.t_ns, z, bad) == errc::not_finite);
    bad = C;
    bad(0, 0) = -1e-4;
    CHECK(f->push_pose(m.t_ns, z, bad) == errc::not_positive_definite);
    bad = C;
    bad(1, 1) = 0.0;
    CHECK(f->push_pose(m.t_ns, z, bad) == errc::not_positive_definite);
    CHECK(f->push_pose(m.t_ns, z, mat6::Zero()) == errc::not_positive_definite);
    bad = C;
    bad(0, 3) = 1e-5;  // (3, 0) left at 0
    CHECK(f->push_pose(m.t_ns, z, bad) == errc::invalid_argument);
    bad = C;
    bad(0, 1) = bad(1, 0) = 1e-4;  // symmetric but |rho| = 4 > 1: indefinite
    CHECK(f->push_pose(m.t_ns, z, bad) == errc::not_positive_definite);
    CHECK(same(f->current(), before));
    CHECK(f->history_size() == hist);
    // A valid covariance with a bad pose is still refused by the pose checks.
    rigid<double> zn = z;
    zn.p.x() = std::numeric_limits<double>::quiet_NaN();
    CHECK(f->push_pose(m.t_ns, zn, C) == errc::not_finite);
    CHECK(f->push_pose(d.imu[0].t_ns - 1, z, C) == errc::too_old);
    CHECK(same(f->current(), before));
  }

  TEST_CASE(
      "state_at: equal latency - a late pose changes the past after its exposure, not before") {
    qn_synth::options o;
    o.duration = 12;
    o.pose_offset_s = 0.0017;  // between IMU samples
    const auto d = qn_synth::make(o, 4343);
    auto in_order = start(d, o, 5);
    auto late = start(d, o, 5);
    const std::size_t lag = 16;  // 80 ms at 200 Hz
    std::size_t next_in = 0, next_late = 0;
    int checked = 0, moved_after = 0;
    quadnav_test::alloc_counter allocs;
    long long query_allocs = 0;
    for (std::size_t k = 1; k < d.imu.size(); ++k) {
      REQUIRE(in_order->push_imu(d.imu[k]).ok());
      REQUIRE(late->push_imu(d.imu[k]).ok());
      while (next_in < d.poses.size() && d.poses[next_in].imu_index + 1 == k) {
        const auto& m = d.poses[next_in++];
        const status st = in_order->push_pose(m.t_ns, m.q, m.p);
        REQUIRE((st.ok() || st == errc::rejected_by_gate));
      }
      while (next_late < d.poses.size() && d.poses[next_late].imu_index + 1 + lag == k) {
        const auto& m = d.poses[next_late++];
        const std::int64_t t_before = m.t_ns - 1000000, t_after = m.t_ns + 7000000;  // -1 ms, +7 ms
        filter_t::filter_state sb0, sa0, sb1, sa1, ref;
        const quadnav_test::alloc_counter qa;
        REQUIRE(late->state_at(t_before, sb0).ok());
        REQUIRE(late->state_at(t_after, sa0).ok());
        const status st = late->push_pose(m.t_ns, m.q, m.p);
        REQUIRE((st.ok() || st == errc::rejected_by_gate));
        REQUIRE(late->state_at(t_before, sb1).ok());
        REQUIRE(late->state_at(t_after, sa1).ok());
        query_allocs += qa.count();
        // Before the exposure time nothing changed, bit for bit.
        CHECK(same(sb0, sb1));
        if (st.ok()) {
          moved_after += (sa1.x.p - sa0.x.p).norm() > 0.0 ? 1 : 0;
          CHECK(sa1.stats.poses_accepted == sa0.stats.poses_accepted + 1);
        }
        // At equal information the late filter equals the in-order one (which got every pose
        // right after its exposure): at the exposure time and after it.
        REQUIRE(in_order->state_at(m.t_ns, ref).ok());
        filter_t::filter_state at_t;
        REQUIRE(late->state_at(m.t_ns, at_t).ok());
        CHECK(same(at_t, ref));
        REQUIRE(in_order->state_at(t_after, ref).ok());
        CHECK(same(sa1, ref));
        ++checked;
      }
    }
    CHECK(checked > 200);
    CHECK(moved_after == static_cast<int>(late->stats().poses_accepted));
    CHECK(query_allocs == 0);
    CHECK(allocs.count() == 0);
    // The causal output (current) equals the state at the newest time; at an IMU sample's time
    // the query gives that event's own state.
    filter_t::filter_state now;
    REQUIRE(late->state_at(late->time_ns(), now).ok());
    CHECK(same(now, late->current()));
    // Between two samples the query is the propagation from the earlier one: its covariance
    // grows monotonically (trace) across the interval.
    filter_t::filter_state s1, s2;
    const std::int64_t t_a = d.imu[d.imu.size() - 30].t_ns;
    REQUIRE(late->state_at(t_a + 1000000, s1).ok());
    REQUIRE(late->state_at(t_a + 4000000, s2).ok());
    CHECK(s2.P.topLeftCorner<9, 9>().trace() > s1.P.topLeftCorner<9, 9>().trace());
    rigid<double> w;
    REQUIRE(late->pose_at(t_a + 1000000, w).ok());
    CHECK(w.p == s1.x.p);
    CHECK(w.q.coeffs() == s1.x.q.coeffs());
  }

  TEST_CASE("state_at: outside the history is refused and the output left untouched") {
    qn_synth::options o;
    o.duration = 3;
    const auto d = qn_synth::make(o, 80);
    filter_t fresh;
    filter_t::filter_state out;
    out.t_ns = 12345;
    CHECK(fresh.state_at(0, out) == errc::not_initialized);
    auto f = start(d, o, 80);
    run_in_order(*f, d, 400, rigid<double>{}, nullptr);  // 400 events > the 256 of the history
    REQUIRE(f->history_size() == filter_t::history_capacity());
    CHECK(f->history_begin_ns() > d.imu[0].t_ns);
    CHECK(f->state_at(f->history_begin_ns() - 1, out) == errc::too_old);
    CHECK(f->state_at(f->time_ns() + 1, out) == errc::time_gap);
    CHECK(out.t_ns == 12345);
    CHECK(f->state_at(f->history_begin_ns(), out).ok());
    CHECK(out.t_ns == f->history_begin_ns());
    rigid<double> w;
    w.p.setConstant(7.0);
    CHECK(f->pose_at(f->time_ns() + 1, w) == errc::time_gap);
    CHECK(w.p == Eigen::Vector3d::Constant(7.0));
  }
}
