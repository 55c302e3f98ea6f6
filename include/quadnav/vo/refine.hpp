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
/// world_T_cam. No allocation.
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

/// Refinement settings.
struct refine_params {
  robust_loss loss = robust_loss::huber;
  int max_iterations = 10;     ///< Gauss-Newton iterations
  int outlier_rounds = 4;      ///< re-classification rounds (ORB-SLAM runs 4)
  double min_step = 1e-9;      ///< stop when |delta| falls below this
  std::size_t min_inliers = 6; ///< fewer inliers at the end is a failure
};

/// The outcome of refine_pose.
struct refine_result {
  Eigen::Isometry3d cam_T_world = Eigen::Isometry3d::Identity();
  Eigen::Matrix<double, 6, 6> covariance = Eigen::Matrix<double, 6, 6>::Identity();  ///< of (v, w)
  std::size_t inliers = 0;
  double chi2 = 0;   ///< sum of inlier chi^2 at the solution
  int iterations = 0;
};

namespace detail {

inline double robust_weight(robust_loss loss, double chi2, double k2) noexcept {
  switch (loss) {
    case robust_loss::none: return 1.0;
    case robust_loss::huber: return chi2 <= k2 ? 1.0 : std::sqrt(k2 / chi2);
    case robust_loss::cauchy: return 1.0 / (1.0 + chi2 / k2);
  }
  return 1.0;
}

}  // namespace detail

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
    return status(errc::capacity_exceeded, "refine_pose: the inlier mask is shorter than the input");
  if (p.max_iterations <= 0 || p.outlier_rounds <= 0)
    return status(errc::invalid_argument, "refine_pose: bad iteration counts");
  const std::size_t n = corrs.size();
  // Work on the caller's mask only at the end: keep a running "active" bit in bit 1.
  for (std::size_t i = 0; i < n; ++i)
    inlier_mask[i] = static_cast<std::uint8_t>((inlier_mask[i] & 1u) | ((inlier_mask[i] & 1u) << 1));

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
        const double chi2_now = reprojection_chi2(cam, T, c);
        if (!std::isfinite(chi2_now)) continue;
        double chi2 = 0;
        if (detail::accumulate(cam, T, c, detail::robust_weight(p.loss, chi2_now, k2), H, b, chi2))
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
    // Re-classify: correspondences above the threshold leave the next round.
    for (std::size_t i = 0; i < n; ++i) {
      if (round == 0 && (inlier_mask[i] & 1u) == 0) continue;  // never tried: leave it out
      const bool in = reprojection_chi2(cam, T, corrs[i]) < chi2_threshold(corrs[i]);
      inlier_mask[i] = static_cast<std::uint8_t>((inlier_mask[i] & 1u) | (in ? 2u : 0u));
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
  out.covariance = 0.5 * (out.covariance + out.covariance.transpose()).eval();
  out.inliers = inliers;
  out.chi2 = chi2_sum;
  out.iterations = total_it;
  for (std::size_t i = 0; i < n; ++i) inlier_mask[i] = static_cast<std::uint8_t>((inlier_mask[i] >> 1) & 1u);
  return out;
}

}  // namespace quadnav::vo
