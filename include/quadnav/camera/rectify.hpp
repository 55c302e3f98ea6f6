/// @file
/// Stereo rectification from a calibration (no OpenCV calib3d): Bouguet's method as described
/// in Bradski and Kaehler, "Learning OpenCV" (2008), ch. 12, and implemented by OpenCV's
/// `stereoRectify`, written here from the geometry.
///
/// With x_1 = R x_0 + t (cam1_T_cam0), each camera is turned by half of the relative rotation,
/// r = R^(-1/2): rect0_R_cam0 = W R^(1/2), rect1_R_cam1 = W R^(-1/2), where W is the smallest
/// rotation that takes R^(-1/2) t onto the x axis. Both rectified cameras then share their
/// orientation, their baseline lies along x, and they get one common pinhole matrix
/// K = [f 0 cx; 0 f cy; 0 0 1], so that a scene point has the same row in both images and the
/// disparity d = u_0 - u_1 = f b / Z (b the baseline, cam1 to the right of cam0).
///
/// `alpha` chooses the new focal length and centre as OpenCV's `alpha` does: 0 keeps only
/// pixels valid in both images (no black border), 1 keeps every source pixel, in between
/// interpolates. Set-up time only: `stereo_rectify` and `make_rectify_table` allocate;
/// `rectify_point` does not.
#pragma once

#include <algorithm>
#include <cmath>
#include <limits>

#include <Eigen/Core>
#include <Eigen/Geometry>

#include "quadnav/camera/camera.hpp"
#include "quadnav/core/status.hpp"
#include "quadnav/image/remap.hpp"
#include "quadnav/image/view.hpp"

namespace quadnav::camera {

/// Options of stereo_rectify.
struct rectify_options {
  int width = 0;  ///< rectified image size; 0 = cam0's
  int height = 0;
  double alpha = 0.0;       ///< 0: valid pixels only, 1: all source pixels (see the file comment)
  int border_samples = 64;  ///< samples per image side used to find the valid rectangles
  /// Largest angle from the rectified axis kept along x and y (radians; 65 degrees by
  /// default): a pinhole image cannot hold a fisheye's whole field.
  double max_half_angle = 1.1344640137963142;
};

/// The rectifying rotations and the shared pinhole projection of a stereo pair.
struct stereo_rectification {
  Eigen::Matrix3d rect0_R_cam0 = Eigen::Matrix3d::Identity();  ///< OpenCV's R1
  Eigen::Matrix3d rect1_R_cam1 = Eigen::Matrix3d::Identity();  ///< OpenCV's R2
  double f = 1.0, cx = 0.0, cy = 0.0;  ///< shared intrinsics of both rectified images
  int width = 0, height = 0;
  /// Baseline in metres: the rectified camera 1 sits at (baseline, 0, 0) in rectified camera
  /// 0's frame; positive when cam1 is to the right of cam0.
  double baseline = 0.0;

