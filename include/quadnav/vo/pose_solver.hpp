/// @file
/// Minimal pose solver inside RANSAC: 3-point absolute orientation on stereo-triangulated points.
///
/// With a rectified stereo pair each current feature has its own 3D position x_c in the camera,
/// so three world/camera pairs (x_w, x_c) determine cam_T_world in closed form: the least-squares
/// rigid transform of Horn (JOSA A 4(4), 1987) in the SVD form of Arun, Huang and Blostein (PAMI
/// 9(5), 1987) with Umeyama's reflection correction (PAMI 13(4), 1991, eq. 39-40), here with
/// fixed-size 3x3 Eigen types. A hypothesis is scored by the stereo reprojection error of every
/// correspondence (u, v, u_r against the projection of R x_w + t), so that the far points whose
/// triangulated depth is poor still vote with their image positions: a point is an inlier when
/// its chi^2 = |r|^2 / sigma^2 is under 7.815 (3 dof, 95 %), or 5.991 for left-only features
/// (2 dof), ORB-SLAM's thresholds (Mur-Artal and Tardos, T-RO 2017).
///
/// RANSAC (Fischler and Bolles, 1981) runs at most `max_iterations` samples drawn with a seeded
/// SplitMix64 generator (reproducible on every platform), stopping early when the standard
/// bound log(1 - p) / log(1 - w^3) on the needed samples is reached. No allocation: the caller
/// passes the inlier mask's storage.
#pragma once

#include <cmath>
#include <cstddef>
#include <cstdint>

#include <Eigen/Cholesky>
#include <Eigen/Core>
#include <Eigen/Geometry>
#include <Eigen/SVD>

#include "quadnav/core/span.hpp"
#include "quadnav/core/status.hpp"
#include "quadnav/vo/types.hpp"

namespace quadnav::vo {

/// Chi-square 95 % thresholds used for stereo (3 dof) and left-only (2 dof) residuals.
inline constexpr double chi2_stereo = 7.815;
inline constexpr double chi2_mono = 5.991;

namespace detail {

/// SplitMix64 (Steele, Lea and Flood, OOPSLA 2014): tiny, seeded, the same on every platform.
class splitmix64 {
 public:
  explicit splitmix64(std::uint64_t seed) noexcept : s_(seed) {}
  std::uint64_t next() noexcept {
    std::uint64_t z = (s_ += 0x9E3779B97F4A7C15ull);
    z = (z ^ (z >> 30)) * 0xBF58476D1CE4E5B9ull;
    z = (z ^ (z >> 27)) * 0x94D049BB133111EBull;
    return z ^ (z >> 31);
  }
  /// Uniform in [0, n) (n > 0), by Lemire's multiply-shift (bias below 2^-32 for our n).
  std::size_t below(std::size_t n) noexcept {
    return static_cast<std::size_t>((next() >> 32) * static_cast<std::uint64_t>(n) >> 32);
  }

