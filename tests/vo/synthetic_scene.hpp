// Synthetic stereo scenes for the VO tests: random world points, a rectified stereo camera,
// noisy observations and outliers, all from a seeded std::mt19937 (set-up code: allocates).
#pragma once

#include <cmath>
#include <cstdint>
#include <random>
#include <vector>

#include <Eigen/Core>
#include <Eigen/Geometry>

#include "quadnav/vo/pose_solver.hpp"
#include "quadnav/vo/types.hpp"

namespace vo_test {

/// EuRoC-like rectified pair: 752x480, f = 435 px, 11 cm baseline.
inline quadnav::vo::stereo_camera euroc_like_camera() {
  quadnav::vo::stereo_camera c;
  c.f = 435.0;
  c.cx = 367.0;
  c.cy = 252.0;
  c.baseline = 0.11;
  c.width = 752;
  c.height = 480;
  c.sigma_px = 1.0;
  c.scale_factor = 1.2;
  return c;
}

inline Eigen::Isometry3d random_pose(std::mt19937& rng, double rot, double trans) {
  std::normal_distribution<double> g(0.0, 1.0);
  Eigen::Isometry3d T = Eigen::Isometry3d::Identity();
  T.linear() = quadnav::vo::so3_exp(Eigen::Vector3d(g(rng), g(rng), g(rng)) * rot);
  T.translation() = Eigen::Vector3d(g(rng), g(rng), g(rng)) * trans;
  return T;
}

/// Correspondences of `n` points seen by cam_T_world with pixel noise `sigma` and a fraction
/// `outlier_fraction` replaced by random observations. `is_outlier` receives the truth.
inline std::vector<quadnav::vo::correspondence> make_correspondences(
    const quadnav::vo::stereo_camera& cam, const Eigen::Isometry3d& cam_T_world, int n,
    double sigma, double outlier_fraction, std::mt19937& rng, std::vector<bool>* is_outlier) {
  std::uniform_real_distribution<double> uu(20.0, cam.width - 20.0), vv(20.0, cam.height - 20.0),
      zz(1.5, 12.0), unit(0.0, 1.0);
  std::normal_distribution<double> noise(0.0, sigma);
  std::vector<quadnav::vo::correspondence> out;
  const Eigen::Isometry3d world_T_cam = cam_T_world.inverse();
  for (int i = 0; i < n; ++i) {
    // A point inside the view: pick pixel and depth, unproject.
    const double u = uu(rng), v = vv(rng), z = zz(rng);
    const Eigen::Vector3d xc((u - cam.cx) * z / cam.f, (v - cam.cy) * z / cam.f, z);
    quadnav::vo::correspondence c;
    c.world = world_T_cam * xc;
    c.sigma = sigma > 0 ? sigma : 1.0;
    double pu = 0, pv = 0, pur = 0;
    quadnav::vo::project_stereo(cam, xc, pu, pv, pur);
    c.u = pu + noise(rng);
    c.v = pv + noise(rng);
    c.ur = pur + noise(rng);
    const bool outlier = unit(rng) < outlier_fraction;
    if (outlier) {
      c.u = uu(rng);
      c.v = vv(rng);
      c.ur = c.u - 2.0 - 60.0 * unit(rng);
    }
    if (!quadnav::vo::triangulate(cam, c.u, c.v, c.ur, c.cam)) c.ur = -1;
    out.push_back(c);
    if (is_outlier) is_outlier->push_back(outlier);
  }
  return out;
}

inline double rotation_error_deg(const Eigen::Isometry3d& a, const Eigen::Isometry3d& b) {
  return quadnav::vo::so3_log(a.linear() * b.linear().transpose()).norm() * 180.0 / M_PI;
}
inline double position_error(const Eigen::Isometry3d& cam_T_world_a,
                             const Eigen::Isometry3d& cam_T_world_b) {
  return (cam_T_world_a.inverse().translation() - cam_T_world_b.inverse().translation()).norm();
}

}  // namespace vo_test
