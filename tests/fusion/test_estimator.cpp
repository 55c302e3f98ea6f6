// fusion::estimator: the start from any time of a real IMU stream, the restart that bounds
// every hold-out rule, the visual noise measured from the poses, bad input, no allocation.
#include <doctest/doctest.h>

#include <Eigen/Geometry>
#include <cmath>
#include <cstring>
#include <memory>
#include <random>
#include <vector>

#include "quadnav/fusion/estimator.hpp"
#include "quadnav/imu/euroc_reader.hpp"
#include "quadnav/metrics/trajectory_io.hpp"
#include "test_support.hpp"

using namespace quadnav;
using namespace quadnav::fusion;

namespace {

struct cut {
  std::vector<imu::imu_sample<double>> imu;
  metrics::trajectory gt;
};

cut load_mh01() {
  cut c;
  REQUIRE(imu::read_euroc_imu_csv(quadnav_test::test_data("fusion/mh01_imu0_41s_71s.csv").c_str(),
                                  c.imu)
              .ok());
  auto gt = metrics::read_tum(quadnav_test::test_data("fusion/mh01_groundtruth_41s_71s_20hz.txt"));
  REQUIRE(gt.has_value());
  c.gt = *gt;
  return c;
}

/// A 20-Hz pose of the IMU frame (identity extrinsic), white noise; `jump` added to the
/// position from `t_jump` on (a VO map that moved without saying so).
struct pose_source {
  const cut& c;
  rigid<double> mTw;
  std::mt19937_64 rng;
  std::normal_distribution<double> n01{0.0, 1.0};
  double sp = 0.004, sr = 0.003;
  pose_source(const cut& cc, std::size_t first, std::uint64_t seed) : c(cc), rng(seed) {
    rigid<double> T;
    T.q = c.gt.poses[first].q;
    T.p = c.gt.poses[first].p;
    mTw = T.inverse();
  }
  rigid<double> at(std::size_t i) {
    rigid<double> T;
    T.q = c.gt.poses[i].q;
    T.p = c.gt.poses[i].p;
    rigid<double> m = mTw * T;
    m.q = (m.q * so3_exp<double>(sr * Eigen::Vector3d(n01(rng), n01(rng), n01(rng)))).normalized();
    m.p += sp * Eigen::Vector3d(n01(rng), n01(rng), n01(rng));
    return m;
  }
};

using est_t = estimator<double, 512>;

estimator_params<double> default_params() {
  estimator_params<double> p;
  p.filter.imu = imu::noise_densities<double>{}.scaled(12.0, 4.0);
  return p;
}

/// Runs IMU and poses (poses from ground-truth index `first`, arriving `latency` late) through
/// `e`; `hook(i, pose)` may change each pose. Returns the outcomes by ground-truth index.
template <class Hook>
std::vector<pose_outcome> drive(est_t& e, const cut& c, std::size_t first, double latency,
                                std::uint64_t seed, Hook hook) {
  pose_source src(c, first, seed);
  std::vector<pose_outcome> out(c.gt.poses.size(), pose_outcome::rejected);
  std::size_t next = first;
  for (const auto& s : c.imu) {
    while (next < c.gt.poses.size() && c.gt.poses[next].t + latency <= s.t()) {
      rigid<double> z = src.at(next);
      hook(next, z);
      pose_outcome oc = pose_outcome::rejected;
      const auto t_ns = static_cast<std::int64_t>(std::llround(c.gt.poses[next].t * 1e9));
      const status st = e.push_pose(t_ns, z.q, z.p, &oc);
      if (st.ok() || st == errc::rejected_by_gate) out[next] = oc;
      ++next;
    }
    const status ist = e.push_imu(s);
    INFO("push_imu: " << std::string(ist.message()) << " filter t " << e.filter().time_ns()
                      << " s.t " << s.t_ns << " started " << e.started() << " restarts "
                      << e.stats().reinitialisations);
    REQUIRE(ist.ok());
  }
  return out;
}

bool taken(pose_outcome o) {
  return o == pose_outcome::accepted || o == pose_outcome::anchored || o == pose_outcome::reset ||
         o == pose_outcome::reanchored;
}

}  // namespace

