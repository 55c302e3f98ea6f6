/// @file
/// Pose-only Gauss-Newton refinement with a robust loss and the 6x6 pose covariance.
///
/// Minimises sum_i rho(chi^2_i) over cam_T_world, chi^2_i = |r_i|^2 / sigma_i^2 with the
/// stereo reprojection residual r_i = (u - u_i, v - v_i, u_r - u_r,i) (left-only features drop
/// the third row), as ORB-SLAM's pose optimisation does (Mur-Artal and Tardos, T-RO 2017,
/// section V-B), but with a hand-written Gauss-Newton on fixed-size Eigen types instead of g2o.
/// The robust loss is applied by iteratively reweighted least squares: Huber's weight
/// w = min(1, k / sqrt(chi^2)) or Cauchy's w = 1 / (1 + chi^2 / k^2), k^2 = the chi^2 threshold
/// (Triggs et al., "Bundle adjustment - a modern synthesis", 2000, section 3.3 and 4.3;
/// Hartley and Zisserman 2004, A6.8). As ORB-SLAM does, correspondences above the threshold
/// after an iteration are excluded from the next (and reported as outliers) and re-tested at
/// the end.
///
/// Jacobian of the projection for x = (x, y, z) = R x_w + t (types.hpp's perturbation
/// x' = x + v + w x x, so dx/d(v, w) = [I, -[x]_x]):
///   du/dx = (f/z, 0, -f x/z^2), dv/dx = (0, f/z, -f y/z^2), du_r/dx = (f/z, 0, -f (x - b)/z^2).
/// The covariance is the inverse of the Gauss-Newton normal matrix H = sum w J^T J / sigma^2
/// at the solution over the inliers (the Cramer-Rao bound for Gaussian pixel noise of the given
/// sigmas), Hartley and Zisserman 2004, eq. 5.9 / A6.2. It is the covariance of the
/// perturbation delta = (v, w) of types.hpp: the camera-frame translation and rotation error of
/// world_T_cam.
///
/// Map-point error (`refine_params::point_noise`). The world points are themselves stereo
/// triangulations with covariance Sigma_X (`correspondence::world_cov`), so the residual's full
/// covariance is S = sigma^2 I + G Sigma_X G^T with G = d(u, v, u_r)/d x_w = Jp R (a 3x3, or its
/// 2x2 block for a left-only residual). `covariance` (default) keeps the pixel-weighted solution
/// of ORB-SLAM and reports the covariance of that estimator under S, the sandwich
/// H^-1 (sum J^T W S W J) H^-1 with W = I / sigma^2 (e.g. Bar-Shalom, Li and Kirubarajan 2001,
/// section 3.4 on mismatched weights), over the correspondences the last solve used;
/// `weighted` weights every residual by S^-1 (and classifies outliers by r^T S^-1 r), so the
/// covariance is (sum J^T S^-1 J)^-1; `ignore` is the pixel-only H^-1. First order: far points
/// (disparity of a few pixels) make both full forms conservative/optimistic by up to ~50 %
/// (tests/vo/test_pose_solver.cpp). The creating keyframe's pose error, shared by all its
/// points, is not modelled (docs/vo.md). No allocation.
#pragma once

#include <cmath>
#include <cstddef>
#include <cstdint>

#include <Eigen/Cholesky>
#include <Eigen/Core>
#include <Eigen/Geometry>

#include "quadnav/core/span.hpp"
#include "quadnav/core/status.hpp"
#include "quadnav/vo/pose_solver.hpp"
#include "quadnav/vo/types.hpp"

