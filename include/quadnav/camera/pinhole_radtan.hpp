/// @file
/// Pinhole camera with radial-tangential (Brown-Conrady, "plumb bob") distortion: Kalibr's
/// `pinhole-radtan`, the EuRoC cameras' model, with OpenCV's coefficient order k1 k2 p1 p2.
///
/// Model (Brown 1966; Heikkila and Silven, CVPR 1997, eq. 3-4). A camera-frame point
/// P = (X, Y, Z), Z > 0, has normalized coordinates x = X/Z, y = Y/Z, r^2 = x^2 + y^2, and
///
///     x_d = x (1 + k1 r^2 + k2 r^4) + 2 p1 x y + p2 (r^2 + 2 x^2)
///     y_d = y (1 + k1 r^2 + k2 r^4) + p1 (r^2 + 2 y^2) + 2 p2 x y
///     u = fx x_d + cx,   v = fy y_d + cy.
///
/// Nothing here allocates, throws or takes locks; every member is `noexcept`.
#pragma once

#include <cmath>

#include <Eigen/Core>

#include "quadnav/core/status.hpp"

namespace quadnav::camera {

/// Pinhole + radial-tangential distortion, templated on the scalar (float on the device, double
/// for set-up and references).
template <class Scalar>
struct pinhole_radtan {
  using scalar = Scalar;
  using vec2 = Eigen::Matrix<Scalar, 2, 1>;
  using vec3 = Eigen::Matrix<Scalar, 3, 1>;
  static constexpr int num_params = 8;  ///< fx fy cx cy k1 k2 p1 p2
  using params_t = Eigen::Matrix<Scalar, num_params, 1>;
  using jac_point_t = Eigen::Matrix<Scalar, 2, 3>;
  using jac_params_t = Eigen::Matrix<Scalar, 2, num_params>;
  static constexpr const char* name = "pinhole-radtan";

  Scalar fx = Scalar(1), fy = Scalar(1), cx = Scalar(0), cy = Scalar(0);
  Scalar k1 = Scalar(0), k2 = Scalar(0), p1 = Scalar(0), p2 = Scalar(0);

  /// The parameters in Kalibr order (fx fy cx cy k1 k2 p1 p2).
  params_t params() const noexcept {
    params_t p;
    p << fx, fy, cx, cy, k1, k2, p1, p2;
    return p;
  }
  static pinhole_radtan from_params(const params_t& p) noexcept {
    return pinhole_radtan{p[0], p[1], p[2], p[3], p[4], p[5], p[6], p[7]};
  }
  template <class Other>
  pinhole_radtan<Other> cast() const noexcept {
    return pinhole_radtan<Other>{Other(fx), Other(fy), Other(cx), Other(cy),
                                 Other(k1), Other(k2), Other(p1), Other(p2)};
  }

  /// Checks that the focal lengths are positive and every parameter is finite.
  status validate() const noexcept {
    const params_t p = params();
    if (!p.allFinite()) return status(errc::not_finite, "a camera parameter is not finite");
    if (!(fx > Scalar(0) && fy > Scalar(0))) {
      return status(errc::invalid_argument, "focal lengths must be positive");
    }
    return status::success();
  }

  /// Applies the distortion to a normalized point; `J` (optional) receives d(x_d)/d(x).
  vec2 distort(const vec2& n, Eigen::Matrix<Scalar, 2, 2>* J = nullptr) const noexcept {
    const Scalar x = n.x(), y = n.y();
    const Scalar xx = x * x, yy = y * y, xy = x * y, r2 = xx + yy;
    const Scalar radial = Scalar(1) + r2 * (k1 + k2 * r2);
    vec2 d(x * radial + Scalar(2) * p1 * xy + p2 * (r2 + Scalar(2) * xx),
           y * radial + p1 * (r2 + Scalar(2) * yy) + Scalar(2) * p2 * xy);
    if (J != nullptr) {
      const Scalar dr = Scalar(2) * k1 + Scalar(4) * k2 * r2;  // d(radial)/dx = dr * x
      (*J)(0, 0) = radial + dr * xx + Scalar(2) * p1 * y + Scalar(6) * p2 * x;
      (*J)(0, 1) = dr * xy + Scalar(2) * p1 * x + Scalar(2) * p2 * y;
      (*J)(1, 0) = dr * xy + Scalar(2) * p1 * x + Scalar(2) * p2 * y;
      (*J)(1, 1) = radial + dr * yy + Scalar(6) * p1 * y + Scalar(2) * p2 * x;
    }
    return d;
  }

