/// @file
/// Reads the camera-IMU extrinsic `T_imu_cam` (camera to IMU) of one camera from a Kalibr
/// `camchain-imucam.yaml` (EuRoC's `kalibr_imucam_chain.yaml`), from a file or from its bytes in
/// memory (`parse_kalibr_T_imu_cam`). Allocation: none (stdio).
#pragma once

#include <Eigen/Core>
#include <Eigen/Geometry>
#include <cmath>
#include <cstdio>
#include <cstdlib>
#include <cstring>
#include <string_view>

#include "quadnav/core/detail/text_input.hpp"
#include "quadnav/core/status.hpp"
#include "quadnav/fusion/eskf.hpp"

namespace quadnav::fusion {

namespace detail {

/// The reader of `read_kalibr_T_imu_cam` over any fgets-style line source.
template <class Lines>
expected<rigid<double>> parse_kalibr_T_imu_cam_lines(Lines& lines, const char* cam) noexcept {
  char line[1024];
  bool in_cam = false, in_T = false;
  int row = 0;
  double m[4][4] = {};
  const std::size_t cam_len = std::strlen(cam);
  while (row < 4 && lines.gets(line, sizeof line)) {
    if (line[0] != ' ' && line[0] != '\t' && line[0] != '\n' && line[0] != '#') {
      in_cam = std::strncmp(line, cam, cam_len) == 0 && line[cam_len] == ':';
      in_T = false;
      continue;
    }
    if (!in_cam) continue;
    const char* p = line;
    while (*p == ' ' || *p == '\t') ++p;
    if (!in_T) {
      if (std::strncmp(p, "T_imu_cam:", 10) == 0) in_T = true;
      continue;
    }
    if (*p != '-') break;
    ++p;
    while (*p == ' ' || *p == '[') ++p;
    for (int c = 0; c < 4; ++c) {
      char* end = nullptr;
      m[row][c] = std::strtod(p, &end);
      if (end == p || !std::isfinite(m[row][c])) {
        return status(errc::parse_error, "kalibr imucam yaml: a T_imu_cam row needs 4 numbers");
      }
      p = end;
      while (*p == ' ' || *p == ',') ++p;
    }
    ++row;
  }
  if (row != 4)
    return status(errc::parse_error, "kalibr imucam yaml: camera or T_imu_cam not found");
  Eigen::Matrix3d R;
  for (int r = 0; r < 3; ++r)
    for (int c = 0; c < 3; ++c) R(r, c) = m[r][c];
  if ((R.transpose() * R - Eigen::Matrix3d::Identity()).cwiseAbs().maxCoeff() > 1e-3 ||
      R.determinant() < 0 || std::abs(m[3][0]) + std::abs(m[3][1]) + std::abs(m[3][2]) > 1e-9 ||
      std::abs(m[3][3] - 1.0) > 1e-9)
    return status(errc::parse_error, "kalibr imucam yaml: T_imu_cam is not a rigid transform");
  rigid<double> t;
  t.q = Eigen::Quaterniond(R).normalized();
  t.p = Eigen::Vector3d(m[0][3], m[1][3], m[2][3]);
  return t;
}

}  // namespace detail

/// The `T_imu_cam` matrix of camera `cam` ("cam0", "cam1", ...) of a camchain held in memory
/// (see `read_kalibr_T_imu_cam`).
inline expected<rigid<double>> parse_kalibr_T_imu_cam(std::string_view text,
                                                      const char* cam = "cam0") noexcept {
  quadnav::detail::memory_lines lines(text);
  return detail::parse_kalibr_T_imu_cam_lines(lines, cam);
}

/// The `T_imu_cam` matrix of camera `cam` ("cam0", "cam1", ...). Fails with `io_error`,
/// `parse_error` (camera or key missing, a row without 4 numbers, a rotation that is not
/// orthonormal within 1e-3, or a last row other than 0 0 0 1).
inline expected<rigid<double>> read_kalibr_T_imu_cam(const char* path,
                                                     const char* cam = "cam0") noexcept {
  std::FILE* f = std::fopen(path, "r");
  if (f == nullptr) return status(errc::io_error, "kalibr imucam yaml: cannot open the file");
  quadnav::detail::file_lines lines(f);
  auto r = detail::parse_kalibr_T_imu_cam_lines(lines, cam);
  std::fclose(f);
  return r;
}

}  // namespace quadnav::fusion
