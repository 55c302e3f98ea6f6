/// @file
/// A calibrated camera chosen at run time: the model kind, its eight parameters, the image size
/// and the camera's pose on the body. `any_camera<Scalar>` dispatches to `pinhole_radtan` or
/// `equidistant` without virtual calls or allocation.
#pragma once

#include <string>

#include <Eigen/Core>
#include <Eigen/Geometry>

#include "quadnav/camera/equidistant.hpp"
#include "quadnav/camera/pinhole_radtan.hpp"
#include "quadnav/core/status.hpp"

namespace quadnav::camera {

/// The projection models quadnav reads from EuRoC and Kalibr files.
enum class model_kind : unsigned char {
  pinhole_radtan,  ///< Kalibr pinhole-radtan, EuRoC "radial-tangential": k1 k2 p1 p2
  equidistant,     ///< Kalibr pinhole-equi, EuRoC "equidistant": k1 k2 k3 k4
};

constexpr const char* to_string(model_kind k) noexcept {
  return k == model_kind::pinhole_radtan ? "pinhole-radtan" : "pinhole-equi";
}

/// A camera model of either kind with one parameter vector (fx fy cx cy d0 d1 d2 d3).
template <class Scalar>
struct any_camera {
  using vec2 = Eigen::Matrix<Scalar, 2, 1>;
  using vec3 = Eigen::Matrix<Scalar, 3, 1>;
  using params_t = Eigen::Matrix<Scalar, 8, 1>;
  using jac_point_t = Eigen::Matrix<Scalar, 2, 3>;
  using jac_params_t = Eigen::Matrix<Scalar, 2, 8>;

  model_kind kind = model_kind::pinhole_radtan;
  params_t params = (params_t() << 1, 1, 0, 0, 0, 0, 0, 0).finished();

  any_camera() = default;
  any_camera(model_kind k, const params_t& p) noexcept : kind(k), params(p) {}
  explicit any_camera(const pinhole_radtan<Scalar>& c) noexcept
      : kind(model_kind::pinhole_radtan), params(c.params()) {}
  explicit any_camera(const equidistant<Scalar>& c) noexcept
      : kind(model_kind::equidistant), params(c.params()) {}

  pinhole_radtan<Scalar> as_radtan() const noexcept {
    return pinhole_radtan<Scalar>::from_params(params);
  }
  equidistant<Scalar> as_equidistant() const noexcept {
    return equidistant<Scalar>::from_params(params);
  }
  template <class Other>
  any_camera<Other> cast() const noexcept {
    return any_camera<Other>(kind, params.template cast<Other>());
  }

  status validate() const noexcept {
    return kind == model_kind::pinhole_radtan ? as_radtan().validate()
                                              : as_equidistant().validate();
  }
  /// See pinhole_radtan::project / equidistant::project.
  status project(const vec3& P, vec2& uv, jac_point_t* J_point = nullptr,
                 jac_params_t* J_params = nullptr) const noexcept {
    return kind == model_kind::pinhole_radtan ? as_radtan().project(P, uv, J_point, J_params)
                                              : as_equidistant().project(P, uv, J_point, J_params);
  }
  /// See pinhole_radtan::unproject / equidistant::unproject (unit bearing).
  status unproject(const vec2& uv, vec3& bearing) const noexcept {
    return kind == model_kind::pinhole_radtan ? as_radtan().unproject(uv, bearing)
                                              : as_equidistant().unproject(uv, bearing);
  }
};

/// One camera as a calibration file describes it.
struct camera_calibration {
  std::string name;          ///< "cam0", "cam1" or the file's comment
  any_camera<double> model;  ///< projection model and intrinsics
  int width = 0;             ///< image size in pixels
  int height = 0;
  Eigen::Isometry3d body_T_cam = Eigen::Isometry3d::Identity();  ///< EuRoC T_BS, Kalibr T_imu_cam
  double rate_hz = 0.0;                                          ///< 0 when the file does not say
};

/// A stereo pair: both cameras and the pose of camera 0 in camera 1 (x_1 = cam1_T_cam0 x_0).
struct stereo_calibration {
  camera_calibration cam0, cam1;
  Eigen::Isometry3d cam1_T_cam0 = Eigen::Isometry3d::Identity();
};

}  // namespace quadnav::camera