  /// Inverts the distortion by Newton's method on the 2-D residual, starting from `d`.
  /// Returns `not_converged` (`n` untouched) when the residual stays above `tol` after
  /// `max_iter` steps, the Jacobian becomes singular, or the root lies past the fold of the
  /// polynomial (J not positive: det <= 0 or trace <= 0), outside the calibrated field.
  status undistort(const vec2& d, vec2& n, int max_iter = 20,
                   Scalar tol = default_tolerance()) const noexcept {
    if (!d.allFinite()) return status(errc::not_finite, "undistort: the point is not finite");
    vec2 x = d;
    for (int it = 0; it < max_iter; ++it) {
      Eigen::Matrix<Scalar, 2, 2> J;
      const vec2 r = distort(x, &J) - d;
      const Scalar det = J.determinant();
      if (r.norm() <= tol) {
        // A root past the fold of the polynomial (where the radial map decreases, or the
        // image is point-mirrored: both eigenvalues of J negative, det > 0 but trace < 0) is
        // not a point the camera can see.
        if (!(det > Scalar(0)) || !(J.trace() > Scalar(0))) break;
        n = x;
        return status::success();
      }
      if (!(std::abs(det) > Scalar(1e-6))) break;
      x -= J.inverse() * r;  // 2x2 fixed-size inverse: closed form, no allocation
      if (!x.allFinite()) break;
    }
    return status(errc::not_converged, "undistort: Newton iteration did not converge");
  }

  /// Projects a camera-frame point. Fails (outputs untouched) when Z <= 0 or a value is not
  /// finite. `J_point` receives d(u,v)/d(X,Y,Z), `J_params` d(u,v)/d(fx fy cx cy k1 k2 p1 p2).
  status project(const vec3& P, vec2& uv, jac_point_t* J_point = nullptr,
                 jac_params_t* J_params = nullptr) const noexcept {
    if (!P.allFinite()) return status(errc::not_finite, "project: the point is not finite");
    if (!(P.z() > Scalar(0))) return status(errc::invalid_argument, "project: point behind camera");
    const Scalar iz = Scalar(1) / P.z();
    const vec2 n(P.x() * iz, P.y() * iz);
    Eigen::Matrix<Scalar, 2, 2> Jd;
    const vec2 d = distort(n, J_point != nullptr ? &Jd : nullptr);
    if (J_point != nullptr) {
      Eigen::Matrix<Scalar, 2, 3> Jn;
      Jn << iz, Scalar(0), -n.x() * iz, Scalar(0), iz, -n.y() * iz;
      Eigen::Matrix<Scalar, 2, 2> Jd_scaled = Jd;
      Jd_scaled.row(0) *= fx;
      Jd_scaled.row(1) *= fy;
      *J_point = Jd_scaled * Jn;
    }
    if (J_params != nullptr) {
      const Scalar x = n.x(), y = n.y(), r2 = x * x + y * y, r4 = r2 * r2;
      J_params->setZero();
      (*J_params)(0, 0) = d.x();
      (*J_params)(1, 1) = d.y();
      (*J_params)(0, 2) = Scalar(1);
      (*J_params)(1, 3) = Scalar(1);
      (*J_params)(0, 4) = fx * x * r2;
      (*J_params)(1, 4) = fy * y * r2;
      (*J_params)(0, 5) = fx * x * r4;
      (*J_params)(1, 5) = fy * y * r4;
      (*J_params)(0, 6) = fx * Scalar(2) * x * y;
      (*J_params)(1, 6) = fy * (r2 + Scalar(2) * y * y);
      (*J_params)(0, 7) = fx * (r2 + Scalar(2) * x * x);
      (*J_params)(1, 7) = fy * Scalar(2) * x * y;
    }
    uv = vec2(fx * d.x() + cx, fy * d.y() + cy);
    return status::success();
  }

  /// Unprojects a pixel to a unit-norm bearing in the camera frame (iterative undistortion).
  /// `not_converged` leaves `bearing` untouched.
  status unproject(const vec2& uv, vec3& bearing) const noexcept {
    if (!uv.allFinite()) return status(errc::not_finite, "unproject: the pixel is not finite");
    const vec2 d((uv.x() - cx) / fx, (uv.y() - cy) / fy);
    vec2 n;
    QUADNAV_TRY(undistort(d, n));
    bearing = vec3(n.x(), n.y(), Scalar(1)).normalized();
    return status::success();
  }

  /// A residual tolerance in normalized units (1e-6 px for a 500 px focal length in double).
  static constexpr Scalar default_tolerance() noexcept {
    return sizeof(Scalar) >= 8 ? Scalar(1e-12) : Scalar(2e-6);
  }
};

using pinhole_radtan_f = pinhole_radtan<float>;
using pinhole_radtan_d = pinhole_radtan<double>;

}  // namespace quadnav::camera
