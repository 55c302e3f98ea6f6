#pragma GCC diagnostic ignored \
    "-Wmaybe-uninitialized"  // GCC 12 false positive in AVX-512 intrinsics
// VO pose solver and refinement: 3-point absolute orientation, RANSAC with outliers, robust
// Gauss-Newton, covariance consistency (NEES over seeds), bad input, determinism, no heap.
#include <doctest/doctest.h>

#include <cmath>
#include <cstdlib>
#include <random>
#include <vector>

#include "quadnav/vo/pose_solver.hpp"
#include "quadnav/vo/refine.hpp"
#include "synthetic_scene.hpp"
#include "test_support.hpp"

using namespace quadnav::vo;
using quadnav::span;

TEST_SUITE("vo/pose_solver") {
  TEST_CASE("absolute orientation is exact on noise-free points") {
    std::mt19937 rng(1);
    for (int trial = 0; trial < 20; ++trial) {
      const Eigen::Isometry3d T = vo_test::random_pose(rng, 1.0, 2.0);
      std::uniform_real_distribution<double> d(-3, 3);
      Eigen::Vector3d w[5], c[5];
      for (int i = 0; i < 5; ++i) {
        w[i] = Eigen::Vector3d(d(rng), d(rng), d(rng));
        c[i] = T * w[i];
      }
      Eigen::Isometry3d est;
      REQUIRE(absolute_orientation(w, c, trial % 2 ? 3 : 5, est).ok());
      CHECK((est.matrix() - T.matrix()).cwiseAbs().maxCoeff() < 1e-9);
      CHECK(est.linear().determinant() == doctest::Approx(1.0).epsilon(1e-12));
    }
  }

  TEST_CASE("absolute orientation rejects degenerate samples and leaves the output") {
    Eigen::Vector3d w[3] = {{0, 0, 1}, {1, 0, 1}, {2, 0, 1}};  // collinear
    Eigen::Vector3d c[3] = {{0, 0, 2}, {1, 0, 2}, {2, 0, 2}};
    Eigen::Isometry3d out = Eigen::Isometry3d::Identity();
    out.translation() = Eigen::Vector3d(7, 7, 7);
    CHECK(absolute_orientation(w, c, 3, out) == quadnav::errc::invalid_argument);
    CHECK(out.translation().x() == 7.0);
    Eigen::Vector3d same[3] = {{1, 1, 1}, {1, 1, 1}, {1, 1, 1}};
    CHECK(absolute_orientation(same, same, 3, out) == quadnav::errc::invalid_argument);
    CHECK(absolute_orientation(w, c, 2, out) == quadnav::errc::invalid_argument);
  }

  TEST_CASE("RANSAC recovers the pose with 40 % outliers and flags them") {
    const stereo_camera cam = vo_test::euroc_like_camera();
    int good = 0;
    for (std::uint32_t seed = 0; seed < 20; ++seed) {
      std::mt19937 rng(seed);
      const Eigen::Isometry3d T = vo_test::random_pose(rng, 0.5, 1.0);
      std::vector<bool> outl;
      auto corrs = vo_test::make_correspondences(cam, T, 200, 1.0, 0.4, rng, &outl);
      std::vector<std::uint8_t> mask(corrs.size(), 0);
      ransac_params rp;
      rp.seed = seed;
      auto r = ransac_pose(cam, span<const correspondence>(corrs.data(), corrs.size()),
                           span<std::uint8_t>(mask.data(), mask.size()), rp);
      REQUIRE(r.has_value());
      CHECK(r->iterations <= rp.max_iterations);
      // Nearly every true outlier is rejected; a random observation can fall near the truth.
      int outliers_in = 0, inliers_out = 0, n_out = 0;
      for (std::size_t i = 0; i < corrs.size(); ++i) {
        if (outl[i]) {
          ++n_out;
          outliers_in += mask[i];
        } else {
          inliers_out += 1 - mask[i];
        }
      }
      CHECK(outliers_in <= n_out / 20 + 1);
      CHECK(inliers_out < 30);  // 95 % chi^2 gate: about 5 % of true inliers fall out
      const double rot = vo_test::rotation_error_deg(r->cam_T_world, T);
      const double pos = vo_test::position_error(r->cam_T_world, T);
      CHECK(rot < 1.0);
      CHECK(pos < 0.10);
      // Refinement from the RANSAC guess reaches a few cm / tenths of a degree.
      auto f =
          refine_pose(cam, r->cam_T_world, span<const correspondence>(corrs.data(), corrs.size()),
                      span<std::uint8_t>(mask.data(), mask.size()));
      REQUIRE(f.has_value());
      const double rot2 = vo_test::rotation_error_deg(f->cam_T_world, T);
      const double pos2 = vo_test::position_error(f->cam_T_world, T);
      CHECK(rot2 < 0.2);
      CHECK(pos2 < 0.03);
      if (rot2 <= rot + 1e-9) ++good;
    }
    CHECK(good >= 17);  // refinement improves on the minimal solution in nearly every case
  }

  TEST_CASE("RANSAC is deterministic for a seed and fails cleanly on pure noise") {
    const stereo_camera cam = vo_test::euroc_like_camera();
    std::mt19937 rng(5);
    const Eigen::Isometry3d T = vo_test::random_pose(rng, 0.3, 0.5);
    auto corrs = vo_test::make_correspondences(cam, T, 150, 1.0, 0.3, rng, nullptr);
    std::vector<std::uint8_t> m1(corrs.size()), m2(corrs.size());
    span<const correspondence> cs(corrs.data(), corrs.size());
    auto a = ransac_pose(cam, cs, span<std::uint8_t>(m1.data(), m1.size()));
    auto b = ransac_pose(cam, cs, span<std::uint8_t>(m2.data(), m2.size()));
    REQUIRE(a.has_value());
    REQUIRE(b.has_value());
    CHECK(a->cam_T_world.matrix() == b->cam_T_world.matrix());
    CHECK(m1 == m2);

    auto noise = vo_test::make_correspondences(cam, T, 100, 1.0, 1.0, rng, nullptr);
    std::vector<std::uint8_t> m3(noise.size(), 9);
    ransac_params rp;
    rp.min_inliers = 20;
    auto c = ransac_pose(cam, span<const correspondence>(noise.data(), noise.size()),
                         span<std::uint8_t>(m3.data(), m3.size()), rp);
    CHECK(!c.has_value());
    CHECK(c.error() == quadnav::errc::not_converged);
    CHECK(m3[0] == 9);  // untouched on failure
  }

  TEST_CASE("bad input returns a status") {
    const stereo_camera cam = vo_test::euroc_like_camera();
    std::mt19937 rng(3);
    auto corrs = vo_test::make_correspondences(cam, Eigen::Isometry3d::Identity(), 20, 1.0, 0.0,
                                               rng, nullptr);
    std::vector<std::uint8_t> mask(corrs.size(), 1);
    span<const correspondence> cs(corrs.data(), corrs.size());
    CHECK(ransac_pose(cam, cs, span<std::uint8_t>(mask.data(), 3)).error() ==
          quadnav::errc::capacity_exceeded);
    stereo_camera bad = cam;
    bad.f = std::nan("");
    CHECK(ransac_pose(bad, cs, span<std::uint8_t>(mask.data(), mask.size())).error() ==
          quadnav::errc::invalid_argument);
    CHECK(ransac_pose(cam, cs.first(2), span<std::uint8_t>(mask.data(), mask.size())).error() ==
          quadnav::errc::not_converged);
    Eigen::Isometry3d nan_pose = Eigen::Isometry3d::Identity();
    nan_pose.translation().x() = std::nan("");
    CHECK(refine_pose(cam, nan_pose, cs, span<std::uint8_t>(mask.data(), mask.size())).error() ==
          quadnav::errc::invalid_argument);
    // Four points on a line through the camera centre: the rotation about it is free.
    std::vector<correspondence> line(4);
    for (int i = 0; i < 4; ++i) {
      line[static_cast<std::size_t>(i)].world = Eigen::Vector3d(0, 0, 2.0 + i);
      line[static_cast<std::size_t>(i)].u = cam.cx;
      line[static_cast<std::size_t>(i)].v = cam.cy;
      line[static_cast<std::size_t>(i)].ur = cam.cx - cam.bf() / (2.0 + i);
    }
    refine_params rp;
    rp.min_inliers = 3;
    auto r = refine_pose(cam, Eigen::Isometry3d::Identity(),
                         span<const correspondence>(line.data(), line.size()),
                         span<std::uint8_t>(mask.data(), 4), rp);
    CHECK(r.error() == quadnav::errc::not_positive_definite);
  }
}

