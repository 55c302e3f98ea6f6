// A seeded property test of fusion::eskf: arbitrary interleavings of IMU samples, poses,
// zero-velocity and zero-rate updates, gap bridges, map resets and anchors, with duplicated,
// out-of-order, too old and too new timestamps, NaN, infinities and non-unit quaternions.
// After every call: a refused input leaves the newest state bit-identical; the state is finite;
// P is symmetric and positive definite; no call allocates. Then a clean stretch must bring the
// filter back to taking poses (it never locks itself out). Float and double.
#if defined(__GNUC__) && !defined(__clang__)
#pragma GCC diagnostic ignored \
    "-Wmaybe-uninitialized"  // GCC 12 false positive in AVX-512 intrinsics
#endif
#include <doctest/doctest.h>

#include <cmath>
#include <cstdint>
#include <limits>
#include <memory>
#include <random>
#include <string>

#include "quadnav/fusion/eskf.hpp"
#include "test_support.hpp"

using namespace quadnav;
using namespace quadnav::fusion;

namespace {

template <class S>
struct checker {
  using filter_t = eskf<S, 128>;
  using state_t = typename filter_t::filter_state;
  using vec3 = Eigen::Matrix<S, 3, 1>;
  using quat = Eigen::Quaternion<S>;

  std::size_t calls = 0, refused = 0, not_intact = 0, not_finite = 0, not_symmetric = 0, not_pd = 0;
  long long allocations = 0;

  static bool same(const state_t& a, const state_t& b) {
    return a.t_ns == b.t_ns && a.x.p == b.x.p && a.x.v == b.x.v &&
           a.x.q.coeffs() == b.x.q.coeffs() && a.x.ba == b.x.ba && a.x.bg == b.x.bg && a.P == b.P &&
           a.anchored == b.anchored && a.world_T_map.p == b.world_T_map.p &&
           a.world_T_map.q.coeffs() == b.world_T_map.q.coeffs();
  }

