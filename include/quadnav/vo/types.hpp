/// @file
/// Shared types of the stereo visual-odometry module: the rectified stereo camera, stereo
/// features, 2D-3D correspondences and SE(3) helpers on fixed-size Eigen types.
///
/// Conventions. Poses are frame-explicit: `cam_T_world` maps world points into the rectified
/// left camera (x_c = R x_w + t). The rectified pair shares the pinhole (f, cx, cy); the right
/// camera sits at (baseline, 0, 0) in the left one, so a point X = (x, y, z) projects to
/// u = f x / z + cx, v = f y / z + cy, u_r = u - f b / z (camera/rectify.hpp).
/// Nothing here allocates.
#pragma once

#include <cmath>
#include <cstdint>

#include <Eigen/Core>
#include <Eigen/Geometry>

#include "quadnav/core/status.hpp"

namespace quadnav::vo {

/// A rectified stereo camera: shared pinhole intrinsics, baseline, image size, and the pixel
/// noise model (sigma at octave 0, growing by `scale_factor` per pyramid octave, as ORB-SLAM's
/// sigma^2 = scale^(2 octave)).
struct stereo_camera {
  double f = 0, cx = 0, cy = 0;  ///< shared pinhole of both rectified images (pixels)
  double baseline = 0;           ///< metres, > 0 (right camera at +x)
  int width = 0, height = 0;     ///< image size in pixels
  double sigma_px = 1.0;         ///< keypoint position noise at octave 0 (pixels)
  double scale_factor = 1.2;     ///< pyramid scale per octave

  /// f * baseline: disparity times depth.
  double bf() const noexcept { return f * baseline; }
  status validate() const noexcept {
    if (!(f > 0) || !std::isfinite(f) || !std::isfinite(cx) || !std::isfinite(cy))
      return status(errc::invalid_argument, "stereo_camera: focal length must be positive");
    if (!(baseline > 0) || !std::isfinite(baseline))
      return status(errc::invalid_argument, "stereo_camera: baseline must be positive");
    if (width < 8 || height < 8) return status(errc::bad_size, "stereo_camera: image too small");
    if (!(sigma_px > 0) || !(scale_factor >= 1.0))
      return status(errc::invalid_argument, "stereo_camera: bad noise model");
    return status::success();
  }
  /// Keypoint noise sigma (pixels) at `octave`.
  double sigma(int octave) const noexcept {
    return sigma_px * std::pow(scale_factor, static_cast<double>(octave));
  }
};

/// One stereo-matched (or left-only) feature of a rectified frame.
struct stereo_feature {
  float u = 0, v = 0;  ///< rectified left-image position (pixels)
  float ur = -1;       ///< rectified right-image column; < 0 when the feature has no stereo match
  int octave = 0;      ///< pyramid level the keypoint came from
  std::uint8_t desc[32] = {};  ///< 256-bit rBRIEF descriptor (OpenCV's bit layout)

