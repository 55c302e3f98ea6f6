// The invariants shared by the calibration-reader targets (camera/calibration.hpp).
#pragma once

#include <cmath>
#include <string>

#include <Eigen/Geometry>

#include "fuzz_common.hpp"
#include "quadnav/camera/calibration.hpp"

namespace quadnav_fuzz {

inline bool is_rigid(const Eigen::Isometry3d& T) {
  const Eigen::Matrix3d R = T.linear();
  return T.matrix().allFinite() &&
         (R.transpose() * R - Eigen::Matrix3d::Identity()).cwiseAbs().maxCoeff() < 1e-9 &&
         R.determinant() > 0.0 && T.matrix().row(3).isApprox(Eigen::RowVector4d(0, 0, 0, 1));
}

inline void check_camera(const quadnav::camera::camera_calibration& c) {
  QUADNAV_FUZZ_CHECK(c.width >= 2 && c.width <= 32767 && c.height >= 2 && c.height <= 32767);
  QUADNAV_FUZZ_CHECK(c.model.validate().ok());
  QUADNAV_FUZZ_CHECK(c.model.params.allFinite());
  QUADNAV_FUZZ_CHECK(is_rigid(c.body_T_cam));
  QUADNAV_FUZZ_CHECK(c.rate_hz == 0.0 || (c.rate_hz > 0.0 && std::isfinite(c.rate_hz)));
}

/// A failure: a status with a message and a diagnostic "<name>:<line>: <what>" (or
/// "<name>: <what>" for a whole-file problem) naming a line of the input.
inline void check_failure(const quadnav::status& s, const std::string& diag,
                          const std::string& name, std::size_t max_line) {
  QUADNAV_FUZZ_CHECK(!s.ok() && s.message()[0] != '\0');
  QUADNAV_FUZZ_CHECK(names_line(diag.c_str(), name, max_line) || names_file(diag.c_str(), name));
}

/// Lines as the YAML parser numbers them (the text after a final '\n' is one more line).
inline std::size_t yaml_lines(std::string_view text) {
  std::size_t n = 1;
  for (char c : text) n += c == '\n' ? 1u : 0u;
  return n;
}

}  // namespace quadnav_fuzz
