// The pieces of the image-driven closed loop (sim/loop/image_loop.hpp) that need no rendered
// walk: the true-pose history used for the exposure, the VO covariance carried from the camera
// to the body frame, the refusal of bad settings, and the fused localiser's handling of a
// per-pose covariance (taken when fusion::eskf has the overload, a bad one counted and replaced
// by the configured sigmas).
#pragma GCC diagnostic ignored \
    "-Wmaybe-uninitialized"  // GCC 12 false positive in AVX-512 intrinsics (Eigen)
#include <doctest/doctest.h>

#include <cmath>
#include <limits>
#include <memory>
#include <random>

#include "quadnav/sim/loop/fused_localiser.hpp"
#include "quadnav/sim/loop/image_loop.hpp"
#include "quadnav/render/stereo_camera.hpp"
#include "quadnav/sim/robot.hpp"
#include "test_support.hpp"

using namespace quadnav;
using namespace quadnav::control;
using namespace quadnav::sim::loop;

namespace {

metrics::stamped_pose pose_at(double t, double x, double yaw) {
  metrics::stamped_pose p;
  p.t = t;
  p.p = Eigen::Vector3d(x, 2.0 * x, 0.3);
  p.q = Eigen::Quaterniond(Eigen::AngleAxisd(yaw, Eigen::Vector3d::UnitZ()));
  return p;
}

/// A small scene (one flat textured wall) and rig, enough to build a source.
struct tiny_world {
  render::scene sc;
  camera::stereo_calibration rig = render::go1_stereo_rig(320, 240);
  tiny_world() {
    gray8_image img(16, 16);
    for (int y = 0; y < 16; ++y)
      for (int x = 0; x < 16; ++x) img(x, y) = static_cast<std::uint8_t>((x * 37 + y * 91) & 255);
    auto t = render::mip_texture::make(img.cview());
    REQUIRE(t.has_value());
    sc.add_texture(std::move(t.value()));
    render::textured_quad q;
    q.origin = Eigen::Vector3d(3.0, 2.0, 2.0);
    q.axis_u = -Eigen::Vector3d::UnitY();
    q.axis_v = -Eigen::Vector3d::UnitZ();
    q.size_u = 4.0;
    q.size_v = 2.0;
    sc.quads.push_back(q);
  }
};

}  // namespace

