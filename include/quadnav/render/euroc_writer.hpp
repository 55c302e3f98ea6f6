/// @file
/// Text files of an EuRoC-format folder (ASL layout, Burri et al., IJRR 2016) for rendered
/// sequences: a camera's `sensor.yaml` and `data.csv`, the IMU's `sensor.yaml`, `body.yaml`.
/// The camera yaml is the subset `camera::read_euroc_sensor_yaml` reads (tested both ways).
/// Images themselves are encoded by the caller (PNG through OpenCV imgcodecs in the CLI),
/// which keeps this header free of imgcodecs. Set-up code: these functions allocate and do I/O.
#pragma once

#include <cinttypes>
#include <cstdint>
#include <cstdio>
#include <string>
#include <vector>

#include <Eigen/Geometry>

#include "quadnav/camera/camera.hpp"
#include "quadnav/core/status.hpp"
#include "quadnav/imu/imu_model.hpp"

namespace quadnav::render {

namespace detail {

inline void write_matrix_rows(std::FILE* f, const Eigen::Matrix4d& M) {
  std::fprintf(f, "T_BS:\n  cols: 4\n  rows: 4\n  data: [");
  for (int r = 0; r < 4; ++r) {
    for (int c = 0; c < 4; ++c) {
      std::fprintf(f, "%.17g%s", M(r, c), (r == 3 && c == 3) ? "]\n" : ", ");
    }
    if (r < 3) std::fprintf(f, "\n         ");
  }
}

inline status close_file(std::FILE* f, const char* what) {
  const bool bad = std::ferror(f) != 0;
  if (std::fclose(f) != 0 || bad) return status(errc::io_error, what);
  return status::success();
}

}  // namespace detail

/// Writes an EuRoC camera `sensor.yaml`: T_BS = body_T_cam, rate, resolution, pinhole
/// intrinsics and the distortion model (radial-tangential or equidistant) with its coefficients.
inline status write_euroc_camera_yaml(const std::string& path, const camera::camera_calibration& c,
                                      const char* comment = "quadnav rendered camera") {
  std::FILE* f = std::fopen(path.c_str(), "wb");
  if (f == nullptr)
    return status(errc::io_error, "write_euroc_camera_yaml: cannot create the file");
  std::fprintf(f, "%%YAML:1.0\n# General sensor definitions.\nsensor_type: camera\ncomment: %s\n\n",
               comment);
  std::fprintf(f, "# Sensor extrinsics wrt. the body-frame.\n");
  detail::write_matrix_rows(f, c.body_T_cam.matrix());
  const auto& p = c.model.params;
  std::fprintf(f, "\n# Camera specific definitions.\nrate_hz: %.17g\nresolution: [%d, %d]\n",
               c.rate_hz, c.width, c.height);
  std::fprintf(f,
               "camera_model: pinhole\nintrinsics: [%.17g, %.17g, %.17g, %.17g] #fu, fv, cu, cv\n",
               p[0], p[1], p[2], p[3]);
  std::fprintf(
      f, "distortion_model: %s\ndistortion_coefficients: [%.17g, %.17g, %.17g, %.17g]\n",
      c.model.kind == camera::model_kind::pinhole_radtan ? "radial-tangential" : "equidistant",
      p[4], p[5], p[6], p[7]);
  return detail::close_file(f, "write_euroc_camera_yaml: write failed");
}

/// Writes an EuRoC IMU `sensor.yaml` (T_BS = identity: the IMU is the body frame) with the
/// continuous-time noise densities (Kalibr units).
inline status write_euroc_imu_yaml(const std::string& path, double rate_hz,
                                   const imu::noise_densities<double>& d) {
  std::FILE* f = std::fopen(path.c_str(), "wb");
  if (f == nullptr) return status(errc::io_error, "write_euroc_imu_yaml: cannot create the file");
  std::fprintf(f, "%%YAML:1.0\nsensor_type: imu\ncomment: quadnav simulated Go1 IMU (eq. 13)\n\n");
  detail::write_matrix_rows(f, Eigen::Matrix4d::Identity());
  std::fprintf(f, "rate_hz: %.17g\n\n", rate_hz);
  std::fprintf(f, "gyroscope_noise_density: %.17g     # [ rad / s / sqrt(Hz) ]\n",
               d.gyro_noise_density);
  std::fprintf(f, "gyroscope_random_walk: %.17g       # [ rad / s^2 / sqrt(Hz) ]\n",
               d.gyro_random_walk);
  std::fprintf(f, "accelerometer_noise_density: %.17g  # [ m / s^2 / sqrt(Hz) ]\n",
               d.accel_noise_density);
  std::fprintf(f, "accelerometer_random_walk: %.17g    # [ m / s^3 / sqrt(Hz) ]\n",
               d.accel_random_walk);
  return detail::close_file(f, "write_euroc_imu_yaml: write failed");
}

/// Writes `body.yaml`.
inline status write_euroc_body_yaml(const std::string& path) {
  std::FILE* f = std::fopen(path.c_str(), "wb");
  if (f == nullptr) return status(errc::io_error, "write_euroc_body_yaml: cannot create the file");
  std::fprintf(f, "%%YAML:1.0\ncomment: quadnav simulated Go1 (body frame = IMU frame)\n");
  return detail::close_file(f, "write_euroc_body_yaml: write failed");
}

/// Writes a camera's `data.csv`: one `<t_ns>,<t_ns>.png` line per frame time.
inline status write_euroc_camera_csv(const std::string& path,
                                     const std::vector<std::int64_t>& t_ns) {
  std::FILE* f = std::fopen(path.c_str(), "wb");
  if (f == nullptr) return status(errc::io_error, "write_euroc_camera_csv: cannot create the file");
  std::fprintf(f, "#timestamp [ns],filename\n");
  for (const std::int64_t t : t_ns) std::fprintf(f, "%" PRId64 ",%" PRId64 ".png\n", t, t);
  return detail::close_file(f, "write_euroc_camera_csv: write failed");
}

}  // namespace quadnav::render
