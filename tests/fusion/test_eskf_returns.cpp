// Robustness at the two moments where one pose decides a lot: the first pose after a dropout
// (the coasted state may be far outside its covariance on a real IMU) and the very first pose
// (which sets the anchor, and so the frame of run_offline's whole output).
#if defined(__GNUC__) && !defined(__clang__)
#pragma GCC diagnostic ignored \
    "-Wmaybe-uninitialized"  // GCC 12 false positive in AVX-512 intrinsics
#endif
#include <doctest/doctest.h>

#include <algorithm>
#include <cmath>
#include <memory>
#include <random>
#include <string>
#include <vector>

#include "quadnav/fusion/eskf.hpp"
#include "quadnav/fusion/offline.hpp"
#include "quadnav/imu/euroc_reader.hpp"
#include "quadnav/metrics/trajectory_io.hpp"
#include "synthetic.hpp"
#include "test_support.hpp"

using namespace quadnav;
using namespace quadnav::fusion;

namespace {

using filter_t = eskf<double, 256>;

/// The EuRoC filter settings of docs/fusion.md (Kalibr densities x12 white, x4 walks).
eskf_params<double> qn_euroc_params() {
  eskf_params<double> p;
  p.imu = euroc_effective_noise();
  p.imu_T_cam = qn_synth::euroc_imu_T_cam();
  p.pose_position_sigma = 0.006;
  p.pose_rotation_sigma = 0.006;
  return p;
}

/// A filter with settings `prm` initialised at the true first state of `d` (no anchor yet).
std::unique_ptr<filter_t> start_at_first_state(const qn_synth::dataset& d,
                                               const eskf_params<double>& prm) {
  auto f = std::make_unique<filter_t>(prm);
  nominal_state<double> x0;
  x0.p = d.truth[0].p;
  x0.v = d.truth[0].v;
  x0.q = d.truth[0].q;
  x0.ba = d.truth[0].ba;
  x0.bg = d.truth[0].bg;
  REQUIRE(f->initialize(d.imu[0], x0, qn_synth::initial_cov()).ok());
  return f;
}

std::unique_ptr<filter_t> start_at_truth(const qn_synth::dataset& d, const qn_synth::options& o,
                                         double recover_after_coast) {
  auto prm = qn_synth::params_for<double>(o, d.imu_T_cam);
  prm.recover_after_coast = recover_after_coast;
  auto f = start_at_first_state(d, prm);
  REQUIRE(f->set_anchor(rigid<double>{}).ok());
  return f;
}

struct return_result {
  pose_outcome first = pose_outcome::accepted;  // the outcome of the first pose after the dark
  bool first_ok = false;
  double err_after_first = 0;  // position error right after that pose [m]
  double coast_err = 0;        // position error just before it [m]
  eskf_stats stats{};
};

/// 30 s of the synthetic motion with a 2-s dark stretch from 15 s, during which the IMU
/// carries an unmodelled 0.4 m/s^2 acceleration error (the filter's covariance does not know
/// it: a real IMU's scale-factor error in a fast turn, say), so the coasted position ends far
/// outside its covariance. `outlier` moves the first returning pose by that much.
return_result run_return(double recover_after_coast, const Eigen::Vector3d& outlier) {
  qn_synth::options o;
  o.duration = 30;
  const auto d = qn_synth::make(o, 77);
  auto f = start_at_truth(d, o, recover_after_coast);
  const std::int64_t dark_begin = d.imu[0].t_ns + 15000000000LL,
                     dark_end = dark_begin + 2000000000LL;
  return_result r;
  std::size_t next = 0;
  for (std::size_t k = 1; k < d.imu.size(); ++k) {
    auto s = d.imu[k];
    if (s.t_ns > dark_begin && s.t_ns <= dark_end) s.accel += Eigen::Vector3d(0.4, 0.0, 0.0);
    REQUIRE(f->push_imu(s).ok());
    while (next < d.poses.size() && d.poses[next].imu_index == k) {
      const auto& m = d.poses[next++];
      if (m.t_ns >= dark_begin && m.t_ns < dark_end) continue;
      if (m.t_ns < dark_end) {
        const status st = f->push_pose(m.t_ns, m.q, m.p);
        CHECK((st.ok() || st == errc::rejected_by_gate));
        continue;
      }
      // The first pose after the dark stretch: the moment under test.
      r.coast_err = (f->state().p - d.truth[k].p).norm();
      const status st = f->push_pose(m.t_ns, m.q, Eigen::Vector3d(m.p + outlier), &r.first);
      CHECK((st.ok() || st == errc::rejected_by_gate));
      r.first_ok = st.ok();
      r.err_after_first = (f->state().p - d.truth[k].p).norm();
      r.stats = f->stats();
      return r;
    }
  }
  FAIL("no pose after the dark stretch");
  r.stats = f->stats();
  return r;
}

/// The same dark stretch, with the first `offsets.size()` returning poses moved by `offsets`
/// (zero: a good pose), `return_vetoes` as given; the position error after each of those poses
/// and after the last pose, and the filter's counters.
struct veto_result {
  std::vector<double> err_after;  // after each of the first returning poses [m]
  std::vector<pose_outcome> outcomes;
  double final_err = 0;  // after the last pose [m]
  eskf_stats stats{};
  nominal_state<double> final_state{};
  Eigen::Vector3d coast_error =
      Eigen::Vector3d::Zero();  // estimate - truth before the first returning pose
};

/// `delay` IMU samples between a pose's time and its delivery (0: in order, with its sample).
veto_result run_return_vetoes(int return_vetoes, const std::vector<Eigen::Vector3d>& offsets,
                              std::size_t delay = 0, double accel_error = 0.4) {
  qn_synth::options o;
  o.duration = 20;
  const auto d = qn_synth::make(o, 77);
  auto prm = qn_synth::params_for<double>(o, d.imu_T_cam);
  prm.return_vetoes = return_vetoes;
  auto f = start_at_first_state(d, prm);
  REQUIRE(f->set_anchor(rigid<double>{}).ok());
  const std::int64_t dark_begin = d.imu[0].t_ns + 12000000000LL,
                     dark_end = dark_begin + 2000000000LL;
  veto_result r;
  std::size_t next = 0, returned = 0;
  for (std::size_t k = 1; k < d.imu.size(); ++k) {
    auto s = d.imu[k];
    if (s.t_ns > dark_begin && s.t_ns <= dark_end)
      s.accel += Eigen::Vector3d(accel_error, 0.0, 0.0);
    REQUIRE(f->push_imu(s).ok());
    while (next < d.poses.size() && d.poses[next].imu_index + delay <= k) {
      const auto& m = d.poses[next++];
      if (m.t_ns >= dark_begin && m.t_ns < dark_end) continue;
      const bool under_test = m.t_ns >= dark_end && returned < offsets.size();
      if (under_test && returned == 0) r.coast_error = f->state().p - d.truth[k].p;
      const Eigen::Vector3d p = under_test ? Eigen::Vector3d(m.p + offsets[returned]) : m.p;
      pose_outcome oc{};
      const status st = f->push_pose(m.t_ns, m.q, p, &oc);
      CHECK((st.ok() || st == errc::rejected_by_gate));
      CHECK(st.ok() == (oc != pose_outcome::rejected));
      if (under_test) {
        ++returned;
        r.err_after.push_back((f->state().p - d.truth[k].p).norm());
        r.outcomes.push_back(oc);
      }
      r.final_err = (f->state().p - d.truth[k].p).norm();
    }
  }
  for (; next < d.poses.size(); ++next) {  // the poses still in flight at the end
    const auto& m = d.poses[next];
    const status st = f->push_pose(m.t_ns, m.q, m.p);
    CHECK((st.ok() || st == errc::rejected_by_gate));
  }
  r.stats = f->stats();
  r.final_state = f->state();
  return r;
}

/// RMSE from 5 s on of run_offline's output on the shipped MH_01 cut (real IMU), with poses
/// from its ground truth (3 mm / 2 mrad noise), without and with the very first pose moved
/// by (dp, dtheta).
void first_pose_outlier(const Eigen::Vector3d& dp, const Eigen::Vector3d& dtheta, double& r_clean,
                        double& r_dirty, offline_summary& sd) {
  std::vector<imu::imu_sample<double>> imu_samples;
  REQUIRE(imu::read_euroc_imu_csv(quadnav_test::test_data("fusion/mh01_imu0_41s_71s.csv").c_str(),
                                  imu_samples)
              .ok());
  const auto gt =
      metrics::read_tum(quadnav_test::test_data("fusion/mh01_groundtruth_41s_71s_20hz.txt"));
  REQUIRE(gt.has_value());
  const rigid<double> ic = qn_synth::euroc_imu_T_cam();
  std::mt19937_64 rng(5);
  std::normal_distribution<double> n01(0.0, 1.0);
  std::vector<timed_pose> clean;
  for (const auto& g : gt->poses) {
    if (g.t < imu_samples.front().t() + 0.05 || g.t > imu_samples.back().t()) continue;
    rigid<double> w;
    w.q = g.q;
    w.p = g.p;
    const rigid<double> c = w * ic;
    timed_pose z;
    z.t_meas = g.t;
    z.t_arrival = g.t + 0.06;
    z.q =
        (c.q * so3_exp<double>(0.002 * Eigen::Vector3d(n01(rng), n01(rng), n01(rng)))).normalized();
    z.p = c.p + 0.003 * Eigen::Vector3d(n01(rng), n01(rng), n01(rng));
    clean.push_back(z);
  }
  REQUIRE(clean.size() > 100);
  std::vector<timed_pose> dirty = clean;
  dirty[0].p += dp;
  dirty[0].q = (dirty[0].q * so3_exp<double>(dtheta)).normalized();
  const auto params = qn_euroc_params();
  auto rmse_of = [&](const std::vector<timed_pose>& poses, offline_summary& sm) {
    std::vector<fused_sample> out;
    REQUIRE(run_offline(imu_samples, poses, params, offline_options{}, out, sm).ok());
    // One output per IMU sample from the start on, and the start within a second of the poses.
    REQUIRE(out.size() == imu_samples.size() - sm.imu_before_start - sm.imu_rejected);
    REQUIRE(sm.start_time >= 0.0);
    CHECK(sm.start_time - poses.front().t_meas < 1.0);
    double s2 = 0;
    std::size_t n = 0, gi = 0;
    for (const auto& o : out) {
      const double t = static_cast<double>(o.t_ns) * 1e-9;
      if (t < imu_samples.front().t() + 5.0) continue;
      while (gi + 1 < gt->poses.size() && gt->poses[gi].t < t) ++gi;
      if (std::abs(gt->poses[gi].t - t) > 0.003) continue;  // ground truth at 20 Hz
      s2 += (o.p - gt->poses[gi].p).squaredNorm();
      ++n;
    }
    REQUIRE(n > 100);
    return std::sqrt(s2 / static_cast<double>(n));
  };
  offline_summary sc;
  r_clean = rmse_of(clean, sc);
  r_dirty = rmse_of(dirty, sd);
}

}  // namespace

