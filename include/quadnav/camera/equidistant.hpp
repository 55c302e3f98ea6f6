/// @file
/// Equidistant fisheye camera: Kalibr's `pinhole-equi` (the same model as OpenCV's `fisheye`
/// module), used for wide-angle cameras such as the Unitree Go1's.
///
/// Model (Kannala and Brandt, PAMI 2006, eq. 6, with four coefficients). A camera-frame point
/// P = (X, Y, Z) with rho = sqrt(X^2 + Y^2) has the angle theta = atan2(rho, Z) from the optical
/// axis, and
///
///     theta_d = theta (1 + k1 theta^2 + k2 theta^4 + k3 theta^6 + k4 theta^8)
///     x_d = theta_d X / rho,   y_d = theta_d Y / rho,   u = fx x_d + cx,   v = fy y_d + cy.
///
/// Points up to (and past) 90 degrees from the axis project as long as theta_d grows with theta
/// there. Nothing here allocates or throws.
#pragma once

#include <cmath>

#include <Eigen/Core>

#include "quadnav/core/status.hpp"

namespace quadnav::camera {

/// Equidistant (Kannala-Brandt k1..k4) fisheye camera.
template <class Scalar>
struct equidistant {
  using scalar = Scalar;
  using vec2 = Eigen::Matrix<Scalar, 2, 1>;
  using vec3 = Eigen::Matrix<Scalar, 3, 1>;
  static constexpr int num_params = 8;  ///< fx fy cx cy k1 k2 k3 k4
  using params_t = Eigen::Matrix<Scalar, num_params, 1>;
  using jac_point_t = Eigen::Matrix<Scalar, 2, 3>;
  using jac_params_t = Eigen::Matrix<Scalar, 2, num_params>;
  static constexpr const char* name = "pinhole-equi";

  Scalar fx = Scalar(1), fy = Scalar(1), cx = Scalar(0), cy = Scalar(0);
  Scalar k1 = Scalar(0), k2 = Scalar(0), k3 = Scalar(0), k4 = Scalar(0);
  /// Largest angle from the axis accepted by project() (radians); defaults to 100 degrees.
  Scalar max_theta = Scalar(1.7453292519943295);

  params_t params() const noexcept {
    params_t p;
    p << fx, fy, cx, cy, k1, k2, k3, k4;
    return p;
  }
  static equidistant from_params(const params_t& p) noexcept {
    equidistant c;
    c.fx = p[0], c.fy = p[1], c.cx = p[2], c.cy = p[3];
    c.k1 = p[4], c.k2 = p[5], c.k3 = p[6], c.k4 = p[7];
    return c;
  }
  template <class Other>
  equidistant<Other> cast() const noexcept {
    equidistant<Other> c;
    c.fx = Other(fx), c.fy = Other(fy), c.cx = Other(cx), c.cy = Other(cy);
    c.k1 = Other(k1), c.k2 = Other(k2), c.k3 = Other(k3), c.k4 = Other(k4);
    c.max_theta = Other(max_theta);
    return c;
  }

  status validate() const noexcept {
    if (!params().allFinite() || !std::isfinite(max_theta)) {
      return status(errc::not_finite, "a camera parameter is not finite");
    }
    if (!(fx > Scalar(0) && fy > Scalar(0))) {
      return status(errc::invalid_argument, "focal lengths must be positive");
    }
    return status::success();
  }

  /// theta_d(theta) and its derivative.
  Scalar distort_angle(Scalar theta, Scalar* derivative = nullptr) const noexcept {
    const Scalar t2 = theta * theta;
    const Scalar poly = Scalar(1) + t2 * (k1 + t2 * (k2 + t2 * (k3 + t2 * k4)));
    if (derivative != nullptr) {
      *derivative =
          Scalar(1) + t2 * (Scalar(3) * k1 +
                            t2 * (Scalar(5) * k2 + t2 * (Scalar(7) * k3 + t2 * Scalar(9) * k4)));
    }
    return theta * poly;
  }