  bool has_depth() const noexcept { return ur >= 0; }
};

/// A 2D-3D correspondence for the pose solver and the refinement: a world point and its
/// observation in the current rectified frame (u, v and, when `ur >= 0`, the right column).
struct correspondence {
  Eigen::Vector3d world = Eigen::Vector3d::Zero();  ///< point in the world frame
  Eigen::Vector3d cam =
      Eigen::Vector3d::Zero();   ///< the frame's own stereo triangulation (when ur >= 0)
  double u = 0, v = 0, ur = -1;  ///< observation (pixels)
  double sigma = 1.0;            ///< its position noise (pixels)
  /// Covariance of `world` (m^2): the map point's own triangulation error (zero: exact point).
  Eigen::Matrix3d world_cov = Eigen::Matrix3d::Zero();
};

/// Hamming distance of two 256-bit descriptors.
inline int hamming256(const std::uint8_t* a, const std::uint8_t* b) noexcept {
  int d = 0;
  for (int i = 0; i < 32; i += 8) {
    std::uint64_t x = 0, y = 0;
    for (int k = 0; k < 8; ++k) {
      x |= static_cast<std::uint64_t>(a[i + k]) << (8 * k);
      y |= static_cast<std::uint64_t>(b[i + k]) << (8 * k);
    }
    d += __builtin_popcountll(x ^ y);
  }
  return d;
}

/// Triangulates a stereo feature in the rectified left camera: z = f b / (u - u_r).
/// Returns false when the disparity is not positive.
inline bool triangulate(const stereo_camera& cam, double u, double v, double ur,
                        Eigen::Vector3d& out) noexcept {
  const double d = u - ur;
  if (!(ur >= 0) || !(d > 1e-3)) return false;
  const double z = cam.bf() / d;
  out = Eigen::Vector3d((u - cam.cx) * z / cam.f, (v - cam.cy) * z / cam.f, z);
  return true;
}

/// The covariance (m^2) of the stereo triangulation of (u, v, ur) in the rectified left camera
/// (`triangulate`), for independent errors of u, v and ur with standard deviation `sigma`
/// pixels: J sigma^2 J^T with J = d(x, y, z)/d(u, v, ur), the first-order propagation of
/// vo/stereo_match.hpp's triangulate() (there in float). Requires u - ur > 0.
inline Eigen::Matrix3d triangulation_covariance(const stereo_camera& cam, double u, double v,
                                                double ur, double sigma) noexcept {
  const double d = u - ur, b = cam.baseline, f = cam.f;
  const double xl = u - cam.cx, yl = v - cam.cy;
  const double bd = b / d, bdd = b / (d * d);
  Eigen::Matrix3d J;                // columns: u, v, ur
  J << bd - xl * bdd, 0, xl * bdd,  //
      -yl * bdd, bd, yl * bdd,      //
      -f * bdd, 0, f * bdd;
  return (sigma * sigma) * (J * J.transpose());
}

/// The rotation of an angle-axis vector w (Rodrigues), exact for small angles too.
inline Eigen::Matrix3d so3_exp(const Eigen::Vector3d& w) noexcept {
  const double a = w.norm();
  Eigen::Matrix3d W;
  W << 0, -w.z(), w.y(), w.z(), 0, -w.x(), -w.y(), w.x(), 0;
  if (a < 1e-8) return Eigen::Matrix3d::Identity() + W + 0.5 * W * W;
  return Eigen::Matrix3d::Identity() + std::sin(a) / a * W + (1 - std::cos(a)) / (a * a) * W * W;
}

/// The angle-axis vector of a rotation matrix (inverse of so3_exp for angles below pi).
inline Eigen::Vector3d so3_log(const Eigen::Matrix3d& R) noexcept {
  const Eigen::AngleAxisd aa(R);
  return aa.angle() * aa.axis();
}

/// The pose perturbation used throughout the module: delta = (v, w) acts on a pose
/// cam_T_world as R' = Exp(w) R, t' = Exp(w) t + v (a left retraction; to first order
/// x_c' = x_c + v + w x x_c). Seen from world_T_cam it is the right perturbation by -delta:
/// world_T_cam' ~ world_T_cam Exp(-delta), so the covariance of delta is the covariance of the
/// camera-frame (local) translation and rotation error of world_T_cam.
inline Eigen::Isometry3d retract(const Eigen::Isometry3d& cam_T_world,
                                 const Eigen::Matrix<double, 6, 1>& delta) noexcept {
  const Eigen::Matrix3d dR = so3_exp(delta.tail<3>());
  Eigen::Isometry3d out = Eigen::Isometry3d::Identity();
  out.linear() = dR * cam_T_world.linear();
  out.translation() = dR * cam_T_world.translation() + delta.head<3>();
  return out;
}

/// The delta with retract(from, delta) == to (exact inverse of retract).
inline Eigen::Matrix<double, 6, 1> local_delta(const Eigen::Isometry3d& from,
                                               const Eigen::Isometry3d& to) noexcept {
  Eigen::Matrix<double, 6, 1> d;
  const Eigen::Matrix3d dR = to.linear() * from.linear().transpose();
  d.tail<3>() = so3_log(dR);
  d.head<3>() = to.translation() - dR * from.translation();
  return d;
}

/// Re-orthonormalises a rotation (after many compositions).
inline void orthonormalize(Eigen::Isometry3d& T) noexcept {
  const Eigen::Quaterniond q(T.linear());
  T.linear() = q.normalized().toRotationMatrix();
}

}  // namespace quadnav::vo