  Eigen::Matrix3d K() const noexcept {
    Eigen::Matrix3d k;
    k << f, 0, cx, 0, f, cy, 0, 0, 1;
    return k;
  }
  /// OpenCV's P1 = K [I | 0] and P2 = K [I | (-baseline, 0, 0)].
  Eigen::Matrix<double, 3, 4> P0() const noexcept {
    Eigen::Matrix<double, 3, 4> p = Eigen::Matrix<double, 3, 4>::Zero();
    p.leftCols<3>() = K();
    return p;
  }
  Eigen::Matrix<double, 3, 4> P1() const noexcept {
    Eigen::Matrix<double, 3, 4> p = P0();
    p(0, 3) = -f * baseline;
    return p;
  }
  /// Depth of a point with disparity d = u_0 - u_1 > 0 (metres).
  double depth_from_disparity(double d) const noexcept { return f * baseline / d; }
};

namespace detail {

/// Rotation matrix of an angle-axis vector (Rodrigues).
inline Eigen::Matrix3d rotation_of(const Eigen::Vector3d& w) {
  const double a = w.norm();
  if (a < 1e-300) return Eigen::Matrix3d::Identity();
  return Eigen::AngleAxisd(a, w / a).toRotationMatrix();
}

struct rect_box {
  double x0 = -std::numeric_limits<double>::infinity(),
         x1 = std::numeric_limits<double>::infinity();
  double y0 = -std::numeric_limits<double>::infinity(),
         y1 = std::numeric_limits<double>::infinity();
};

/// Inner (valid everywhere) and outer (bounding) boxes, in rectified normalized coordinates,
/// of camera `cam`'s image border turned by `R`, limited to |x|, |y| <= `limit` (a wide-angle
/// border beyond the limit, or beyond the model's field, counts as lying on the limit).
inline status warped_boxes(const camera_calibration& cam, const Eigen::Matrix3d& R, int samples,
                           double limit, rect_box& inner, rect_box& outer) {
  double ix0 = -limit, ix1 = limit, iy0 = -limit, iy1 = limit;
  double ox0 = limit, ox1 = -limit, oy0 = limit, oy1 = -limit;
  const double W = cam.width - 1, H = cam.height - 1;
  const double pcx = cam.model.params[2], pcy = cam.model.params[3];
  auto clamp_ratio = [limit](double a, double z) {
    const double q = z > 1e-9 ? a / z : (a >= 0 ? limit : -limit);
    return std::min(limit, std::max(-limit, q));
  };
  for (int side = 0; side < 4; ++side) {
    for (int k = 0; k <= samples; ++k) {
      const double s = static_cast<double>(k) / samples;
      Eigen::Vector2d uv;
      if (side == 0) uv = {s * W, 0.0};
      if (side == 1) uv = {s * W, H};
      if (side == 2) uv = {0.0, s * H};
      if (side == 3) uv = {W, s * H};
      Eigen::Vector3d b = Eigen::Vector3d::Zero();
      if (!cam.model.unproject(uv, b).ok()) {
        b = Eigen::Vector3d(uv.x() - pcx, uv.y() - pcy, 0.0);  // beyond the field: outward
      }
      const Eigen::Vector3d r = R * b;
      const double x = clamp_ratio(r.x(), r.z()), y = clamp_ratio(r.y(), r.z());
      ox0 = std::min(ox0, x), ox1 = std::max(ox1, x);
      oy0 = std::min(oy0, y), oy1 = std::max(oy1, y);
      if (side == 0) iy0 = std::max(iy0, y);
      if (side == 1) iy1 = std::min(iy1, y);
      if (side == 2) ix0 = std::max(ix0, x);
      if (side == 3) ix1 = std::min(ix1, x);
    }
  }
  if (!(ix0 < ix1 && iy0 < iy1 && ox0 < ox1 && oy0 < oy1)) {
    return status(errc::invalid_argument, "stereo_rectify: the image border does not unproject");
  }
  inner.x0 = std::max(inner.x0, ix0), inner.x1 = std::min(inner.x1, ix1);
  inner.y0 = std::max(inner.y0, iy0), inner.y1 = std::min(inner.y1, iy1);
  outer.x0 = std::min(outer.x0, ox0), outer.x1 = std::max(outer.x1, ox1);
  outer.y0 = std::min(outer.y0, oy0), outer.y1 = std::max(outer.y1, oy1);
  return status::success();
}

}  // namespace detail

/// Computes the rectification of a horizontal stereo pair (|t_x| the largest component of the
/// baseline). Fails with `invalid_argument` for a zero or vertical baseline, a bad model or
/// alpha outside [0, 1]. Allocates nothing but is meant for set-up.
inline expected<stereo_rectification> stereo_rectify(const stereo_calibration& calib,
                                                     const rectify_options& opt = {}) {
  if (!(opt.alpha >= 0.0 && opt.alpha <= 1.0)) {
    return status(errc::invalid_argument, "stereo_rectify: alpha must be in [0, 1]");
  }
  if (!(opt.max_half_angle > 0.05 && opt.max_half_angle < 1.5)) {
    return status(errc::invalid_argument, "stereo_rectify: max_half_angle must be in (0.05, 1.5)");
  }
  if (opt.border_samples < 4) {
    return status(errc::invalid_argument, "stereo_rectify: border_samples must be >= 4");
  }
  QUADNAV_TRY(calib.cam0.model.validate());
  QUADNAV_TRY(calib.cam1.model.validate());
  if (calib.cam0.width < 2 || calib.cam0.height < 2 || calib.cam1.width < 2 ||
      calib.cam1.height < 2) {
    return status(errc::bad_size, "stereo_rectify: camera image sizes must be >= 2x2");
  }
  const Eigen::Matrix3d R = calib.cam1_T_cam0.linear();
  const Eigen::Vector3d t = calib.cam1_T_cam0.translation();
  if (!R.allFinite() || !t.allFinite() || !(t.norm() > 1e-9)) {
    return status(errc::invalid_argument, "stereo_rectify: the baseline is zero or not finite");
  }
  // Half rotations: r_half = R^(-1/2), so that r_half^T = R^(1/2).
  const Eigen::AngleAxisd aa(R);
  const Eigen::Matrix3d r_half = detail::rotation_of(-0.5 * aa.angle() * aa.axis());
  const Eigen::Vector3d tt = r_half * t;  // the baseline seen from the half-turned camera 1
  if (!(std::abs(tt.x()) >= std::abs(tt.y()) && std::abs(tt.x()) >= std::abs(tt.z()))) {
    return status(errc::invalid_argument, "stereo_rectify: only horizontal pairs are supported");
  }
  // W: the smallest rotation taking tt onto the x axis (keeping the sign of its x component).
  const Eigen::Vector3d ux(tt.x() > 0 ? 1.0 : -1.0, 0.0, 0.0);
  Eigen::Vector3d w = tt.cross(ux);
  const double wn = w.norm();
  if (wn > 0) w *= std::acos(std::min(1.0, std::abs(tt.x()) / tt.norm())) / wn;
  const Eigen::Matrix3d Wr = detail::rotation_of(w);

  stereo_rectification out;
  out.rect0_R_cam0 = Wr * r_half.transpose();
  out.rect1_R_cam1 = Wr * r_half;
  // x_rect1 = x_rect0 + Wr tt, and Wr tt = (-baseline, 0, 0).
  out.baseline = -(Wr * tt).x();
  out.width = opt.width > 0 ? opt.width : calib.cam0.width;
  out.height = opt.height > 0 ? opt.height : calib.cam0.height;

  detail::rect_box inner, outer;
  outer.x0 = outer.y0 = 1e300;
  outer.x1 = outer.y1 = -1e300;
  const double limit = std::tan(opt.max_half_angle);
  QUADNAV_TRY(
      detail::warped_boxes(calib.cam0, out.rect0_R_cam0, opt.border_samples, limit, inner, outer));
  QUADNAV_TRY(
      detail::warped_boxes(calib.cam1, out.rect1_R_cam1, opt.border_samples, limit, inner, outer));
  if (!(inner.x0 < inner.x1 && inner.y0 < inner.y1)) {
    return status(errc::invalid_argument, "stereo_rectify: the two views do not overlap");
  }
  const double Wd = out.width - 1, Hd = out.height - 1;
  // alpha = 0: the image fits inside the inner box; alpha = 1: the outer box fits in the image.
  const double f0 = std::max(Wd / (inner.x1 - inner.x0), Hd / (inner.y1 - inner.y0));
  const double f1 = std::min(Wd / (outer.x1 - outer.x0), Hd / (outer.y1 - outer.y0));
  const double a = opt.alpha;
  out.f = (1 - a) * f0 + a * f1;
  const double mx = (1 - a) * 0.5 * (inner.x0 + inner.x1) + a * 0.5 * (outer.x0 + outer.x1);
  const double my = (1 - a) * 0.5 * (inner.y0 + inner.y1) + a * 0.5 * (outer.y0 + outer.y1);
  out.cx = 0.5 * Wd - out.f * mx;
  out.cy = 0.5 * Hd - out.f * my;
  if (!(out.f > 0) || !std::isfinite(out.f)) {
    return status(errc::invalid_argument, "stereo_rectify: no valid focal length");
  }
  return out;
}

/// The rectified pixel of a distorted pixel of camera `which` (0 or 1). No allocation.
inline status rectify_point(const stereo_rectification& rect, const camera_calibration& cam,
                            int which, const Eigen::Vector2d& uv, Eigen::Vector2d& out) noexcept {
  Eigen::Vector3d b = Eigen::Vector3d::Zero();
  QUADNAV_TRY(cam.model.unproject(uv, b));
  const Eigen::Vector3d r = (which == 0 ? rect.rect0_R_cam0 : rect.rect1_R_cam1) * b;
  if (!(r.z() > 0)) return status(errc::invalid_argument, "rectify_point: behind the camera");
  out = Eigen::Vector2d(rect.f * r.x() / r.z() + rect.cx, rect.f * r.y() / r.z() + rect.cy);
  return status::success();
}

namespace detail {

/// The largest normalized radius (radtan: r = |(x, y)|; equidistant: the angle theta) up to which
/// the model's radial map keeps increasing, found by a fine scan (set-up time). Beyond it the
/// polynomial folds and a ray far outside the calibrated field could land back in the image.
inline double monotonic_radius(const any_camera<double>& cam) {
  const auto& p = cam.params;
  const double k1 = p[4], k2 = p[5];
  if (cam.kind == model_kind::pinhole_radtan) {
    // d/dr [r (1 + k1 r^2 + k2 r^4)] = 1 + 3 k1 r^2 + 5 k2 r^4 (tangential terms are small).
    const double step = 1e-3, r_end = 20.0;
    for (double r = step; r < r_end; r += step) {
      const double r2 = r * r;
      if (!(1.0 + 3.0 * k1 * r2 + 5.0 * k2 * r2 * r2 > 0.0)) return r - step;
    }
    return r_end;
  }
  const equidistant<double> e = cam.as_equidistant();
  const double step = 1e-4;
  for (double t = step; t < e.max_theta; t += step) {
    double dtd = 0.0;
    e.distort_angle(t, &dtd);
    if (!(dtd > 0.0)) return t - step;
  }
  return e.max_theta;
}

}  // namespace detail

/// The remap table that turns camera `which`'s raw image into its rectified image: for each
/// rectified pixel, the ray K^-1 (u, v, 1) is turned back into the camera and projected by its
/// distortion model. Rays beyond the monotonic part of the model's radial map
/// (detail::monotonic_radius) get no source pixel, so that a polynomial folding back into the
/// image far outside the calibrated field cannot produce ghost pixels. Allocates (set-up).
inline expected<image::remap_table> make_rectify_table(const stereo_rectification& rect,
                                                       const camera_calibration& cam, int which) {
  if (which != 0 && which != 1) {
    return status(errc::invalid_argument, "make_rectify_table: camera index must be 0 or 1");
  }
  QUADNAV_TRY(cam.model.validate());
  const Eigen::Matrix3d cam_R_rect =
      (which == 0 ? rect.rect0_R_cam0 : rect.rect1_R_cam1).transpose();
  const double limit = detail::monotonic_radius(cam.model);
  const bool radtan = cam.model.kind == model_kind::pinhole_radtan;
  return image::remap_table::build(
      rect.width, rect.height, cam.width, cam.height, [&](int u, int v, double& x, double& y) {
        const Eigen::Vector3d ray((u - rect.cx) / rect.f, (v - rect.cy) / rect.f, 1.0);
        const Eigen::Vector3d p = cam_R_rect * ray;
        if (radtan) {
          if (!(p.z() > 0.0) || std::hypot(p.x(), p.y()) > limit * p.z()) return false;
        } else if (std::atan2(std::hypot(p.x(), p.y()), p.z()) > limit) {
          return false;
        }
        Eigen::Vector2d uv = Eigen::Vector2d::Zero();
        if (!cam.model.project(p, uv).ok()) return false;
        x = uv.x();
        y = uv.y();
        return true;
      });
}

/// How far a stereo match is from a common row, for checking a rectification: the 9x9 patch
/// around the (rounded) left point is compared by SSD with right patches at integer shifts
/// within +-2 px of the (rounded) right point, and a parabola through the best score and its
/// vertical neighbours gives the sub-pixel row. (ORB's level-0 keypoints sit on integer pixels,
/// so their rows alone cannot show an offset below 1 px.) Returns left row minus right row in
/// pixels; `bad_size` when a patch or the search window leaves an image, `not_converged` when the
/// minimum lies on the window's edge or the parabola is flat. No allocation.
inline expected<double> refined_row_offset(const_gray8_view left, const_gray8_view right, double lx,
                                           double ly, double rx, double ry) noexcept {
  constexpr int h = 4, s = 2;
  if (!std::isfinite(lx) || !std::isfinite(ly) || !std::isfinite(rx) || !std::isfinite(ry))
    return status(errc::not_finite, "refined_row_offset: a point is not finite");
  const auto round = [](double v) { return static_cast<int>(std::lround(v)); };
  const int ax = round(lx), ay = round(ly), bx = round(rx), by = round(ry);
  if (ax < h || ay < h || ax + h >= left.width() || ay + h >= left.height() || bx < h + s ||
      by < h + s + 1 || bx + h + s >= right.width() || by + h + s + 1 >= right.height())
    return status(errc::bad_size, "refined_row_offset: the patch leaves the image");
  double ssd[2 * s + 3][2 * s + 1];
  for (int oy = -s - 1; oy <= s + 1; ++oy)
    for (int ox = -s; ox <= s; ++ox) {
      double acc = 0.0;
      for (int y = -h; y <= h; ++y)
        for (int x = -h; x <= h; ++x) {
          const double d = static_cast<double>(left(ax + x, ay + y)) -
                           static_cast<double>(right(bx + ox + x, by + oy + y));
          acc += d * d;
        }
      ssd[oy + s + 1][ox + s] = acc;
    }
  int best_y = 0, best_x = 0;
  for (int oy = -s; oy <= s; ++oy)
    for (int ox = -s; ox <= s; ++ox)
      if (ssd[oy + s + 1][ox + s] < ssd[best_y + s + 1][best_x + s]) best_y = oy, best_x = ox;
  if (std::abs(best_y) == s || std::abs(best_x) == s)
    return status(errc::not_converged, "refined_row_offset: the minimum is on the window's edge");
  const double m = ssd[best_y + s][best_x + s], c = ssd[best_y + s + 1][best_x + s],
               p = ssd[best_y + s + 2][best_x + s];
  const double den = m - 2 * c + p;
  if (!(den > 0)) return status(errc::not_converged, "refined_row_offset: a flat minimum");
  return static_cast<double>(ay) - (static_cast<double>(by) + best_y + 0.5 * (m - p) / den);
}

}  // namespace quadnav::camera
