// fusion::align_visual_inertial: the start's visual-inertial alignment on the real EuRoC IMU,
// with poses from the real ground truth, from still and moving starts; outliers, bad input,
// and what each setting refuses.
#include <doctest/doctest.h>

#include <Eigen/Geometry>
#include <cmath>
#include <random>
#include <string>
#include <vector>

#include "quadnav/fusion/alignment.hpp"
#include "quadnav/imu/euroc_reader.hpp"
#include "quadnav/metrics/trajectory_io.hpp"
#include "test_support.hpp"

using namespace quadnav;
using namespace quadnav::fusion;

namespace {

struct cut {
  std::vector<imu::imu_sample<double>> imu;
  metrics::trajectory gt;  // world_T_imu, 20 Hz (the ASL file also has velocity and biases)
};

cut load_v102() {
  cut c;
  REQUIRE(imu::read_euroc_imu_csv(quadnav_test::test_data("fusion/v102_imu0_first30s.csv").c_str(),
                                  c.imu)
              .ok());
  auto gt =
      metrics::read_euroc_csv(quadnav_test::test_data("fusion/v102_groundtruth_first30s_20hz.csv"));
  REQUIRE(gt.has_value());
  c.gt = *gt;
  REQUIRE(c.gt.extras.size() == c.gt.poses.size());
  return c;
}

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

/// The window of ground-truth poses from `t_begin` for `seconds`, mapped into a VO-like map
/// frame (the first pose's frame: tilted, arbitrary yaw) and perturbed by white noise.
std::vector<aligned_pose> window_of(const cut& c, double t_begin, double seconds, double sp,
                                    double sr, std::uint64_t seed,
                                    rigid<double>* map_T_world = nullptr,
                                    std::size_t* first_index = nullptr) {
  std::mt19937_64 rng(seed);
  std::normal_distribution<double> n01(0.0, 1.0);
  std::vector<aligned_pose> w;
  rigid<double> mTw;
  bool have = false;
  for (std::size_t i = 0; i < c.gt.poses.size(); ++i) {
    const auto& g = c.gt.poses[i];
    if (g.t < t_begin || g.t > t_begin + seconds) continue;
    rigid<double> T;
    T.q = g.q;
    T.p = g.p;
    if (!have) {
      mTw = T.inverse();
      have = true;
      if (first_index != nullptr) *first_index = i;
    }
    const rigid<double> m = mTw * T;
    aligned_pose a;
    a.t_ns = static_cast<std::int64_t>(std::llround(g.t * 1e9));
    a.q = (m.q * so3_exp<double>(sr * Eigen::Vector3d(n01(rng), n01(rng), n01(rng)))).normalized();
    a.p = m.p + sp * Eigen::Vector3d(n01(rng), n01(rng), n01(rng));
    w.push_back(a);
  }
  if (map_T_world != nullptr) *map_T_world = mTw;
  return w;
}

double angle_deg(const Eigen::Vector3d& a, const Eigen::Vector3d& b) {
  return std::acos(std::max(-1.0, std::min(1.0, a.normalized().dot(b.normalized())))) * 180.0 /
         3.14159265358979;
}

}  // namespace