TEST_SUITE("control/image_loop_parts") {
  TEST_CASE("pose_history interpolates between samples, clamps outside and keeps the newest") {
    pose_history<4> h;
    CHECK(h.at(1.0).isApprox(Eigen::Isometry3d::Identity()));
    h.push(pose_at(0.0, 0.0, 0.0));
    h.push(pose_at(1.0, 1.0, 0.4));
    h.push(pose_at(1.0, 5.0, 0.0));  // not after the newest: ignored
    CHECK(h.size() == 2);
    const Eigen::Isometry3d mid = h.at(0.25);
    CHECK(mid.translation().x() == doctest::Approx(0.25));
    CHECK(mid.translation().y() == doctest::Approx(0.5));
    CHECK(Eigen::AngleAxisd(mid.linear()).angle() == doctest::Approx(0.1));
    CHECK(h.at(-3.0).translation().x() == doctest::Approx(0.0));
    CHECK(h.at(7.0).translation().x() == doctest::Approx(1.0));
    for (int i = 2; i < 6; ++i) h.push(pose_at(i, i, 0.0));
    CHECK(h.size() == 4);                                        // the ring keeps the 4 newest
    CHECK(h.at(0.0).translation().x() == doctest::Approx(2.0));  // oldest kept is t = 2
  }

  TEST_CASE("the VO covariance carried to the body frame matches sampled perturbations") {
    // world_T_cam and a camera mounted ahead of and above the body, looking forward
    Eigen::Isometry3d world_T_cam = Eigen::Isometry3d::Identity();
    world_T_cam.linear() = (Eigen::AngleAxisd(0.7, Eigen::Vector3d::UnitZ()) *
                            Eigen::AngleAxisd(0.2, Eigen::Vector3d::UnitX()))
                               .toRotationMatrix() *
                           render::body_R_forward_camera();
    world_T_cam.translation() = Eigen::Vector3d(1.0, -2.0, 0.4);
    Eigen::Isometry3d body_T_cam = Eigen::Isometry3d::Identity();
    body_T_cam.linear() = render::body_R_forward_camera();
    body_T_cam.translation() = Eigen::Vector3d(0.25, 0.055, 0.08);
    const Eigen::Isometry3d cam_T_body = body_T_cam.inverse();
    Eigen::Matrix<double, 6, 6> A = Eigen::Matrix<double, 6, 6>::Random();
    const Eigen::Matrix<double, 6, 6> C =
        1e-6 * (A * A.transpose()) + 1e-7 * Eigen::Matrix<double, 6, 6>::Identity();
    const Eigen::Matrix<double, 6, 6> got = body_pose_covariance(world_T_cam, cam_T_body, C);
    // Monte Carlo in double precision: perturb world_T_cam by delta ~ N(0, C) with the VO's
    // convention (world_T_cam' = (retract(cam_T_world, delta))^-1), read the body errors
    // (world position, local rotation) and compare their covariance.
    const Eigen::LLT<Eigen::Matrix<double, 6, 6>> llt(C);
    const Eigen::Matrix<double, 6, 6> L = llt.matrixL();
    std::mt19937_64 rng(7);
    std::normal_distribution<double> n01;
    const Eigen::Isometry3d wb = world_T_cam * cam_T_body;
    Eigen::Matrix<double, 6, 6> S = Eigen::Matrix<double, 6, 6>::Zero();
    const int N = 40000;
    for (int i = 0; i < N; ++i) {
      Eigen::Matrix<double, 6, 1> z;
      for (int k = 0; k < 6; ++k) z[k] = n01(rng);
      const Eigen::Matrix<double, 6, 1> d = L * z;
      const Eigen::Isometry3d wc = vo::retract(world_T_cam.inverse(), d).inverse();
      const Eigen::Isometry3d wb2 = wc * cam_T_body;
      Eigen::Matrix<double, 6, 1> e;
      e.head<3>() = wb2.translation() - wb.translation();
      e.tail<3>() = vo::so3_log(wb.linear().transpose() * wb2.linear());
      S += e * e.transpose();
    }
    S /= N;
    const double scale = got.cwiseAbs().maxCoeff();
    CHECK((S - got).cwiseAbs().maxCoeff() < 0.03 * scale);
    CHECK((got - got.transpose()).cwiseAbs().maxCoeff() == 0.0);
  }

  TEST_CASE("run_image_loop refuses bad settings and an unusable source, changing nothing") {
    tiny_world w;
    image_source_params sp;
    image_pose_source<> src(w.sc, w.rig, sp);
    sim::robot bot(sim::robot_params{}, 1);
    vision_localiser loc;
    pure_pursuit empty;
    image_loop_result res;
    res.frames = 77;
    image_loop_config cfg;
    CHECK(run_image_loop(bot, loc, src, empty, cfg, res) == errc::not_initialized);
    pure_pursuit pp;
    REQUIRE(pp.set_route(*square_route()).ok());
    image_loop_config bad = cfg;
    bad.latency = -0.01;
    CHECK(run_image_loop(bot, loc, src, pp, bad, res) == errc::invalid_argument);
    bad = cfg;
    bad.seconds = std::numeric_limits<double>::quiet_NaN();
    CHECK(run_image_loop(bot, loc, src, pp, bad, res) == errc::invalid_argument);
    bad = cfg;
    bad.lights.segment_level = {0.5, 0.0};
    CHECK(run_image_loop(bot, loc, src, pp, bad, res) == errc::invalid_argument);
    bad = cfg;
    bad.max_pose_age = 0.0;
    CHECK(run_image_loop(bot, loc, src, pp, bad, res) == errc::invalid_argument);
    CHECK(res.frames == 77);  // refused before anything ran
    CHECK(bot.time() == 0.0);
    // a source whose scene is empty cannot render: refused at the start
    render::scene none;
    image_pose_source<> broken(none, w.rig, sp);
    CHECK_FALSE(broken.init_status().ok());
    CHECK_FALSE(run_image_loop(bot, loc, broken, pp, cfg, res).ok());
    CHECK(bot.time() == 0.0);
    // measure() refuses a bad light level or time and leaves the output alone
    REQUIRE_MESSAGE(src.init_status().ok(), src.init_status().message());
    auto still = [](double) { return Eigen::Isometry3d::Identity(); };
    image_measurement m;
    m.inliers = 5;
    CHECK(src.measure(still, 0.1, 0.0, 1, 0.05, nullptr, m) == errc::invalid_argument);
    CHECK(src.measure(still, 0.1, 1.5, 1, 0.05, nullptr, m) == errc::invalid_argument);
    CHECK(src.measure(still, std::nan(""), 1.0, 1, 0.05, nullptr, m) == errc::not_finite);
    CHECK(src.measure(still, 0.1, 1.0, 1, -1.0, nullptr, m) == errc::not_finite);
    CHECK(m.inliers == 5);
  }

  TEST_CASE("eskf_localiser takes a pose's own covariance, and falls back on a bad one") {
    eskf_localiser_params p;
    p.filter.imu = sim::go1_imu_noise();
    auto loc = std::make_unique<eskf_localiser<>>(p);
    sim::robot bot(sim::robot_params{}, 5);
    struct sink_t {
      eskf_localiser<>* l;
      void on_sample(const imu::imu_sample<double>& s) { l->on_sample(s); }
    } sink{loc.get()};
    const body_command still{};
    REQUIRE(bot.advance(still, 0.6, sink).ok());  // the still window
    auto measurement = [&bot]() {
      sim::visual_pose_measurement m;
      const auto tr = bot.truth();
      m.t_meas = m.t_arrival = tr.t;
      m.p = tr.p;
      m.q = tr.q;
      m.valid = true;
      return m;
    };
    const Eigen::Matrix<double, 6, 6> good = 1e-5 * Eigen::Matrix<double, 6, 6>::Identity();
    loc->on_visual(measurement(), good);  // starts the filter (the start uses the priors)
    REQUIRE(loc->filter().initialized());
    Eigen::Isometry3d pred;
    CHECK(loc->predict(pred));
    CHECK((pred.translation() - bot.truth().p).norm() < 1e-6);
    REQUIRE(bot.advance(still, 0.05, sink).ok());
    loc->on_visual(measurement(), good);
    Eigen::Matrix<double, 6, 6> bad = good;
    bad(0, 0) = -1.0;  // not positive definite
    REQUIRE(bot.advance(still, 0.05, sink).ok());
    loc->on_visual(measurement(), bad);
    bad = good;
    bad(1, 2) = std::nan("");
    REQUIRE(bot.advance(still, 0.05, sink).ok());
    loc->on_visual(measurement(), bad);
    const auto& c = loc->stats();
    CHECK(c.poses_refused == 0);  // the bad covariances fell back on the configured sigmas
    if (eskf_localiser<>::has_pose_covariance) {
      CHECK(c.poses_with_covariance == 1);
      CHECK(c.covariances_refused == 2);
    } else {
      CHECK(c.poses_with_covariance == 0);
      MESSAGE("fusion::eskf has no per-pose covariance overload: the configured R is used");
    }
    CHECK(loc->filter().stats().poses_accepted >= 3);
  }
}
