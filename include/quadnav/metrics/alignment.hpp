/// @file
/// Trajectory alignment: Umeyama SE(3) and Sim(3), position + yaw (4-DoF), first pose, none.
///
/// The aligned estimate is `p' = s R p + t`, `q' = R q` (`similarity::apply`). The methods follow
/// Umeyama (IEEE TPAMI 1991, eqs. 34-42) as rpg_trajectory_evaluation's `align_umeyama` and evo's
/// `umeyama_alignment` implement them:
///   mu_gt, mu_est the centroids, C = 1/n sum (gt_i - mu_gt)(est_i - mu_est)^T = U D V^T,
///   S = diag(1, 1, det(U) det(V) < 0 ? -1 : 1), R = U S V^T,
///   s = trace(D S) / sigma_est^2 (Sim(3); 1 otherwise), t = mu_gt - s R mu_est.
/// 4-DoF (rpg `alignPositionYaw`): R = Rz(theta) with theta = pi/2 - atan2(B, A) from
///   M = sum (est_i - mu_est)(gt_i - mu_gt)^T, A = M01 - M10, B = M00 + M11; s = 1.
/// Origin (evo `--align_origin`): the transform taking the first estimated pose onto the first
/// ground-truth pose.
/// Only the first `n_frames` pairs are used when `n_frames > 0` (rpg's `align_num_frames`).
///
/// No allocation: the functions take the matched positions/orientations as spans of the caller's
/// vectors.
#pragma once

#include <cmath>
#include <cstdint>
#include <vector>

#include <Eigen/Core>
#include <Eigen/Geometry>
#include <Eigen/SVD>

#include "quadnav/core/status.hpp"

namespace quadnav::metrics {

enum class alignment_method : std::uint8_t { se3, sim3, posyaw, origin, none };

/// Name as the CLI spells it ("se3", "sim3", "posyaw", "origin", "none").
constexpr const char* to_string(alignment_method m) noexcept {
  switch (m) {
    case alignment_method::se3:
      return "se3";
    case alignment_method::sim3:
      return "sim3";
    case alignment_method::posyaw:
      return "posyaw";
    case alignment_method::origin:
      return "origin";
    case alignment_method::none:
      return "none";
  }
  return "unknown";
}

/// A similarity transform x -> s R x + t.
struct similarity {
  Eigen::Matrix3d R = Eigen::Matrix3d::Identity();
  Eigen::Vector3d t = Eigen::Vector3d::Zero();
  double s = 1.0;

  Eigen::Vector3d apply(const Eigen::Vector3d& p) const noexcept { return s * (R * p) + t; }
  Eigen::Quaterniond apply(const Eigen::Quaterniond& q) const noexcept {
    return Eigen::Quaterniond(R * q.toRotationMatrix());
  }
};

namespace detail {
constexpr double k_pi = 3.14159265358979323846;
}

/// Aligns matched estimate positions/orientations to the ground truth.
/// @param est_p, gt_p   matched positions, same size n >= 1 (>= 2 for posyaw, >= 3 for se3/sim3)
/// @param est_q, gt_q   matched orientations (used by `origin` only; may be empty otherwise)
/// @param n_frames      use only the first n_frames pairs when > 0
/// Errors: size mismatch or too few pairs (`bad_size`), a degenerate set for Sim(3)
/// (`invalid_argument`: all estimate positions equal). Never allocates.
inline expected<similarity> align(const std::vector<Eigen::Vector3d>& est_p,
                                  const std::vector<Eigen::Vector3d>& gt_p,
                                  const std::vector<Eigen::Quaterniond>& est_q,
                                  const std::vector<Eigen::Quaterniond>& gt_q,
                                  alignment_method method, long n_frames = -1) {
  similarity out;
  if (method == alignment_method::none) return out;
  if (est_p.size() != gt_p.size() || est_p.empty()) {
    return status(errc::bad_size, "align: the matched position lists differ in size or are empty");
  }
  if (method == alignment_method::origin) {
    if (est_q.empty() || gt_q.empty()) {
      return status(errc::bad_size, "align: origin alignment needs the orientations");
    }
    const Eigen::Matrix3d re = est_q.front().normalized().toRotationMatrix();
    const Eigen::Matrix3d rg = gt_q.front().normalized().toRotationMatrix();
    out.R = rg * re.transpose();
    out.t = gt_p.front() - out.R * est_p.front();
    return out;
  }
  std::size_t n = est_p.size();
  if (n_frames > 0 && static_cast<std::size_t>(n_frames) < n)
    n = static_cast<std::size_t>(n_frames);
  const std::size_t need = method == alignment_method::posyaw ? 2 : 3;
  if (n < need) return status(errc::bad_size, "align: too few pairs for this alignment");

  Eigen::Vector3d mu_e = Eigen::Vector3d::Zero(), mu_g = Eigen::Vector3d::Zero();
  for (std::size_t i = 0; i < n; ++i) {
    mu_e += est_p[i];
    mu_g += gt_p[i];
  }
  const double inv_n = 1.0 / static_cast<double>(n);
  mu_e *= inv_n;
  mu_g *= inv_n;

  Eigen::Matrix3d c = Eigen::Matrix3d::Zero();  // sum (gt - mu_g)(est - mu_e)^T
  double sigma2 = 0.0;
  for (std::size_t i = 0; i < n; ++i) {
    const Eigen::Vector3d de = est_p[i] - mu_e;
    const Eigen::Vector3d dg = gt_p[i] - mu_g;
    c.noalias() += dg * de.transpose();
    sigma2 += de.squaredNorm();
  }
  c *= inv_n;
  sigma2 *= inv_n;

  if (method == alignment_method::posyaw) {
    // M = sum (est - mu_e)(gt - mu_g)^T = n C^T
    const Eigen::Matrix3d m = c.transpose();
    const double a = m(0, 1) - m(1, 0);
    const double b = m(0, 0) + m(1, 1);
    const double theta = detail::k_pi / 2.0 - std::atan2(b, a);
    out.R = Eigen::AngleAxisd(theta, Eigen::Vector3d::UnitZ()).toRotationMatrix();
    out.s = 1.0;
    out.t = mu_g - out.R * mu_e;
    return out;
  }

  const Eigen::JacobiSVD<Eigen::Matrix3d> svd(c, Eigen::ComputeFullU | Eigen::ComputeFullV);
  Eigen::Matrix3d s_mat = Eigen::Matrix3d::Identity();
  if (svd.matrixU().determinant() * svd.matrixV().determinant() < 0.0) s_mat(2, 2) = -1.0;
  out.R = svd.matrixU() * s_mat * svd.matrixV().transpose();
  if (method == alignment_method::sim3) {
    if (!(sigma2 > 0.0)) {
      return status(errc::invalid_argument, "align: Sim(3) needs estimate positions that differ");
    }
    out.s = (svd.singularValues().asDiagonal() * s_mat).trace() / sigma2;
  }
  out.t = mu_g - out.s * (out.R * mu_e);
  return out;
}

}  // namespace quadnav::metrics