TEST_SUITE("vo/refine") {
  TEST_CASE_TEMPLATE("covariance is consistent: NEES over seeds matches chi^2(6)", L,
                     std::integral_constant<int, 0>, std::integral_constant<int, 1>) {
    const robust_loss loss = L::value == 0 ? robust_loss::none : robust_loss::huber;
    const stereo_camera cam = vo_test::euroc_like_camera();
    const int runs = 300;
    double nees_sum = 0;
    int failed = 0;
    for (int s = 0; s < runs; ++s) {
      std::mt19937 rng(static_cast<std::uint32_t>(1000 + s));
      const Eigen::Isometry3d T = vo_test::random_pose(rng, 0.3, 1.0);
      auto corrs = vo_test::make_correspondences(cam, T, 60, 1.0, 0.0, rng, nullptr);
      // Start from a perturbed pose, as the tracker's prediction would be.
      Eigen::Matrix<double, 6, 1> d0;
      std::normal_distribution<double> g(0, 1);
      for (int k = 0; k < 6; ++k) d0(k) = g(rng) * (k < 3 ? 0.05 : 0.01);
      std::vector<std::uint8_t> mask(corrs.size(), 1);
      refine_params rp;
      rp.loss = loss;
      rp.outlier_rounds = 1;  // pure Gaussian noise: keep every correspondence
      auto r =
          refine_pose(cam, retract(T, d0), span<const correspondence>(corrs.data(), corrs.size()),
                      span<std::uint8_t>(mask.data(), mask.size()), rp);
      if (!r) {
        ++failed;
        continue;
      }
      const Eigen::Matrix<double, 6, 1> e = local_delta(r->cam_T_world, T);
      nees_sum += e.dot(r->covariance.ldlt().solve(e));
    }
    CHECK(failed == 0);
    const double nees = nees_sum / (runs - failed);
    // Mean of chi^2(6) over 300 runs: 6 +- 3 sqrt(12 / 300) = [5.4, 6.6]; Huber's down-weighting
    // of the few 95 %-tail residuals inflates it slightly, so allow a little more above.
    CHECK(nees > 5.2);
    CHECK(nees < 7.0);
    MESSAGE("mean NEES " << nees << " (loss " << L::value << ")");
  }

  TEST_CASE("map points with their own error: only the full residual covariance is consistent") {
    // The map points are triangulated from a noisy stereo "keyframe" (1 px, 0.3 m behind the
    // frame), so each carries the error triangulation_covariance() describes; the frame observes
    // them with 1 px noise (points closer than 4 m). Pixel-only H^-1 ignores the map error (NEES above chi^2(6)); the
    // sandwich covariance of the same solution and the fully weighted solve are consistent.
    const stereo_camera cam = vo_test::euroc_like_camera();
    const int runs = 300;
    const double max_depth = 4.0;  // first order holds here (disparity >= 12 px); beyond, the
    // 1/d of far points makes both full-covariance NEES means grow (measured 9.0 / 7.3 to 13 m)
    double nees[3] = {0, 0, 0}, max_pose_diff = 0;
    const map_point_noise modes[3] = {map_point_noise::ignore, map_point_noise::covariance,
                                      map_point_noise::weighted};
    for (int s = 0; s < runs; ++s) {
      std::mt19937 rng(static_cast<std::uint32_t>(5000 + s));
      const Eigen::Isometry3d T = vo_test::random_pose(rng, 0.3, 1.0);
      Eigen::Isometry3d kf_T_cam = Eigen::Isometry3d::Identity();
      kf_T_cam.translation() = Eigen::Vector3d(0.02, -0.01, 0.3);  // the keyframe 0.3 m behind
      const Eigen::Isometry3d kf_T_world = kf_T_cam * T;
      auto all = vo_test::make_correspondences(cam, T, 240, 1.0, 0.0, rng, nullptr);
      std::vector<correspondence> corrs;
      for (const correspondence& c : all)
        if ((T * c.world).z() < max_depth) corrs.push_back(c);
      std::normal_distribution<double> g(0, 1);
      for (correspondence& c : corrs) {
        const Eigen::Vector3d xk = kf_T_world * c.world;
        double u, v, ur;
        REQUIRE(project_stereo(cam, xk, u, v, ur));
        u += g(rng);
        v += g(rng);
        ur += g(rng);
        Eigen::Vector3d xn;
        if (!triangulate(cam, u, v, ur, xn)) xn = xk;  // (never at these depths)
        const Eigen::Matrix3d R = kf_T_world.linear().transpose();
        c.world = kf_T_world.inverse() * xn;
        c.world_cov = R * triangulation_covariance(cam, u, v, ur, 1.0) * R.transpose();
      }
      Eigen::Isometry3d poses[3];
      for (int m = 0; m < 3; ++m) {
        std::vector<std::uint8_t> mask(corrs.size(), 1);
        refine_params rp;
        rp.loss = robust_loss::none;
        rp.outlier_rounds = 1;
        rp.point_noise = modes[m];
        auto r = refine_pose(cam, T, span<const correspondence>(corrs.data(), corrs.size()),
                             span<std::uint8_t>(mask.data(), mask.size()), rp);
        REQUIRE(r.has_value());
        poses[m] = r->cam_T_world;
        const Eigen::Matrix<double, 6, 1> e = local_delta(r->cam_T_world, T);
        nees[m] += e.dot(r->covariance.ldlt().solve(e)) / runs;
      }
      max_pose_diff =
          std::max(max_pose_diff, (poses[0].matrix() - poses[1].matrix()).cwiseAbs().maxCoeff());
    }
    MESSAGE("mean NEES: pixel-only " << nees[0] << ", sandwich " << nees[1] << ", weighted "
                                     << nees[2]);
    CHECK(max_pose_diff == 0.0);  // the covariance mode leaves the solution bit-identical
    CHECK(nees[0] > 9.0);         // overconfident
    CHECK(nees[1] > 5.2);         // chi^2(6) over 300 runs: [5.4, 6.6] (3 sigma)
    CHECK(nees[1] < 7.0);
    CHECK(nees[2] > 5.2);
    CHECK(nees[2] < 7.0);
  }

  TEST_CASE("triangulation_covariance equals the stereo matcher's propagation") {
    const stereo_camera cam = vo_test::euroc_like_camera();
    // The same Jacobian as stereo_match.hpp's triangulate(), here checked against a central
    // finite difference of triangulate() itself.
    for (double d : {2.0, 15.0, 80.0}) {
      const double u = 500.0, v = 100.0, ur = u - d, sg = 1.7;
      const Eigen::Matrix3d C = triangulation_covariance(cam, u, v, ur, sg);
      Eigen::Matrix3d J;
      const double h = 1e-4;
      for (int k = 0; k < 3; ++k) {
        double a[3] = {u, v, ur}, b[3] = {u, v, ur};
        a[k] += h;
        b[k] -= h;
        Eigen::Vector3d xa, xb;
        REQUIRE(triangulate(cam, a[0], a[1], a[2], xa));
        REQUIRE(triangulate(cam, b[0], b[1], b[2], xb));
        J.col(k) = (xa - xb) / (2 * h);
      }
      const Eigen::Matrix3d ref = sg * sg * J * J.transpose();
      CHECK((C - ref).cwiseAbs().maxCoeff() < 1e-6 * ref.cwiseAbs().maxCoeff());
    }
  }

  TEST_CASE("robust losses resist gross outliers that plain least squares does not") {
    const stereo_camera cam = vo_test::euroc_like_camera();
    std::mt19937 rng(42);
    const Eigen::Isometry3d T = vo_test::random_pose(rng, 0.2, 0.5);
    auto corrs = vo_test::make_correspondences(cam, T, 120, 1.0, 0.0, rng, nullptr);
    for (std::size_t i = 0; i < 12; ++i) corrs[i].u += 40.0;  // 10 % gross outliers
    double err[3] = {0, 0, 0};
    int li = 0;
    for (robust_loss loss : {robust_loss::none, robust_loss::huber, robust_loss::cauchy}) {
      std::vector<std::uint8_t> mask(corrs.size(), 1);
      refine_params rp;
      rp.loss = loss;
      rp.outlier_rounds = 1;
      auto r = refine_pose(cam, T, span<const correspondence>(corrs.data(), corrs.size()),
                           span<std::uint8_t>(mask.data(), mask.size()), rp);
      REQUIRE(r.has_value());
      const double pos = vo_test::position_error(r->cam_T_world, T);
      err[li++] = pos;
      // With outlier rounds, the 12 corrupted ones are flagged.
      rp.outlier_rounds = 4;
      std::fill(mask.begin(), mask.end(), std::uint8_t{1});
      auto r2 = refine_pose(cam, T, span<const correspondence>(corrs.data(), corrs.size()),
                            span<std::uint8_t>(mask.data(), mask.size()), rp);
      REQUIRE(r2.has_value());
      if (loss != robust_loss::none) {
        int flagged = 0;
        for (std::size_t i = 0; i < 12; ++i) flagged += 1 - mask[i];
        CHECK(flagged == 12);
      }
    }
    MESSAGE("position error: least squares " << err[0] << ", Huber " << err[1] << ", Cauchy "
                                             << err[2]);
    CHECK(err[1] < 0.5 * err[0]);
    CHECK(err[2] < 0.25 * err[0]);
  }

  TEST_CASE("solver and refinement never touch the heap") {
    const stereo_camera cam = vo_test::euroc_like_camera();
    std::mt19937 rng(9);
    const Eigen::Isometry3d T = vo_test::random_pose(rng, 0.3, 0.5);
    auto corrs = vo_test::make_correspondences(cam, T, 300, 1.0, 0.3, rng, nullptr);
    std::vector<std::uint8_t> mask(corrs.size(), 0);
    span<const correspondence> cs(corrs.data(), corrs.size());
    span<std::uint8_t> ms(mask.data(), mask.size());
    quadnav_test::alloc_counter a;
    auto r = ransac_pose(cam, cs, ms);
    REQUIRE(r.has_value());
    auto f = refine_pose(cam, r->cam_T_world, cs, ms);
    REQUIRE(f.has_value());
    CHECK(a.count() == 0);
  }
}