TEST_SUITE("fusion/estimator") {
  TEST_CASE("starts within a second from any time of a real flight, and takes the poses after") {
    const cut c = load_mh01();
    for (const double start : {0.0, 1.0, 5.5, 11.0, 20.0}) {
      for (const double latency : {0.0, 0.08}) {
        std::size_t first = 0;
        while (c.gt.poses[first].t < c.gt.poses.front().t + start) ++first;
        auto e = std::make_unique<est_t>(default_params());
        const auto oc = drive(*e, c, first, latency, 21, [](std::size_t, rigid<double>&) {});
        INFO("start " << start << " latency " << latency << ": alignments tried "
                      << e->stats().alignments_tried << ", failed "
                      << e->stats().alignments_failed);
        REQUIRE(e->started());
        const double t_first = c.gt.poses[first].t;
        const double t_start = static_cast<double>(e->stats().first_start_ns) * 1e-9;
        // Poses ahead of the IMU (no latency) are held and applied later: count from the stats.
        std::size_t n = 0;
        for (std::size_t i = first; i < c.gt.poses.size(); ++i)
          if (c.gt.poses[i].t + latency <= c.imu.back().t()) ++n;
        const std::size_t ok = e->filter_stats().poses_accepted + e->stats().poses_aligned;
        static_cast<void>(oc);
        MESSAGE("start " << start << " s, latency " << latency << " s: started "
                         << (t_start - t_first) << " s after the first pose, " << ok << " of " << n
                         << " poses used, restarts " << e->stats().reinitialisations << ", noise "
                         << e->pose_position_sigma() << " m / " << e->pose_rotation_sigma()
                         << " rad");
        CHECK(t_start - t_first < 1.0);
        CHECK(static_cast<double>(ok) >= 0.95 * static_cast<double>(n));
        CHECK(e->stats().reinitialisations == 0);
        // The measured noise is near what was put in (4 mm, 3 mrad).
        CHECK(e->pose_position_sigma() > 0.002);
        CHECK(e->pose_position_sigma() < 0.008);
        CHECK(e->state().p.allFinite());
      }
    }
  }

  TEST_CASE(
      "no lock-out: poses that agree but are refused restart the filter within about a second") {
    const cut c = load_mh01();
    // Every rule of the filter that could take the poses back is switched off (re-anchoring,
    // recoveries, the divergence reset); the VO's map moves by 1 m at 12 s without saying so.
    auto p = default_params();
    p.filter.reanchor_after = 1000000;
    p.filter.recover_after_coast = 0;
    p.filter.reset_after = 0;
    auto e = std::make_unique<est_t>(p);
    const double t_jump = c.gt.poses.front().t + 12.0;
    const auto oc = drive(*e, c, 0, 0.05, 4, [&](std::size_t i, rigid<double>& z) {
      if (c.gt.poses[i].t >= t_jump) z.p += Eigen::Vector3d(0.6, -0.8, 0.0);
    });
    REQUIRE(e->stats().reinitialisations == 1);
    // Refused from the jump until the restart, taken after it.
    double t_back = -1;
    std::size_t after = 0, after_ok = 0;
    for (std::size_t i = 0; i < c.gt.poses.size(); ++i) {
      if (c.gt.poses[i].t < t_jump) continue;
      if (t_back < 0 && oc[i] == pose_outcome::reset) t_back = c.gt.poses[i].t;
      if (t_back >= 0 && c.gt.poses[i].t > t_back) {
        ++after;
        if (taken(oc[i])) ++after_ok;
      }
    }
    MESSAGE("restart " << t_back - t_jump << " s after the jump; " << after_ok << " of " << after
                       << " poses taken after");
    CHECK(t_back - t_jump >= 1.0);
    CHECK(t_back - t_jump < 1.2);
    CHECK(static_cast<double>(after_ok) >= 0.95 * static_cast<double>(after - 10));
    // The world frame keeps its yaw and origin: the anchor moved by the jump, rotated into the world.
    CHECK(e->world_T_map().p.norm() < 0.2);
  }

  TEST_CASE("poses that do not agree with each other never restart it") {
    const cut c = load_mh01();
    auto e = std::make_unique<est_t>(default_params());
    std::mt19937_64 rng(5);
    std::uniform_real_distribution<double> u(-1.0, 1.0);
    const double t_bad = c.gt.poses.front().t + 10.0, t_good = t_bad + 5.0;
    const auto oc = drive(*e, c, 0, 0.03, 8, [&](std::size_t i, rigid<double>& z) {
      const double t = c.gt.poses[i].t;
      if (t >= t_bad && t < t_good) z.p += 0.5 * Eigen::Vector3d(u(rng), u(rng), u(rng));
    });
    CHECK(e->stats().reinitialisations == 0);
    MESSAGE("alignments tried " << e->stats().alignments_tried << ", failed "
                                << e->stats().alignments_failed);
    std::size_t late = 0, late_ok = 0;
    for (std::size_t i = 0; i < c.gt.poses.size(); ++i)
      if (c.gt.poses[i].t > t_good + 1.0 && c.gt.poses[i].t < c.imu.back().t()) {
        ++late;
        if (taken(oc[i])) ++late_ok;
      }
    MESSAGE("after 5 s of garbage: " << late_ok << " of " << late << " poses taken");
    CHECK(static_cast<double>(late_ok) >= 0.9 * static_cast<double>(late));
  }

  TEST_CASE(
      "bad input is refused and leaves the estimator as it was; no allocation after construction") {
    const cut c = load_mh01();
    auto e = std::make_unique<est_t>(default_params());
    pose_source src(c, 0, 3);
    std::size_t next = 0, k = 0;
    // Run 6 s.
    for (; k < c.imu.size() && c.imu[k].t() < c.imu.front().t() + 6.0; ++k) {
      while (next < c.gt.poses.size() && c.gt.poses[next].t <= c.imu[k].t()) {
        const rigid<double> z = src.at(next);
        static_cast<void>(e->push_pose(
            static_cast<std::int64_t>(std::llround(c.gt.poses[next].t * 1e9)), z.q, z.p));
        ++next;
      }
      REQUIRE(e->push_imu(c.imu[k]).ok());
    }
    REQUIRE(e->started());
    const auto before = e->filter().current();
    const auto stats_before = e->stats();
    imu::imu_sample<double> s = c.imu[k];
    s.gyro.x() = std::nan("");
    CHECK(e->push_imu(s) == errc::not_finite);
    CHECK(e->push_imu(c.imu[k - 1]) == errc::out_of_order);
    const std::int64_t t_last = c.imu[k - 1].t_ns;
    CHECK(e->push_pose(t_last, Eigen::Quaterniond(2, 0, 0, 0), Eigen::Vector3d::Zero()) ==
          errc::invalid_argument);
    CHECK(e->push_pose(t_last, Eigen::Quaterniond::Identity(),
                       Eigen::Vector3d(std::nan(""), 0, 0)) == errc::not_finite);
    CHECK(e->filter().current().x.p == before.x.p);
    CHECK(e->filter().current().P == before.P);
    CHECK(e->stats().alignments_tried == stats_before.alignments_tried);
    // No allocation per IMU sample or pose, including the noise monitor's alignments.
    quadnav_test::alloc_counter allocs;
    for (; k < c.imu.size() && c.imu[k].t() < c.imu.front().t() + 12.0; ++k) {
      while (next < c.gt.poses.size() && c.gt.poses[next].t <= c.imu[k].t()) {
        const rigid<double> z = src.at(next);
        static_cast<void>(e->push_pose(
            static_cast<std::int64_t>(std::llround(c.gt.poses[next].t * 1e9)), z.q, z.p));
        ++next;
      }
      REQUIRE(e->push_imu(c.imu[k]).ok());
    }
    CHECK(allocs.count() == 0);
    CHECK(e->stats().noise_updates > 3);
  }

  TEST_CASE("float: the same start and run") {
    const cut c = load_mh01();
    auto e = std::make_unique<estimator<float, 256>>();
    estimator_params<float> p;
    p.filter.imu = imu::noise_densities<float>{}.scaled(12.0f, 4.0f);
    REQUIRE(e->set_params(p).ok());
    pose_source src(c, 0, 2);
    std::size_t next = 0;
    for (const auto& sd : c.imu) {
      while (next < c.gt.poses.size() && c.gt.poses[next].t <= sd.t()) {
        const rigid<double> z = src.at(next);
        static_cast<void>(
            e->push_pose(static_cast<std::int64_t>(std::llround(c.gt.poses[next].t * 1e9)),
                         z.q.cast<float>(), z.p.cast<float>()));
        ++next;
      }
      imu::imu_sample<float> s;
      s.t_ns = sd.t_ns;
      s.gyro = sd.gyro.cast<float>();
      s.accel = sd.accel.cast<float>();
      REQUIRE(e->push_imu(s).ok());
    }
    REQUIRE(e->started());
    // The last estimate is near the last pose.
    const rigid<double> last = src.at(next - 1);
    const rigid<float>& a = e->world_T_map();
    const Eigen::Vector3f p_map = a.q.conjugate() * (e->state().p - a.p);
    MESSAGE("float: last position " << (p_map.cast<double>() - last.p).norm()
                                    << " m from the last pose");
    CHECK((p_map.cast<double>() - last.p).norm() < 0.05);
    CHECK(e->filter_stats().poses_accepted > 500);
  }

  TEST_CASE("settings out of range are refused with the field's name") {
    estimator_params<double> p;
    est_t* e = new est_t();
    p.window = 0.1;
    CHECK(std::strstr(e->set_params(p).message(), "window") != nullptr);
    p = estimator_params<double>{};
    p.reinit_after = 0;
    CHECK(std::strstr(e->set_params(p).message(), "reinit_after") != nullptr);
    p = estimator_params<double>{};
    p.noise_smoothing = 1.5;
    CHECK(std::strstr(e->set_params(p).message(), "noise_smoothing") != nullptr);
    p = estimator_params<double>{};
    p.noise_max = 0.0001;
    CHECK(std::strstr(e->set_params(p).message(), "noise_max") != nullptr);
    p = estimator_params<double>{};
    p.filter.pose_position_sigma = -1;
    CHECK_FALSE(e->set_params(p).ok());
    CHECK(e->params().window == estimator_params<double>{}.window);
    delete e;
  }
}