namespace quadnav::vo {

/// The robust loss of the refinement.
enum class robust_loss : std::uint8_t { none, huber, cauchy };

/// How the map points' own triangulation error (`correspondence::world_cov`) enters.
enum class map_point_noise : std::uint8_t {
  ignore,  ///< pixel noise only: the solution and H^-1 of ORB-SLAM's pose optimisation
  covariance,  ///< the same solution; the reported covariance is the sandwich of the full residual covariance
  weighted,  ///< each residual weighted by the inverse of its full covariance (changes the solution)
};

constexpr const char* to_string(map_point_noise m) noexcept {
  return m == map_point_noise::ignore       ? "ignore"
         : m == map_point_noise::covariance ? "covariance"
                                            : "weighted";
}

/// Refinement settings.
struct refine_params {
  robust_loss loss = robust_loss::huber;
  int max_iterations = 10;      ///< Gauss-Newton iterations
  int outlier_rounds = 4;       ///< re-classification rounds (ORB-SLAM runs 4)
  double min_step = 1e-9;       ///< stop when |delta| falls below this
  std::size_t min_inliers = 6;  ///< fewer inliers at the end is a failure
  map_point_noise point_noise = map_point_noise::covariance;  ///< see map_point_noise
};

/// The outcome of refine_pose.
struct refine_result {
  Eigen::Isometry3d cam_T_world = Eigen::Isometry3d::Identity();
  Eigen::Matrix<double, 6, 6> covariance = Eigen::Matrix<double, 6, 6>::Identity();  ///< of (v, w)
  std::size_t inliers = 0;
  double chi2 = 0;  ///< sum of inlier chi^2 at the solution
  int iterations = 0;
};

namespace detail {

/// The stereo residual r = (u, v, u_r) - observation of one correspondence under T, its
/// Jacobian J = dr/d delta (3x6, types.hpp's perturbation) and G = dr/d x_w (3x3, the world
/// point). `rows` is 3 for a stereo observation, 2 for a left-only one (the third rows are then
/// zero). False when the point is behind the camera.
inline bool residual(const stereo_camera& cam, const Eigen::Isometry3d& T, const correspondence& c,
                     Eigen::Vector3d& r, Eigen::Matrix<double, 3, 6>& J, Eigen::Matrix3d& G,
                     int& rows) noexcept {
  const Eigen::Vector3d x = T * c.world;
  double u, v, ur;
  if (!project_stereo(cam, x, u, v, ur)) return false;
  const double iz = 1.0 / x.z(), iz2 = iz * iz;
  Eigen::Matrix3d Jp;  // d(u, v, ur) / dx
  Jp << cam.f * iz, 0, -cam.f * x.x() * iz2, 0, cam.f * iz, -cam.f * x.y() * iz2, cam.f * iz, 0,
      -cam.f * (x.x() - cam.baseline) * iz2;
  Eigen::Matrix<double, 3, 6> Jx;  // dx / d(v, w)
  Jx.leftCols<3>().setIdentity();
  Jx.rightCols<3>() << 0, x.z(), -x.y(), -x.z(), 0, x.x(), x.y(), -x.x(), 0;
  J.noalias() = Jp * Jx;
  G.noalias() = Jp * T.linear();
  r = Eigen::Vector3d(u - c.u, v - c.v, ur - c.ur);
  rows = c.ur >= 0 ? 3 : 2;
  if (rows == 2) {
    r.z() = 0;
    J.row(2).setZero();
    G.row(2).setZero();
  }
  return true;
}

/// The full covariance of one residual: sigma^2 I (the observation) + G Sigma_X G^T (the map
/// point), restricted to its rows (a left-only residual gets a unit third diagonal entry so that
/// the 3x3 stays invertible; its third row of J is zero, so that entry never contributes).
inline Eigen::Matrix3d residual_covariance(const correspondence& c, const Eigen::Matrix3d& G,
                                           int rows) noexcept {
  Eigen::Matrix3d S = G * c.world_cov * G.transpose();
  S.diagonal().array() += c.sigma * c.sigma;
  if (rows == 2) {
    S.row(2).setZero();
    S.col(2).setZero();
    S(2, 2) = 1.0;
  }
  return S;
}

/// Accumulates H += w J^T S^-1 J and b += w J^T S^-1 r for one correspondence with its full
/// residual covariance S (map_point_noise::weighted). False when behind the camera.
inline bool accumulate_full(const stereo_camera& cam, const Eigen::Isometry3d& T,
                            const correspondence& c, double weight, Eigen::Matrix<double, 6, 6>& H,
                            Eigen::Matrix<double, 6, 1>& b) noexcept {
  Eigen::Vector3d r;
  Eigen::Matrix<double, 3, 6> J;
  Eigen::Matrix3d G;
  int rows = 0;
  if (!residual(cam, T, c, r, J, G, rows)) return false;
  const Eigen::Matrix3d S = residual_covariance(c, G, rows);
  const Eigen::LLT<Eigen::Matrix3d> llt(S);
  if (llt.info() != Eigen::Success) return false;
  const Eigen::Matrix<double, 3, 6> SJ = llt.solve(J);
  H.noalias() += weight * J.transpose() * SJ;
  b.noalias() += weight * SJ.transpose() * r;
  return true;
}

inline double robust_weight(robust_loss loss, double chi2, double k2) noexcept {
  switch (loss) {
    case robust_loss::none:
      return 1.0;
    case robust_loss::huber:
      return chi2 <= k2 ? 1.0 : std::sqrt(k2 / chi2);
    case robust_loss::cauchy:
      return 1.0 / (1.0 + chi2 / k2);
  }
  return 1.0;
}

}  // namespace detail

/// chi^2 of one correspondence: |r|^2 / sigma^2 (reprojection_chi2), or r^T S^-1 r with the full
/// residual covariance S under map_point_noise::weighted (infinity when behind the camera).
inline double chi2_of(const stereo_camera& cam, const Eigen::Isometry3d& T, const correspondence& c,
                      map_point_noise mode) noexcept {
  if (mode != map_point_noise::weighted) return reprojection_chi2(cam, T, c);
  Eigen::Vector3d r;
  Eigen::Matrix<double, 3, 6> J;
  Eigen::Matrix3d G;
  int rows = 0;
  if (!detail::residual(cam, T, c, r, J, G, rows)) return HUGE_VAL;
  const Eigen::LLT<Eigen::Matrix3d> llt(detail::residual_covariance(c, G, rows));
  if (llt.info() != Eigen::Success) return HUGE_VAL;
  return r.dot(llt.solve(r));
}

/// Refines cam_T_world (the initial guess `init`, e.g. from ransac_pose) over `corrs`.
/// `inlier_mask` (corrs.size() entries) is input and output: entries 0 on input are ignored in
/// the first round (pass all 1 to use every correspondence); on success it holds the final
/// inliers (chi^2 below the threshold at the solution).
/// Errors: `invalid_argument` (bad camera, non-finite guess), `capacity_exceeded` (short mask),
/// `not_converged` (fewer than min_inliers inliers), `not_positive_definite` (a degenerate
/// geometry: the normal matrix is singular). On error nothing is written. No allocation.
inline expected<refine_result> refine_pose(const stereo_camera& cam, const Eigen::Isometry3d& init,
                                           span<const correspondence> corrs,
                                           span<std::uint8_t> inlier_mask,
                                           const refine_params& p = {}) noexcept {
  QUADNAV_TRY(cam.validate());
  if (!init.matrix().allFinite())
    return status(errc::invalid_argument, "refine_pose: the initial pose is not finite");
  if (inlier_mask.size() < corrs.size())
    return status(errc::capacity_exceeded,
                  "refine_pose: the inlier mask is shorter than the input");
  if (p.max_iterations <= 0 || p.outlier_rounds <= 0)
    return status(errc::invalid_argument, "refine_pose: bad iteration counts");
  const std::size_t n = corrs.size();
  // Work on the caller's mask only at the end: keep a running "active" bit in bit 1.
  for (std::size_t i = 0; i < n; ++i)
    inlier_mask[i] =
        static_cast<std::uint8_t>((inlier_mask[i] & 1u) | ((inlier_mask[i] & 1u) << 1));

  Eigen::Isometry3d T = init;
  int total_it = 0;
  for (int round = 0; round < p.outlier_rounds; ++round) {
    for (int it = 0; it < p.max_iterations; ++it) {
      Eigen::Matrix<double, 6, 6> H = Eigen::Matrix<double, 6, 6>::Zero();
      Eigen::Matrix<double, 6, 1> b = Eigen::Matrix<double, 6, 1>::Zero();
      std::size_t used = 0;
      for (std::size_t i = 0; i < n; ++i) {
        if ((inlier_mask[i] & 2u) == 0) continue;
        const correspondence& c = corrs[i];
        const double k2 = chi2_threshold(c);
        const double chi2_now = chi2_of(cam, T, c, p.point_noise);
        if (!std::isfinite(chi2_now)) continue;
        const double w = detail::robust_weight(p.loss, chi2_now, k2);
        double chi2 = 0;
        if (p.point_noise == map_point_noise::weighted
                ? detail::accumulate_full(cam, T, c, w, H, b)
                : detail::accumulate(cam, T, c, w, H, b, chi2))
          ++used;
      }
      ++total_it;
      if (used < 3) break;
      const Eigen::LDLT<Eigen::Matrix<double, 6, 6>> ldlt(H);
      if (ldlt.info() != Eigen::Success || !ldlt.isPositive()) break;
      const Eigen::Matrix<double, 6, 1> delta = -ldlt.solve(b);
      if (!delta.allFinite()) break;
      T = retract(T, delta);
      if (delta.norm() < p.min_step) break;
    }
    // Re-classify: correspondences above the threshold leave the next round. Bit 2 keeps
    // "used by this round's solve" (the set the covariance of the solution is computed over).
    for (std::size_t i = 0; i < n; ++i) {
      if (round == 0 && (inlier_mask[i] & 1u) == 0) continue;  // never tried: leave it out
      const bool in = chi2_of(cam, T, corrs[i], p.point_noise) < chi2_threshold(corrs[i]);
      const bool used = (inlier_mask[i] & 2u) != 0;
      inlier_mask[i] =
          static_cast<std::uint8_t>((inlier_mask[i] & 1u) | (in ? 2u : 0u) | (used ? 4u : 0u));
    }
  }
  orthonormalize(T);
  // Covariance at the solution from the un-weighted inlier normal matrix.
  Eigen::Matrix<double, 6, 6> H = Eigen::Matrix<double, 6, 6>::Zero();
  Eigen::Matrix<double, 6, 1> b = Eigen::Matrix<double, 6, 1>::Zero();
  std::size_t inliers = 0;
  double chi2_sum = 0;
  for (std::size_t i = 0; i < n; ++i) {
    if ((inlier_mask[i] & 2u) == 0) continue;
    double chi2 = 0;
    if (detail::accumulate(cam, T, corrs[i], 1.0, H, b, chi2)) {
      ++inliers;
      chi2_sum += chi2;
    }
  }
  if (inliers < p.min_inliers || inliers < 3) {
    for (std::size_t i = 0; i < n; ++i) inlier_mask[i] &= 1u;  // restore the input
    return status(errc::not_converged, "refine_pose: too few inliers");
  }
  const Eigen::LDLT<Eigen::Matrix<double, 6, 6>> ldlt(H);
  if (ldlt.info() != Eigen::Success || !ldlt.isPositive() ||
      !(ldlt.vectorD().minCoeff() > 1e-12 * ldlt.vectorD().maxCoeff())) {
    for (std::size_t i = 0; i < n; ++i) inlier_mask[i] &= 1u;
    return status(errc::not_positive_definite, "refine_pose: degenerate geometry");
  }
  refine_result out;
  out.cam_T_world = T;
  out.covariance = ldlt.solve(Eigen::Matrix<double, 6, 6>::Identity());
  if (p.point_noise != map_point_noise::ignore) {
    // The map points' error: the sandwich H^-1 (sum J^T W S W J) H^-1 of the pixel-weighted
    // estimator (W = I / sigma^2, S the full residual covariance), or the inverse of the fully
    // weighted normal matrix. Both reduce to H^-1 when every world_cov is zero.
    // Over the correspondences the last solve used (bit 4), which determined the solution.
    Eigen::Matrix<double, 6, 6> M = Eigen::Matrix<double, 6, 6>::Zero(), Hs = M;
    bool ok = true;
    for (std::size_t i = 0; i < n && ok; ++i) {
      if ((inlier_mask[i] & 4u) == 0) continue;
      const correspondence& c = corrs[i];
      Eigen::Vector3d r;
      Eigen::Matrix<double, 3, 6> J;
      Eigen::Matrix3d G;
      int rows = 0;
      if (!detail::residual(cam, T, c, r, J, G, rows)) continue;
      const Eigen::Matrix3d S = detail::residual_covariance(c, G, rows);
      if (p.point_noise == map_point_noise::weighted) {
        const Eigen::LLT<Eigen::Matrix3d> llt(S);
        if (llt.info() != Eigen::Success) {
          ok = false;
          break;
        }
        M.noalias() += J.transpose() * llt.solve(J);
      } else {
        const double iw = 1.0 / (c.sigma * c.sigma);
        M.noalias() += (iw * iw) * (J.transpose() * S * J);
        Hs.noalias() += iw * (J.transpose() * J);
      }
    }
    if (ok && p.point_noise == map_point_noise::weighted) {
      const Eigen::LDLT<Eigen::Matrix<double, 6, 6>> lw(M);
      if (lw.info() == Eigen::Success && lw.isPositive())
        out.covariance = lw.solve(Eigen::Matrix<double, 6, 6>::Identity());
    } else if (ok) {
      const Eigen::LDLT<Eigen::Matrix<double, 6, 6>> ls(Hs);
      if (ls.info() == Eigen::Success && ls.isPositive()) {
        const Eigen::Matrix<double, 6, 6> Hi = ls.solve(Eigen::Matrix<double, 6, 6>::Identity());
        out.covariance = Hi * M * Hi;
      }
    }
  }
  out.covariance = 0.5 * (out.covariance + out.covariance.transpose()).eval();
  out.inliers = inliers;
  out.chi2 = chi2_sum;
  out.iterations = total_it;
  for (std::size_t i = 0; i < n; ++i)
    inlier_mask[i] = static_cast<std::uint8_t>((inlier_mask[i] >> 1) & 1u);
  return out;
}

}  // namespace quadnav::vo