  /// Checks the filter after a call that returned `st`, given the newest state before it.
  void after(const filter_t& f, const state_t& before, const status& st) {
    ++calls;
    const state_t& s = f.current();
    if (!st.ok() && st != errc::rejected_by_gate) {
      ++refused;
      if (!same(before, s)) ++not_intact;
    }
    if (!s.x.p.allFinite() || !s.x.v.allFinite() || !s.x.q.coeffs().allFinite() ||
        !s.x.ba.allFinite() || !s.x.bg.allFinite() || !s.P.allFinite()) {
      ++not_finite;
      return;
    }
    const S scale = s.P.cwiseAbs().maxCoeff();
    if ((s.P - s.P.transpose()).cwiseAbs().maxCoeff() >
        S(64) * std::numeric_limits<S>::epsilon() * scale)
      ++not_symmetric;
    const Eigen::LLT<Eigen::Matrix<S, 15, 15>> llt(s.P);
    if (llt.info() != Eigen::Success) ++not_pd;
  }
};

template <class S>
void run_property(std::uint64_t seed, int steps) {
  using C = checker<S>;
  using filter_t = typename C::filter_t;
  using state_t = typename C::state_t;
  using vec3 = typename C::vec3;
  using quat = typename C::quat;
  std::mt19937_64 rng(seed);
  std::uniform_real_distribution<double> u01(0.0, 1.0);
  std::normal_distribution<double> n01;
  const S nan = std::numeric_limits<S>::quiet_NaN(), inf = std::numeric_limits<S>::infinity();

  eskf_params<S> p;
  p.imu_T_cam.p = vec3(S(0.02), S(-0.06), S(0.01));
  auto f = std::make_unique<filter_t>(p);
  imu::imu_sample<S> first;
  first.t_ns = 1000000000LL;
  first.accel = vec3(S(0), S(0), p.gravity);
  nominal_state<S> x0;
  REQUIRE(f->initialize(first, x0, Eigen::Matrix<S, 15, 15>::Identity() * S(1e-2)).ok());

  C chk;
  std::int64_t t_imu = first.t_ns;  // newest IMU time handed in (valid or not)
  auto bad_value = [&](int k) -> S { return k == 0 ? nan : (k == 1 ? inf : -inf); };
  auto noisy = [&](double sigma) {
    return vec3(S(sigma * n01(rng)), S(sigma * n01(rng)), S(sigma * n01(rng)));
  };
  auto pose_near_estimate = [&](double sigma, vec3& pos, quat& q) {
    // A pose consistent with the newest estimate through the anchor (identity until one is set).
    const state_t& s = f->current();
    rigid<S> w;
    w.q = s.x.q;
    w.p = s.x.p;
    const rigid<S> m = s.world_T_map.inverse() * w * p.imu_T_cam;
    pos = m.p + noisy(sigma);
    q = m.q;
  };

  for (int i = 0; i < steps; ++i) {
    const double r = u01(rng);
    const state_t before = f->current();
    status st = status::success();
    const quadnav_test::alloc_counter alloc;
    if (r < 0.70) {  // an IMU sample
      imu::imu_sample<S> s;
      const double kind = u01(rng);
      std::int64_t dt = 5000000;
      if (kind < 0.04)
        dt = 0;  // duplicate
      else if (kind < 0.08)
        dt = -static_cast<std::int64_t>(1 + u01(rng) * 5e7);  // out of order
      else if (kind < 0.10)
        dt = 200000000;  // over max_imu_gap
      s.t_ns = f->current().t_ns + dt;
      s.accel = vec3(S(0), S(0), p.gravity) + noisy(0.3);
      s.gyro = noisy(0.05);
      const double v = u01(rng);
      if (v < 0.03)
        s.accel[static_cast<int>(u01(rng) * 3) % 3] = bad_value(static_cast<int>(u01(rng) * 3) % 3);
      else if (v < 0.05)
        s.gyro[static_cast<int>(u01(rng) * 3) % 3] = bad_value(static_cast<int>(u01(rng) * 3) % 3);
      else if (v < 0.06)
        s.accel *= S(1000);  // beyond any real accelerometer, finite
      st = (kind >= 0.08 && kind < 0.10 && u01(rng) < 0.5) ? f->bridge_gap(s) : f->push_imu(s);
      t_imu = std::max(t_imu, s.t_ns);
    } else if (r < 0.90) {  // a pose
      vec3 pos;
      quat q;
      pose_near_estimate(u01(rng) < 0.8 ? 0.005 : 0.5, pos, q);
      const double kind = u01(rng);
      std::int64_t t = f->current().t_ns;
      if (kind < 0.5)
        t -= static_cast<std::int64_t>(u01(rng) * 1e8);  // late by up to 100 ms
      else if (kind < 0.55)
        t -= 5000000000LL;  // older than the history
      else if (kind < 0.60)
        t += 1000000000LL;  // far ahead of the IMU
      else if (kind < 0.65)
        t += 10000000;  // just ahead: held
      const double v = u01(rng);
      if (v < 0.03)
        pos[0] = bad_value(static_cast<int>(u01(rng) * 3) % 3);
      else if (v < 0.05)
        q.coeffs() *= S(1.5);  // not a rotation
      else if (v < 0.06)
        q.coeffs()[3] = nan;
      if (u01(rng) < 0.3) {
        Eigen::Matrix<S, 6, 6> c = Eigen::Matrix<S, 6, 6>::Identity() * S(1e-4);
        if (u01(rng) < 0.1) c(0, 0) = -S(1);  // not a covariance
        if (u01(rng) < 0.05) c(2, 3) = nan;
        st = f->push_pose(t, q, pos, c);
      } else {
        st = f->push_pose(t, q, pos);
      }
    } else if (r < 0.96) {  // a zero-velocity or zero-rate update
      const std::int64_t t = f->current().t_ns - static_cast<std::int64_t>(u01(rng) * 5e7);
      S sigma = S(0.01 + 0.1 * u01(rng));
      const double v = u01(rng);
      if (v < 0.1)
        sigma = nan;
      else if (v < 0.2)
        sigma = -sigma;
      pose_outcome oc{};
      st = u01(rng) < 0.5 ? f->push_zero_velocity(t, sigma, &oc) : f->push_zero_rate(t, sigma, &oc);
    } else if (r < 0.98) {
      f->reset_map();
    } else {
      rigid<S> a;
      a.p = noisy(1.0);
      a.q = quat(Eigen::AngleAxis<S>(S(u01(rng) * 6.0), vec3::UnitZ()));
      if (u01(rng) < 0.2) a.p[1] = nan;
      st = f->set_anchor(a);
    }
    chk.allocations += alloc.count();
    chk.after(*f, before, st);
  }
  MESSAGE("seed " << seed << " (" << std::string(sizeof(S) == 4 ? "float" : "double")
                  << "): " << chk.calls << " calls, " << chk.refused << " refused; poses accepted "
                  << f->stats().poses_accepted << ", rejected " << f->stats().poses_rejected
                  << ", divergence resets " << f->stats().divergence_resets);
  CHECK(chk.refused > 0);  // the premise: the stream held bad input
  CHECK(chk.not_intact == 0);
  CHECK(chk.not_finite == 0);
  CHECK(chk.not_symmetric == 0);
  CHECK(chk.not_pd == 0);
  CHECK(chk.allocations == 0);

  // A clean stretch: still, level, poses at the map origin through a fixed anchor. The filter
  // must take poses again within a few seconds, whatever the state the stream left.
  rigid<S> anchor;
  REQUIRE(f->set_anchor(anchor).ok());
  std::int64_t t = f->current().t_ns;
  std::size_t taken_last_second = 0;
  const std::size_t accepted_before = f->stats().poses_accepted;
  for (int k = 1; k <= 200 * 8; ++k) {
    t += 5000000;
    imu::imu_sample<S> s;
    s.t_ns = t;
    s.accel = vec3(S(0), S(0), p.gravity);
    const status si = f->push_imu(s);
    if (!si.ok()) REQUIRE(f->bridge_gap(s).ok());
    if (k % 10 == 0) {
      pose_outcome oc{};
      rigid<S> imu_at_origin;
      const rigid<S> cam = imu_at_origin * p.imu_T_cam;
      const status sp = f->push_pose(t, cam.q, cam.p, &oc);
      const bool took = sp.ok() && (oc == pose_outcome::accepted || oc == pose_outcome::reset ||
                                    oc == pose_outcome::reanchored || oc == pose_outcome::anchored);
      if (k > 200 * 7 && took) ++taken_last_second;
    }
  }
  MESSAGE("clean stretch: " << f->stats().poses_accepted - accepted_before << " poses accepted, "
                            << taken_last_second << " of 20 in the last second; position "
                            << f->current().x.p.norm() << " m from the origin");
  CHECK(taken_last_second >= 18);
  CHECK(f->current().x.p.norm() < S(0.05));
}

}  // namespace

TEST_SUITE("fusion/eskf property") {
  TEST_CASE_TEMPLATE(
      "hostile interleavings: refusals leave the state intact; P stays symmetric PD; no "
      "allocation; no lock-out",
      S, float, double) {
    for (std::uint64_t seed : {11u, 12u, 13u}) run_property<S>(seed, 6000);
  }
}