  /// Projects a camera-frame point; fails (outputs untouched) for a non-finite point, the
  /// origin, an angle above `max_theta` or where theta_d stops increasing. `J_point` receives
  /// d(u,v)/d(X,Y,Z), `J_params` d(u,v)/d(fx fy cx cy k1 k2 k3 k4).
  status project(const vec3& P, vec2& uv, jac_point_t* J_point = nullptr,
                 jac_params_t* J_params = nullptr) const noexcept {
    if (!P.allFinite()) return status(errc::not_finite, "project: the point is not finite");
    const Scalar X = P.x(), Y = P.y(), Z = P.z();
    const Scalar rho2 = X * X + Y * Y;
    const Scalar rho = std::sqrt(rho2);
    const Scalar n2 = rho2 + Z * Z;
    if (!(n2 > Scalar(0))) return status(errc::invalid_argument, "project: point at the centre");
    const Scalar theta = std::atan2(rho, Z);
    if (!(theta <= max_theta)) return status(errc::invalid_argument, "project: outside the field");
    Scalar dtd = Scalar(0);
    const Scalar td = distort_angle(theta, &dtd);
    if (!(dtd > Scalar(0))) {
      return status(errc::invalid_argument, "project: beyond the monotonic part of the model");
    }
    // s = theta_d / rho; near the axis use its series s = 1/Z + (k1 - 1/3) rho^2 / Z^3.
    const bool near_axis = Z > Scalar(0) && rho < small() * Z;
    Scalar s, s_rho_over_rho;  // s and (ds/drho) / rho
    if (near_axis) {
      const Scalar iz = Scalar(1) / Z;
      const Scalar c = k1 - Scalar(1) / Scalar(3);
      s = iz + c * rho2 * iz * iz * iz;
      s_rho_over_rho = Scalar(2) * c * iz * iz * iz;
    } else {
      s = td / rho;
      s_rho_over_rho = (dtd * Z / n2 * rho - td) / (rho2 * rho);
    }
    const vec2 d(s * X, s * Y);
    if (J_point != nullptr) {
      // ds/dZ = theta_d' dtheta/dZ / rho = -theta_d' / n2 (also the series' value near the axis).
      const Scalar s_z = -dtd / n2;
      const Scalar sx = s_rho_over_rho * X, sy = s_rho_over_rho * Y;
      Eigen::Matrix<Scalar, 2, 3> Jd;
      Jd << s + X * sx, X * sy, X * s_z, Y * sx, s + Y * sy, Y * s_z;
      Jd.row(0) *= fx;
      Jd.row(1) *= fy;
      *J_point = Jd;
    }
    if (J_params != nullptr) {
      // d(x_d)/dk_i = theta^(2i+1) X / rho = theta^(2i) * (theta / rho) X.
      const Scalar t_over_rho = near_axis ? Scalar(1) / Z : theta / rho;
      const Scalar t2 = theta * theta;
      J_params->setZero();
      (*J_params)(0, 0) = d.x();
      (*J_params)(1, 1) = d.y();
      (*J_params)(0, 2) = Scalar(1);
      (*J_params)(1, 3) = Scalar(1);
      Scalar tp = t2;
      for (int i = 0; i < 4; ++i) {
        (*J_params)(0, 4 + i) = fx * tp * t_over_rho * X;
        (*J_params)(1, 4 + i) = fy * tp * t_over_rho * Y;
        tp *= t2;
      }
    }
    uv = vec2(fx * d.x() + cx, fy * d.y() + cy);
    return status::success();
  }

  /// Unprojects a pixel to a unit bearing: Newton's method on theta_d(theta) = r_d from
  /// theta = r_d. `not_converged` (bearing untouched) when it fails to reach `tol` in
  /// `max_iter` steps or leaves [0, max_theta].
  status unproject(const vec2& uv, vec3& bearing, int max_iter = 20,
                   Scalar tol = default_tolerance()) const noexcept {
    if (!uv.allFinite()) return status(errc::not_finite, "unproject: the pixel is not finite");
    const Scalar xd = (uv.x() - cx) / fx, yd = (uv.y() - cy) / fy;
    const Scalar rd = std::sqrt(xd * xd + yd * yd);
    if (rd < small()) {
      bearing = vec3(xd, yd, Scalar(1)).normalized();
      return status::success();
    }
    Scalar theta = rd;
    bool ok = false;
    for (int it = 0; it < max_iter; ++it) {
      Scalar dtd;
      const Scalar r = distort_angle(theta, &dtd) - rd;
      if (std::abs(r) <= tol) {
        ok = true;
        break;
      }
      if (!(dtd > Scalar(1e-6))) break;
      theta -= r / dtd;
      if (!(theta >= Scalar(0) && theta <= max_theta)) break;
    }
    if (!ok) return status(errc::not_converged, "unproject: Newton iteration did not converge");
    const Scalar st = std::sin(theta);
    bearing = vec3(st * xd / rd, st * yd / rd, std::cos(theta));
    return status::success();
  }

  static constexpr Scalar default_tolerance() noexcept {
    return sizeof(Scalar) >= 8 ? Scalar(1e-12) : Scalar(2e-6);
  }
  static constexpr Scalar small() noexcept {
    return sizeof(Scalar) >= 8 ? Scalar(1e-7) : Scalar(1e-3);
  }
};

using equidistant_f = equidistant<float>;
using equidistant_d = equidistant<double>;

}  // namespace quadnav::camera