 private:
  std::uint64_t s_;
};

}  // namespace detail

/// Projects a camera-frame point into the rectified pair; false when it is behind the camera.
inline bool project_stereo(const stereo_camera& cam, const Eigen::Vector3d& x, double& u, double& v,
                           double& ur) noexcept {
  if (!(x.z() > 1e-6)) return false;
  const double iz = 1.0 / x.z();
  u = cam.f * x.x() * iz + cam.cx;
  v = cam.f * x.y() * iz + cam.cy;
  ur = u - cam.bf() * iz;
  return true;
}

/// chi^2 of one correspondence under cam_T_world (infinity when behind the camera).
inline double reprojection_chi2(const stereo_camera& cam, const Eigen::Isometry3d& cam_T_world,
                                const correspondence& c) noexcept {
  const Eigen::Vector3d x = cam_T_world * c.world;
  double u, v, ur;
  if (!project_stereo(cam, x, u, v, ur)) return HUGE_VAL;
  double e = (u - c.u) * (u - c.u) + (v - c.v) * (v - c.v);
  if (c.ur >= 0) e += (ur - c.ur) * (ur - c.ur);
  return e / (c.sigma * c.sigma);
}

/// The chi^2 inlier threshold of a correspondence (stereo or left-only).
inline double chi2_threshold(const correspondence& c) noexcept {
  return c.ur >= 0 ? chi2_stereo : chi2_mono;
}

namespace detail {

/// Accumulates H and b for one correspondence; false when the point is behind the camera.
inline bool accumulate(const stereo_camera& cam, const Eigen::Isometry3d& T,
                       const correspondence& c, double weight, Eigen::Matrix<double, 6, 6>& H,
                       Eigen::Matrix<double, 6, 1>& b, double& chi2) noexcept {
  const Eigen::Vector3d x = T * c.world;
  double u, v, ur;
  if (!project_stereo(cam, x, u, v, ur)) return false;
  const double iz = 1.0 / x.z(), iz2 = iz * iz;
  Eigen::Matrix<double, 3, 3> Jp;  // d(u, v, ur) / dx
  Jp << cam.f * iz, 0, -cam.f * x.x() * iz2, 0, cam.f * iz, -cam.f * x.y() * iz2, cam.f * iz, 0,
      -cam.f * (x.x() - cam.baseline) * iz2;
  Eigen::Matrix<double, 3, 6> Jx;  // dx / d(v, w)
  Jx.leftCols<3>().setIdentity();
  Jx.rightCols<3>() << 0, x.z(), -x.y(), -x.z(), 0, x.x(), x.y(), -x.x(), 0;
  const Eigen::Matrix<double, 3, 6> J = Jp * Jx;
  Eigen::Vector3d r(u - c.u, v - c.v, ur - c.ur);
  const double info = weight / (c.sigma * c.sigma);
  const int rows = c.ur >= 0 ? 3 : 2;
  if (rows == 2) r.z() = 0;
  chi2 = r.squaredNorm() / (c.sigma * c.sigma);
  for (int i = 0; i < rows; ++i) {
    H.noalias() += info * J.row(i).transpose() * J.row(i);
    b.noalias() += info * J.row(i).transpose() * r(i);
  }
  return true;
}

/// A few Gauss-Newton steps on the stereo reprojection of `k` correspondences (the RANSAC
/// sample: 3 stereo points give 9 residuals for 6 unknowns), polishing the closed-form pose
/// whose triangulated depths are far noisier than the image positions. False if it diverges.
inline bool polish(const stereo_camera& cam, const correspondence* const* cs, int k, int steps,
                   Eigen::Isometry3d& T) noexcept {
  for (int s = 0; s < steps; ++s) {
    Eigen::Matrix<double, 6, 6> H = Eigen::Matrix<double, 6, 6>::Zero();
    Eigen::Matrix<double, 6, 1> b = Eigen::Matrix<double, 6, 1>::Zero();
    for (int i = 0; i < k; ++i) {
      double chi2 = 0;
      if (!accumulate(cam, T, *cs[i], 1.0, H, b, chi2)) return false;
    }
    H.diagonal().array() += 1e-9 * (H.diagonal().maxCoeff() + 1.0);  // damp the weak direction
    const Eigen::LDLT<Eigen::Matrix<double, 6, 6>> ldlt(H);
    if (ldlt.info() != Eigen::Success) return false;
    const Eigen::Matrix<double, 6, 1> delta = -ldlt.solve(b);
    if (!delta.allFinite() || delta.tail<3>().norm() > 0.5) return false;
    T = retract(T, delta);
  }
  return true;
}

}  // namespace detail

/// Closed-form rigid transform cam_T_world minimising sum |x_c - (R x_w + t)|^2 over `n`
/// point pairs (n >= 3, not collinear). Returns `invalid_argument` for degenerate input
/// (collinear or coincident points), leaving `out` unchanged. No allocation.
/// `weights` (n positive entries, or null for equal weights) weight each pair's squared error.
inline status absolute_orientation(const Eigen::Vector3d* world, const Eigen::Vector3d* cam,
                                   std::size_t n, Eigen::Isometry3d& out,
                                   const double* weights = nullptr) noexcept {
  if (n < 3) return status(errc::invalid_argument, "absolute_orientation needs 3 points");
  Eigen::Vector3d mw = Eigen::Vector3d::Zero(), mc = Eigen::Vector3d::Zero();
  double wsum = 0;
  for (std::size_t i = 0; i < n; ++i) {
    const double w = weights ? weights[i] : 1.0;
    mw += w * world[i];
    mc += w * cam[i];
    wsum += w;
  }
  if (!(wsum > 0)) return status(errc::invalid_argument, "absolute_orientation: zero weights");
  mw /= wsum;
  mc /= wsum;
  Eigen::Matrix3d H = Eigen::Matrix3d::Zero();  // cross-covariance sum w (x_c - mc)(x_w - mw)^T
  double spread = 0;
  for (std::size_t i = 0; i < n; ++i) {
    const double w = weights ? weights[i] : 1.0;
    H += w * (cam[i] - mc) * (world[i] - mw).transpose();
    spread += (world[i] - mw).squaredNorm();
  }
  if (!H.allFinite() || !(spread > 1e-12))
    return status(errc::invalid_argument, "absolute_orientation: coincident or non-finite points");
  const Eigen::JacobiSVD<Eigen::Matrix3d> svd(H, Eigen::ComputeFullU | Eigen::ComputeFullV);
  const Eigen::Vector3d s = svd.singularValues();
  // Collinear points leave the second singular value at zero: the rotation about the line is free.
  if (!(s(1) > 1e-9 * s(0)) || !(s(0) > 0))
    return status(errc::invalid_argument, "absolute_orientation: collinear points");
  Eigen::Matrix3d D = Eigen::Matrix3d::Identity();
  if ((svd.matrixU() * svd.matrixV().transpose()).determinant() < 0) D(2, 2) = -1;
  const Eigen::Matrix3d R = svd.matrixU() * D * svd.matrixV().transpose();
  out = Eigen::Isometry3d::Identity();
  out.linear() = R;
  out.translation() = mc - R * mw;
  return status::success();
}

/// RANSAC settings.
struct ransac_params {
  int max_iterations = 200;  ///< the fixed sample budget
  double confidence =
      0.999;  ///< early stop once this probability of an all-inlier sample is reached
  std::size_t min_inliers = 10;  ///< fewer inliers than this for the best hypothesis is a failure
  std::uint64_t seed = 0x5eedu;  ///< RNG seed: same seed, same input -> same result
};

/// The outcome of ransac_pose.
struct ransac_result {
  Eigen::Isometry3d cam_T_world = Eigen::Isometry3d::Identity();
  std::size_t inliers = 0;
  int iterations = 0;  ///< samples drawn
};

/// Estimates cam_T_world from correspondences with outliers: hypotheses from three stereo
/// correspondences (those with ur >= 0 and a finite `cam` point), scored by reprojection
/// chi^2 of all of them; then the best hypothesis is re-estimated from the 3D pairs of its
/// inliers and re-scored (kept only if not worse). `inlier_mask` must hold corrs.size()
/// entries; it receives 1 for inliers of the returned pose.
/// Errors: `invalid_argument` for a bad camera or parameters, `capacity_exceeded` for a short
/// mask, `not_converged` when fewer than 3 stereo correspondences exist or no hypothesis reaches
/// `min_inliers` (outputs unchanged on error). No allocation.
inline expected<ransac_result> ransac_pose(const stereo_camera& cam,
                                           span<const correspondence> corrs,
                                           span<std::uint8_t> inlier_mask,
                                           const ransac_params& p = {}) noexcept {
  QUADNAV_TRY(cam.validate());
  if (p.max_iterations <= 0 || !(p.confidence > 0 && p.confidence < 1))
    return status(errc::invalid_argument, "ransac_pose: bad iteration budget or confidence");
  if (inlier_mask.size() < corrs.size())
    return status(errc::capacity_exceeded,
                  "ransac_pose: the inlier mask is shorter than the input");
  const std::size_t n = corrs.size();
  auto usable = [](const correspondence& c) {
    return c.ur >= 0 && c.cam.allFinite() && c.world.allFinite() && c.cam.z() > 0;
  };
  std::size_t n_stereo = 0;
  for (const correspondence& c : corrs)
    if (usable(c)) ++n_stereo;
  if (n_stereo < 3) return status(errc::not_converged, "ransac_pose: fewer than 3 stereo points");

  detail::splitmix64 rng(p.seed);
  // Depth noise of a stereo point: sigma_z = z^2 sigma / (f b).
  auto sigma_z = [&](const correspondence& c) {
    return c.cam.z() * c.cam.z() * c.sigma / cam.bf();
  };
  auto depth_weight = [&](const correspondence& c) {
    const double s = sigma_z(c) + 1e-3;
    return 1.0 / (s * s);
  };
  // Samples favour well-triangulated points (depth under 40 baselines, ORB-SLAM's "close"
  // points): a far point is accepted with probability 1/4. Bounded rejection sampling.
  const double near_z = 40.0 * cam.baseline;
  auto pick_stereo = [&]() -> std::size_t {
    for (int tries = 0; tries < 64; ++tries) {
      const std::size_t i = rng.below(n);
      if (!usable(corrs[i])) continue;
      if (corrs[i].cam.z() < near_z || (rng.next() & 3u) == 0) return i;
    }
    for (std::size_t i = 0; i < n; ++i)
      if (usable(corrs[i])) return i;
    return 0;
  };
  auto count_inliers = [&](const Eigen::Isometry3d& T) {
    std::size_t k = 0;
    for (const correspondence& c : corrs)
      if (reprojection_chi2(cam, T, c) < chi2_threshold(c)) ++k;
    return k;
  };

  ransac_result best;
  bool have = false;
  int needed = p.max_iterations;
  int it = 0;
  for (; it < p.max_iterations && it < needed; ++it) {
    const std::size_t a = pick_stereo();
    std::size_t b = pick_stereo(), c = pick_stereo();
    if (a == b || a == c || b == c) continue;
    const std::size_t idx[3] = {a, b, c};
    Eigen::Vector3d w3[3], c3[3];
    double wt[3], sz[3];
    for (int i = 0; i < 3; ++i) {
      w3[i] = corrs[idx[i]].world;
      c3[i] = corrs[idx[i]].cam;
      wt[i] = depth_weight(corrs[idx[i]]);
      sz[i] = sigma_z(corrs[idx[i]]);
    }
    // A cheap rigidity check: a rigid motion keeps the pairwise distances (within 3 sigma of
    // the two depths' noise, plus 2 cm for the map point's own error).
    bool rigid = true;
    for (int i = 0; i < 3 && rigid; ++i) {
      const int j = (i + 1) % 3;
      const double dw = (w3[i] - w3[j]).norm(), dc = (c3[i] - c3[j]).norm();
      rigid = std::abs(dw - dc) < 3.0 * (sz[i] + sz[j]) + 0.02;
    }
    if (!rigid) continue;
    Eigen::Isometry3d T;
    if (!absolute_orientation(w3, c3, 3, T, wt).ok()) continue;
    const correspondence* sample[3] = {&corrs[a], &corrs[b], &corrs[c]};
    if (!detail::polish(cam, sample, 3, 3, T)) continue;
    const std::size_t k = count_inliers(T);
    if (!have || k > best.inliers) {
      have = true;
      best.cam_T_world = T;
      best.inliers = k;
      const double w = static_cast<double>(k) / static_cast<double>(n);
      const double denom = std::log(1.0 - w * w * w);
      if (denom < 0) {
        const double m = std::ceil(std::log(1.0 - p.confidence) / denom);
        needed = m < static_cast<double>(p.max_iterations) ? static_cast<int>(m) : p.max_iterations;
      }
    }
  }
  if (!have || best.inliers < p.min_inliers || best.inliers < 3)
    return status(errc::not_converged, "ransac_pose: no hypothesis with enough inliers");

  // Local optimisation (Chum, Matas and Kittler, DAGM 2003): Gauss-Newton on the stereo
  // reprojection of the current inliers, re-scored; repeated while it gains inliers.
  for (int round = 0; round < 3; ++round) {
    Eigen::Isometry3d T = best.cam_T_world;
    const Eigen::Isometry3d T0 = T;
    bool ok = true;
    for (int s = 0; s < 3 && ok; ++s) {
      Eigen::Matrix<double, 6, 6> H = Eigen::Matrix<double, 6, 6>::Zero();
      Eigen::Matrix<double, 6, 1> b = Eigen::Matrix<double, 6, 1>::Zero();
      for (const correspondence& c : corrs) {
        if (reprojection_chi2(cam, T0, c) >= chi2_threshold(c)) continue;
        double chi2 = 0;
        detail::accumulate(cam, T, c, 1.0, H, b, chi2);
      }
      const Eigen::LDLT<Eigen::Matrix<double, 6, 6>> ldlt(H);
      ok = ldlt.info() == Eigen::Success && ldlt.isPositive();
      if (!ok) break;
      const Eigen::Matrix<double, 6, 1> delta = -ldlt.solve(b);
      ok = delta.allFinite();
      if (ok) T = retract(T, delta);
    }
    if (!ok) break;
    const std::size_t k = count_inliers(T);
    if (k <= best.inliers) break;
    best.cam_T_world = T;
    best.inliers = k;
  }
  best.iterations = it;
  for (std::size_t i = 0; i < n; ++i)
    inlier_mask[i] = reprojection_chi2(cam, best.cam_T_world, corrs[i]) < chi2_threshold(corrs[i])
                         ? std::uint8_t{1}
                         : std::uint8_t{0};
  return best;
}

}  // namespace quadnav::vo