TEST_SUITE("fusion/alignment") {
  TEST_CASE(
      "gravity, velocity and gyro bias from one second of poses, still and moving (V1_02, real "
      "IMU)") {
    const cut c = load_v102();
    const double t0 = c.gt.poses.front().t;
    // 1 s: still on the ground; 14 s and 22 s: flying.
    for (const double start : {1.0, 14.0, 22.0}) {
      rigid<double> mTw;
      std::size_t first = 0;
      const auto w = window_of(c, t0 + start, 1.0, 0.004, 0.003, 7, &mTw, &first);
      REQUIRE(w.size() >= 19);
      const auto r = align_visual_inertial<>(
          span<const aligned_pose>(w.data(), w.size()),
          span<const imu::imu_sample<double>>(c.imu.data(), c.imu.size()), alignment_params{});
      REQUIRE(r.has_value());
      // Gravity in the map frame: the true one is world -z mapped into the map.
      const Eigen::Vector3d g_true = mTw.q * Eigen::Vector3d(0, 0, -9.81);
      const double g_err = angle_deg(r->gravity_map, g_true);
      // Velocity at the last pose, in the map frame.
      const std::size_t last = first + w.size() - 1;
      const Eigen::Vector3d v_true = mTw.q * c.gt.extras[last].v;
      const Eigen::Vector3d v_est = r->world_T_map.q.conjugate() * r->x.v;
      const Eigen::Vector3d bg_true = c.gt.extras[last].bw;
      MESSAGE("start " << start << " s: gravity " << g_err << " deg off (|g| fitted "
                       << r->gravity_norm_fit << " +- " << r->gravity_sigma << "), velocity error "
                       << (v_est - v_true).norm() << " m/s of " << v_true.norm()
                       << ", gyro bias error " << (r->x.bg - bg_true).norm() << " rad/s, residual "
                       << r->rms_residual << " m, noise " << r->position_noise << " m / "
                       << r->rotation_noise << " rad");
      CHECK(g_err < 1.5);
      CHECK((v_est - v_true).norm() < 0.08);
      CHECK((r->x.bg - bg_true).norm() < 0.02);
      CHECK(r->poses_dropped == 0);
      // The state is the last pose's, in a z-up world.
      CHECK(r->t_ns == w.back().t_ns);
      const rigid<double> wTi_est{r->x.q, r->x.p};
      const rigid<double> mTi_est = r->world_T_map.inverse() * wTi_est;
      CHECK((mTi_est.p - w.back().p).norm() < 0.02);
      // The covariance is positive definite and the tilt error is within its stated spread.
      Eigen::LLT<Eigen::Matrix<double, 15, 15>> llt(r->P);
      CHECK(llt.info() == Eigen::Success);
      const double tilt_sigma = std::sqrt(r->P.block<3, 3>(6, 6).trace() / 3.0);
      CHECK(g_err * 3.14159265358979 / 180.0 < 4.0 * tilt_sigma + 0.005);
      // The estimated noise is near the noise put in (white 4 mm, 3 mrad).
      CHECK(r->position_noise > 0.002);
      CHECK(r->position_noise < 0.008);
      CHECK(r->rotation_noise > 0.0015);
      CHECK(r->rotation_noise < 0.006);
    }
  }

  TEST_CASE("a moving start on the real MH_01 IMU: the fitted gravity agrees with the truth") {
    const cut c = load_mh01();
    const double t0 = c.gt.poses.front().t;
    for (const double start : {6.0, 12.0, 20.0, 27.0}) {
      rigid<double> mTw;
      const auto w = window_of(c, t0 + start, 1.0, 0.006, 0.004, 11, &mTw);
      const auto r = align_visual_inertial<>(
          span<const aligned_pose>(w.data(), w.size()),
          span<const imu::imu_sample<double>>(c.imu.data(), c.imu.size()), alignment_params{});
      REQUIRE(r.has_value());
      const double g_err = angle_deg(r->gravity_map, mTw.q * Eigen::Vector3d(0, 0, -9.81));
      MESSAGE("MH_01 cut, start " << start << " s: gravity " << g_err << " deg off, residual "
                                  << r->rms_residual << " m");
      CHECK(g_err < 2.0);
    }
  }

  TEST_CASE(
      "outliers in the window are left out; poses that disagree with the IMU are not a start") {
    const cut c = load_v102();
    const double t0 = c.gt.poses.front().t + 14.0;
    rigid<double> mTw;
    auto w = window_of(c, t0, 1.0, 0.004, 0.003, 3, &mTw);
    const span<const imu::imu_sample<double>> imu(c.imu.data(), c.imu.size());
    const auto clean = align_visual_inertial<>(span<const aligned_pose>(w.data(), w.size()), imu,
                                               alignment_params{});
    REQUIRE(clean.has_value());
    SUBCASE("a 30-cm position outlier") {
      w[7].p += Eigen::Vector3d(0.2, -0.2, 0.1);
      const auto r = align_visual_inertial<>(span<const aligned_pose>(w.data(), w.size()), imu,
                                             alignment_params{});
      REQUIRE(r.has_value());
      CHECK(r->poses_dropped == 1);
      CHECK(angle_deg(r->gravity_map, clean->gravity_map) < 0.5);
    }
    SUBCASE("the first pose tilted by 20 degrees") {
      w[0].q = (w[0].q * so3_exp<double>(Eigen::Vector3d(0.25, -0.2, 0.1))).normalized();
      const auto r = align_visual_inertial<>(span<const aligned_pose>(w.data(), w.size()), imu,
                                             alignment_params{});
      REQUIRE(r.has_value());
      CHECK(r->poses_dropped >= 1);
      CHECK(angle_deg(r->gravity_map, mTw.q * Eigen::Vector3d(0, 0, -9.81)) < 1.5);
    }
    SUBCASE("poses of random places") {
      std::mt19937_64 rng(9);
      std::uniform_real_distribution<double> u(-1.0, 1.0);
      for (auto& p : w) p.p += 0.3 * Eigen::Vector3d(u(rng), u(rng), u(rng));
      const auto r = align_visual_inertial<>(span<const aligned_pose>(w.data(), w.size()), imu,
                                             alignment_params{});
      CHECK(r.error() == errc::not_converged);
    }
    SUBCASE("poses scaled by 1.5 (a wrong metric scale)") {
      for (auto& p : w) p.p = w[0].p + 1.5 * (p.p - w[0].p);
      auto r = align_visual_inertial<>(span<const aligned_pose>(w.data(), w.size()), imu,
                                       alignment_params{});
      // Either refused or with gravity far from the truth would be wrong: a flying window
      // scaled by 1.5 does not fit the IMU.
      if (r.has_value()) CHECK(r->rms_residual > 0.005);
    }
  }

  TEST_CASE("bad input and settings are refused") {
    const cut c = load_v102();
    auto w = window_of(c, c.gt.poses.front().t + 14.0, 1.0, 0.004, 0.003, 3);
    const span<const imu::imu_sample<double>> imu(c.imu.data(), c.imu.size());
    auto run = [&](const std::vector<aligned_pose>& poses,
                   const alignment_params& p = alignment_params{}) {
      return align_visual_inertial<>(span<const aligned_pose>(poses.data(), poses.size()), imu, p)
          .error();
    };
    CHECK(run(std::vector<aligned_pose>(w.begin(), w.begin() + 5)) == errc::empty_input);
    auto unsorted = w;
    std::swap(unsorted[3], unsorted[4]);
    CHECK(run(unsorted) == errc::out_of_order);
    auto nan = w;
    nan[5].p.x() = std::nan("");
    CHECK(run(nan) == errc::not_finite);
    // The IMU does not cover the window.
    const span<const imu::imu_sample<double>> early(c.imu.data(), 100);
    CHECK(align_visual_inertial<>(span<const aligned_pose>(w.data(), w.size()), early,
                                  alignment_params{})
              .error() == errc::time_gap);
    // Each setting out of range, with its name in the message.
    struct bad {
      const char* name;
      void (*set)(alignment_params&);
    };
    const bad cases[] = {
        {"min_window", [](alignment_params& p) { p.min_window = 0; }},
        {"min_poses", [](alignment_params& p) { p.min_poses = 2; }},
        {"gravity", [](alignment_params& p) { p.gravity = -1; }},
        {"gravity_sigmas", [](alignment_params& p) { p.gravity_sigmas = std::nan(""); }},
        {"gravity_allowance", [](alignment_params& p) { p.gravity_allowance = -0.1; }},
        {"max_residual", [](alignment_params& p) { p.max_residual = 0; }},
        {"outlier_sigmas", [](alignment_params& p) { p.outlier_sigmas = 0; }},
        {"outlier_floor", [](alignment_params& p) { p.outlier_floor = -1; }},
        {"rotation_outlier_floor",
         [](alignment_params& p) { p.rotation_outlier_floor = std::nan(""); }},
        {"max_outlier_share", [](alignment_params& p) { p.max_outlier_share = 0.5; }},
        {"gyro_bias_prior", [](alignment_params& p) { p.gyro_bias_prior = 0; }},
        {"accel_bias_prior", [](alignment_params& p) { p.accel_bias_prior = -1; }},
        {"rotation_sigma", [](alignment_params& p) { p.rotation_sigma = 0; }},
        {"position_sigma", [](alignment_params& p) { p.position_sigma = std::nan(""); }},
        {"max_imu_gap", [](alignment_params& p) { p.max_imu_gap = 0; }},
    };
    for (const auto& b : cases) {
      alignment_params p;
      b.set(p);
      const status s = p.validate();
      CHECK(s == errc::invalid_argument);
      CHECK(std::string(s.message()).find(b.name) != std::string::npos);
      CHECK(run(w, p) == errc::invalid_argument);
    }
  }
}