TEST_SUITE("fusion/eskf returns") {
  TEST_CASE("the first pose after a dropout recovers a coasted error far outside P at once") {
    const return_result off = run_return(0.0, Eigen::Vector3d::Zero());  // the rule switched off
    const return_result on = run_return(0.5, Eigen::Vector3d::Zero());   // default
    MESSAGE("coasted error " << on.coast_err << " m; off: first pose "
                             << std::string(off.first_ok ? "taken" : "gated out")
                             << ", error after it " << off.err_after_first
                             << " m; on: " << std::string(on.first_ok ? "taken" : "gated out")
                             << ", error after it " << on.err_after_first << " m, recoveries "
                             << on.stats.recoveries);
    REQUIRE(on.coast_err > 0.3);  // the premise: the dark stretch left the state decimetres off
    // Without the rule the gate refuses it (and the next) before a recovery on the third.
    CHECK_FALSE(off.first_ok);
    CHECK(off.err_after_first > 0.3);
    // With it, the first pose is taken: widened P, the error drops to the pose noise.
    CHECK(on.first_ok);
    CHECK(on.stats.recoveries >= 1);
    CHECK(on.err_after_first < 0.03);
    CHECK(on.stats.reanchors == 0);
  }

  TEST_CASE("a lone returning pose never moves the anchor, however far it is") {
    // A 3-m outlier as the first pose after the dropout: the rule may recover on it (the
    // filter cannot tell it from a coasted error) but must not re-anchor on one pose.
    const return_result r = run_return(0.5, Eigen::Vector3d(3.0, -2.0, 0.5));
    CHECK(r.stats.reanchors == 0);
  }

  TEST_CASE(
      "return_vetoes: an outlier as the first pose after a dropout is taken back by the next "
      "pose") {
    const Eigen::Vector3d none = Eigen::Vector3d::Zero();
    // A 0.1 m/s^2 unmodelled acceleration in the dark leaves a coast error e (estimate -
    // truth) of about 0.19 m: a good pose's residual is -e. The outlier, 30 cm with its
    // rotation intact (the rotation rule takes it), is off to the side, so its residual is the
    // larger.
    const double ae = 0.1;
    const Eigen::Vector3d e = run_return_vetoes(0, {none}, 0, ae).coast_error;
    REQUIRE(e.norm() > 0.1);
    const Eigen::Vector3d outlier = 0.3 * e.cross(Eigen::Vector3d::UnitZ()).normalized();
    // The premise, without the check: the outlier is taken, and the next good pose is refused.
    const veto_result off = run_return_vetoes(0, {outlier, none, none}, 0, ae);
    MESSAGE("off: errors after the returning poses " << off.err_after[0] << ", " << off.err_after[1]
                                                     << ", " << off.err_after[2] << " m; final "
                                                     << off.final_err << " m");
    REQUIRE(off.outcomes[0] == pose_outcome::accepted);
    CHECK(off.err_after[0] > 0.08);
    CHECK(off.outcomes[1] == pose_outcome::rejected);
    CHECK(off.err_after[1] > 0.08);
    CHECK(off.stats.return_vetoes == 0);
    // With it (the default): the second pose vetoes the first and returns in its place.
    const veto_result on =
        run_return_vetoes(eskf_params<double>{}.return_vetoes, {outlier, none, none}, 0, ae);
    MESSAGE("on: errors after the returning poses "
            << on.err_after[0] << ", " << on.err_after[1] << ", " << on.err_after[2] << " m; final "
            << on.final_err << " m, vetoes " << on.stats.return_vetoes);
    CHECK(on.outcomes[0] == pose_outcome::accepted);  // what the filter knew then
    CHECK(on.outcomes[1] == pose_outcome::accepted);
    CHECK(on.outcomes[2] == pose_outcome::accepted);
    CHECK(on.err_after[1] < 0.03);
    CHECK(on.err_after[2] < 0.03);
    CHECK(on.stats.return_vetoes == 1);
    CHECK(on.stats.reanchors == 0);
    CHECK(on.final_err < 0.03);
    // An outlier offset towards the coasted estimate lands nearer to it than the next good
    // pose does, so that pose's veto is undone (the filter cannot tell the two apart from one
    // pose) and it is refused. The third pose asks again, and is the one judged: it lands
    // nearer than the return, so its veto stands and the estimate is back on the poses.
    const veto_result toward =
        run_return_vetoes(2,
                          {Eigen::Vector3d(0.2 * e.normalized() +
                                           0.1 * e.cross(Eigen::Vector3d::UnitZ()).normalized()),
                           none, none},
                          0, ae);
    MESSAGE("outlier towards the coasted estimate: errors "
            << toward.err_after[0] << ", " << toward.err_after[1] << ", " << toward.err_after[2]
            << " m, final " << toward.final_err << " m, vetoes " << toward.stats.return_vetoes);
    CHECK(toward.outcomes[1] == pose_outcome::rejected);
    CHECK(toward.outcomes[2] == pose_outcome::accepted);
    CHECK(toward.stats.return_vetoes == 1);
    CHECK(toward.err_after[2] < 0.03);
    CHECK(toward.final_err < 0.03);
  }

  TEST_CASE(
      "return_vetoes: a good return is kept, and an outlier after it is refused, not let in") {
    const Eigen::Vector3d none = Eigen::Vector3d::Zero();
    const veto_result clean = run_return_vetoes(2, {none, none, none});
    CHECK(clean.stats.return_vetoes == 0);
    CHECK(clean.err_after[0] < 0.03);
    CHECK(clean.err_after[2] < 0.03);
    // A good return, then a 40-cm outlier the gate refuses. Without the return it would meet
    // the coasted estimate, but it jumps further from it than the return did: the veto is
    // undone, the return stands and the outlier is refused.
    const Eigen::Vector3d outlier(-0.30, 0.25, -0.08);
    const veto_result bad = run_return_vetoes(2, {none, outlier, none, none});
    MESSAGE("good return then an outlier: errors "
            << bad.err_after[0] << ", " << bad.err_after[1] << ", " << bad.err_after[2] << ", "
            << bad.err_after[3] << " m, vetoes " << bad.stats.return_vetoes);
    CHECK(bad.stats.return_vetoes == 0);
    CHECK(bad.outcomes[1] == pose_outcome::rejected);
    CHECK(bad.err_after[0] < 0.03);
    CHECK(bad.err_after[1] <
          0.06);  // the prediction 50 ms past the return, its velocity still loose
    CHECK(bad.err_after[2] < 0.03);
    CHECK(bad.err_after[3] < 0.03);
    CHECK(bad.final_err < 0.03);
    CHECK(bad.stats.reanchors == 0);
  }

  TEST_CASE("return_vetoes: a veto on late poses (60 ms) ends in the same state as in order") {
    const Eigen::Vector3d none = Eigen::Vector3d::Zero();
    const Eigen::Vector3d outlier = 0.3 * run_return_vetoes(0, {none}, 0, 0.1)
                                              .coast_error.cross(Eigen::Vector3d::UnitZ())
                                              .normalized();
    const veto_result in_order = run_return_vetoes(2, {outlier, none, none}, 0, 0.1);
    const veto_result late = run_return_vetoes(2, {outlier, none, none}, 12, 0.1);
    CHECK(in_order.stats.return_vetoes == 1);
    CHECK(late.stats.return_vetoes == 1);
    CHECK(late.stats.poses_accepted == in_order.stats.poses_accepted);
    CHECK(late.stats.poses_rejected == in_order.stats.poses_rejected);
    CHECK(late.final_state.p == in_order.final_state.p);
    CHECK(late.final_state.v == in_order.final_state.v);
    CHECK(late.final_state.q.coeffs() == in_order.final_state.q.coeffs());
  }

  TEST_CASE(
      "a recovery on tilted poses keeps the IMU's tilt; on yawed poses it takes the yaw "
      "(recover_tilt)") {
    // 20 s of the synthetic motion; from 10 s for 1.5 s the camera poses are rotated by 0.06 rad
    // about a world axis (horizontal: a tilted night pose; vertical: a yaw step), then true
    // again. The rotated poses agree with each other, so after `reanchor_after` rejections the
    // filter recovers on them. Returned: the largest tilt and yaw error of the estimate.
    auto run = [](const Eigen::Vector3d& world_axis, double recover_tilt, double& tilt_max,
                  double& yaw_max, std::uint32_t& recoveries) {
      qn_synth::options o;
      o.duration = 20;
      const auto d = qn_synth::make(o, 31);
      auto prm = qn_synth::params_for<double>(o, d.imu_T_cam);
      prm.recover_tilt = recover_tilt;
      auto f = start_at_first_state(d, prm);
      REQUIRE(f->set_anchor(rigid<double>{}).ok());
      const std::int64_t t0 = d.imu[0].t_ns + 10000000000LL, t1 = t0 + 250000000LL;
      const Eigen::Quaterniond rot(Eigen::AngleAxisd(0.06, world_axis.normalized()));
      tilt_max = yaw_max = 0;
      std::size_t next = 0;
      for (std::size_t k = 1; k < d.imu.size(); ++k) {
        REQUIRE(f->push_imu(d.imu[k]).ok());
        while (next < d.poses.size() && d.poses[next].imu_index == k) {
          const auto& m = d.poses[next++];
          const bool bad = m.t_ns >= t0 && m.t_ns < t1;
          const status st = f->push_pose(m.t_ns, bad ? Eigen::Quaterniond(rot * m.q) : m.q, m.p);
          CHECK((st.ok() || st == errc::rejected_by_gate));
        }
        const Eigen::Matrix3d e = (d.truth[k].q.conjugate() * f->state().q).toRotationMatrix();
        // Tilt: the angle between the world vertical as the truth and the estimate see it in
        // the body frame (yaw leaves it alone).
        const Eigen::Vector3d zt = d.truth[k].q.conjugate() * Eigen::Vector3d::UnitZ(),
                              zf = f->state().q.conjugate() * Eigen::Vector3d::UnitZ();
        tilt_max = std::max(tilt_max, std::acos(std::min(1.0, zt.dot(zf))));
        yaw_max = std::max(yaw_max,
                           std::abs(so3_log<double>(Eigen::Quaterniond(e))
                                        .dot(d.truth[k].q.conjugate() * Eigen::Vector3d::UnitZ())));
      }
      recoveries = f->stats().recoveries;
    };
    double tilt0 = 0, yaw0 = 0, tilt1 = 0, yaw1 = 0, ytilt0 = 0, yyaw0 = 0;
    std::uint32_t rec0 = 0, rec1 = 0, yrec0 = 0;
    run(Eigen::Vector3d(1, 1, 0), 0.0, tilt0, yaw0, rec0);
    run(Eigen::Vector3d(1, 1, 0), 1.0, tilt1, yaw1, rec1);
    run(Eigen::Vector3d(0, 0, 1), 0.0, ytilt0, yyaw0, yrec0);
    MESSAGE("tilted poses: tilt error max "
            << tilt0 << " rad with recover_tilt 0 (" << rec0 << " recoveries), " << tilt1
            << " with 1 (" << rec1 << "); yawed poses, recover_tilt 0: yaw error max " << yyaw0
            << ", tilt " << ytilt0 << " (" << yrec0 << " recoveries)");
    CHECK(rec0 >= 1);
    CHECK(rec1 >= 1);
    CHECK(tilt1 > 0.03);         // the old rule: the tilted poses tilt the estimate
    CHECK(tilt0 < 0.5 * tilt1);  // the new one keeps most of the IMU's tilt
    CHECK(tilt0 < 0.03);
    CHECK(yrec0 >= 1);
    CHECK(yyaw0 > 0.03);  // a consistent yaw step is still taken
    CHECK(ytilt0 < 0.02);
    // Bad setting: outside [0, 1].
    qn_synth::options o;
    auto prm = qn_synth::params_for<double>(o, qn_synth::euroc_imu_T_cam());
    filter_t g(prm);
    prm.recover_tilt = 1.5;
    CHECK(g.set_params(prm) == errc::invalid_argument);
    prm.recover_tilt = std::nan("");
    CHECK(g.set_params(prm) == errc::invalid_argument);
  }

  TEST_CASE("the recover-after-coast setting is validated") {
    qn_synth::options o;
    auto prm = qn_synth::params_for<double>(o, qn_synth::euroc_imu_T_cam());
    filter_t f(prm);
    const auto before = f.params().recover_after_coast;
    prm.recover_after_coast = -1.0;
    CHECK(f.set_params(prm) == errc::invalid_argument);
    prm.recover_after_coast = std::nan("");
    CHECK(f.set_params(prm) == errc::invalid_argument);
    CHECK(f.params().recover_after_coast == before);  // unchanged
    prm.recover_after_coast = 0.0;                    // 0 switches the rule off
    CHECK(f.set_params(prm).ok());
  }

  TEST_CASE("run_offline: an outlier as the very first pose does not set the output frame") {
    // The output is expressed in the map frame of the anchor; an anchor taken from a gross
    // outlier would shift and rotate the whole output (seen on MH_01 with sim::visual_pose_model
    // seed 610: 20 cm, and the error grew with the distance). The frame is now the first anchor
    // that later poses confirm. The outlier here: 21 cm and 2 degrees.
    double r_clean = 0, r_dirty = 0;
    offline_summary sd;
    first_pose_outlier(Eigen::Vector3d(0.15, -0.12, 0.08), Eigen::Vector3d(0.03, -0.02, 0.02),
                       r_clean, r_dirty, sd);
    MESSAGE("RMSE from 5 s on: clean " << r_clean << " m, outlier first pose " << r_dirty
                                       << " m (reanchors " << sd.reanchors << ", rejected "
                                       << sd.poses_rejected << ")");
    CHECK(r_clean < 0.03);
    CHECK(r_dirty < r_clean + 0.005);
  }

  TEST_CASE("run_offline: a first pose tilted by 7 or 20 degrees is left out of the start") {
    // The first pose alone must not set the frame: tilted by several degrees, it would make
    // every later pose disagree with gravity. The start's alignment finds it by its rotation
    // residual against the gyro and leaves it out.
    for (const double deg : {7.0, 20.0}) {
      const double a = deg * 3.14159265358979 / 180.0;
      double r_clean = 0, r_dirty = 0;
      offline_summary sd;
      first_pose_outlier(Eigen::Vector3d(0.15, -0.12, 0.08),
                         Eigen::Vector3d(0.8, -0.45, 0.4).normalized() * a, r_clean, r_dirty, sd);
      MESSAGE("RMSE from 5 s on: clean "
              << r_clean << " m, first pose tilted by " << deg << " degrees " << r_dirty
              << " m (left out of the start " << sd.start_poses_dropped << ", rejected "
              << sd.poses_rejected << ", re-anchors " << sd.reanchors << ")");
      CHECK(r_clean < 0.03);
      CHECK(r_dirty < r_clean + 0.005);
      CHECK(sd.start_poses_dropped >= 1);
      CHECK(sd.reanchors == 0);
    }
  }

  TEST_CASE("the anchor vote: outcomes, the old rule with anchor_votes = 1, set_anchor skips it") {
    qn_synth::options o;
    o.duration = 4;
    const auto d = qn_synth::make(o, 91);
    const Eigen::Vector3d tilt(0.10, -0.06, 0.04);  // 7 degrees
    // Runs the first second; returns the outcomes of the first five poses, the first tilted.
    // `first_anchor`: the anchor right after the first pose.
    auto run = [&](int votes, bool known_anchor, std::vector<pose_outcome>& outs,
                   rigid<double>& first_anchor) {
      auto prm = qn_synth::params_for<double>(o, d.imu_T_cam);
      prm.anchor_votes = votes;
      auto f = start_at_first_state(d, prm);
      if (known_anchor) REQUIRE(f->set_anchor(rigid<double>{}).ok());
      std::size_t next = 0;
      for (std::size_t k = 1; k < d.imu.size() && outs.size() < 5; ++k) {
        REQUIRE(f->push_imu(d.imu[k]).ok());
        while (next < d.poses.size() && d.poses[next].imu_index == k && outs.size() < 5) {
          const auto& m = d.poses[next++];
          const Eigen::Quaterniond q =
              outs.empty() ? (m.q * so3_exp<double>(tilt)).normalized() : m.q;
          pose_outcome oc = pose_outcome::accepted;
          const status st = f->push_pose(m.t_ns, q, m.p, &oc);
          CHECK((st.ok() || st == errc::rejected_by_gate));
          if (outs.empty()) first_anchor = f->world_T_map();
          outs.push_back(oc);
        }
      }
      return f;
    };
    std::vector<pose_outcome> voted, old_rule, known;
    rigid<double> a_voted, a_old, a_known;
    const auto fv = run(3, false, voted, a_voted);
    const auto fo = run(1, false, old_rule, a_old);
    const auto fk = run(3, true, known, a_known);
    REQUIRE(voted.size() == 5);
    REQUIRE(old_rule.size() == 5);
    REQUIRE(known.size() == 5);
    // The tilted pose opens a vote, the next disagrees and opens a new one, two agree with it.
    CHECK(voted[0] == pose_outcome::voting);
    CHECK(voted[1] == pose_outcome::voting);
    CHECK(voted[2] == pose_outcome::voting);
    CHECK(voted[3] == pose_outcome::anchored);
    CHECK(voted[4] == pose_outcome::accepted);
    CHECK(fv->stats().poses_voting == 3);
    CHECK(fv->stats().poses_accepted == 1);
    // The synthetic map frame is the world frame: the voted anchor is (nearly) the identity.
    CHECK(so3_log<double>(fv->world_T_map().q).norm() < 0.03);
    CHECK(fv->world_T_map().p.norm() < 0.02);
    // The old rule anchors on the tilted pose: the anchor carries its 7 degrees (three
    // rejections under the unconfirmed anchor then re-anchor it, as anchor_votes = 1 does).
    CHECK(old_rule[0] == pose_outcome::anchored);
    CHECK(fo->stats().poses_voting == 0);
    CHECK(so3_log<double>(a_old.q).norm() > 0.1);
    // A known anchor: no vote, the tilted pose is judged by the gate and the rest are taken.
    CHECK(known[0] == pose_outcome::rejected);
    CHECK(known[1] == pose_outcome::accepted);
    CHECK(fk->stats().poses_voting == 0);
    // Validation: at least one vote.
    auto prm = fv->params();
    prm.anchor_votes = 0;
    CHECK(fv->set_params(prm) == errc::invalid_argument);
    CHECK(fv->params().anchor_votes == 3);
    // The divergence reset's settings (eskf_params::reset_after; 0 switches it off).
    prm = fv->params();
    prm.reset_after = -1.0;
    CHECK(fv->set_params(prm) == errc::invalid_argument);
    prm.reset_after = std::nan("");
    CHECK(fv->set_params(prm) == errc::invalid_argument);
    prm.reset_after = 1.0;
    prm.reset_min_poses = 2;
    CHECK(fv->set_params(prm) == errc::invalid_argument);
    prm.reset_min_poses = 5;
    prm.reset_max_accel = 0.0;
    CHECK(fv->set_params(prm) == errc::invalid_argument);
    prm.reset_max_accel = 20.0;
    prm.reset_after = 0.0;
    CHECK(fv->set_params(prm).ok());
  }
}
