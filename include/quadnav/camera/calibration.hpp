/// @file
/// Calibration readers: EuRoC `sensor.yaml` (one camera) and Kalibr camchain files (a stereo
/// pair). `read_*` read a file, `parse_*` the same bytes held in memory. Set-up time only: these
/// functions allocate and read files. They never throw; a bad file gives a
/// `parse_error`/`io_error`/`invalid_argument` status and, through the optional `diagnostic`, a
/// sentence of the form `"<file>:<line>: <what>"`.
///
/// EuRoC (Burri et al., IJRR 2016): `T_BS` (`rows`, `cols`, `data`: the camera pose in the body
/// frame, row-major 4x4), `resolution: [w, h]`, `camera_model: pinhole`, `intrinsics:
/// [fu, fv, cu, cv]`, `distortion_model: radial-tangential | equidistant`,
/// `distortion_coefficients: [4]`, `rate_hz`.
/// Kalibr (Furgale et al., IROS 2013; camchain format of the Kalibr wiki): `camN:` maps with
/// `T_cam_imu` (IMU to camera; some files, such as EuRoC's, give `T_imu_cam` instead),
/// optional `T_cn_cnm1` (camera n-1 to camera n), `camera_model: pinhole`, `intrinsics`,
/// `distortion_model: radtan | equidistant | equi`, `distortion_coeffs`, `resolution`.
#pragma once

#include <cmath>
#include <fstream>
#include <sstream>
#include <string>
#include <string_view>

#include <Eigen/Core>
#include <Eigen/Geometry>
#include <Eigen/SVD>

#include "quadnav/camera/camera.hpp"
#include "quadnav/camera/detail/yaml_lite.hpp"
#include "quadnav/core/status.hpp"

namespace quadnav::camera {

namespace detail {

struct reader_ctx {
  std::string file;
  std::string* diagnostic;
  status fail(errc code, int line, const std::string& what, const char* message) const {
    if (diagnostic != nullptr) {
      *diagnostic =
          file + ":" + (line > 0 ? std::to_string(line) + ":" : std::string()) + " " + what;
    }
    return status(code, message);
  }
};

inline status read_text(const reader_ctx& ctx, std::string& text) {
  std::ifstream in(ctx.file, std::ios::binary);
  if (!in) return ctx.fail(errc::io_error, 0, "cannot open the file", "cannot open the file");
  std::ostringstream ss;
  ss << in.rdbuf();
  text = ss.str();
  return status::success();
}

/// Parses the YAML text of a calibration file; the root must be a map.
inline status parse_text(const reader_ctx& ctx, std::string_view text, yaml_node& root) {
  if (text.empty()) return ctx.fail(errc::empty_input, 0, "the file is empty", "the file is empty");
  yaml_parser parser;
  yaml_error err;
  if (!parser.parse(std::string(text), root, err).ok()) {
    return ctx.fail(errc::parse_error, err.line, err.message, "malformed YAML in a calibration");
  }
  if (!root.is_map()) {
    return ctx.fail(errc::parse_error, root.line, "the document is not a map",
                    "malformed calibration file");
  }
  return status::success();
}

inline status get_member(const reader_ctx& ctx, const yaml_node& map, const char* key,
                         const yaml_node*& out) {
  out = map.find(key);
  if (out == nullptr) {
    return ctx.fail(errc::parse_error, map.line, std::string("missing key '") + key + "'",
                    "a calibration key is missing");
  }
  return status::success();
}

/// A flow/block sequence of exactly `n` numbers (n < 0: any count, stored in `v`).
inline status get_numbers(const reader_ctx& ctx, const yaml_node& node, const char* key, int n,
                          std::vector<double>& v) {
  if (!node.is_sequence()) {
    return ctx.fail(errc::parse_error, node.line, std::string("'") + key + "' is not a sequence",
                    "a calibration value has the wrong shape");
  }
  v.clear();
  for (const yaml_node& item : node.items) {
    double d = 0.0;
    if (!to_double(item, d)) {
      return ctx.fail(errc::parse_error, item.line,
                      std::string("'") + key + "' holds a value that is not a finite number",
                      "a calibration value is not a number");
    }
    v.push_back(d);
  }
  if (n >= 0 && static_cast<int>(v.size()) != n) {
    return ctx.fail(errc::parse_error, node.line,
                    std::string("'") + key + "' needs " + std::to_string(n) + " numbers, has " +
                        std::to_string(v.size()),
                    "a calibration value has the wrong length");
  }
  return status::success();
}

/// A 4x4 rigid transform from a sequence of 4 rows (Kalibr) or 16 numbers (flat).
inline status get_transform_rows(const reader_ctx& ctx, const yaml_node& node, const char* key,
                                 Eigen::Isometry3d& T);

inline status to_isometry(const reader_ctx& ctx, const Eigen::Matrix4d& M, int line,
                          const char* key, Eigen::Isometry3d& T) {
  const Eigen::Matrix3d R = M.topLeftCorner<3, 3>();
  const double ortho = (R.transpose() * R - Eigen::Matrix3d::Identity()).norm();
  const Eigen::RowVector4d last = M.row(3);
  if (!(ortho < 1e-4) || !(R.determinant() > 0.0) ||
      !((last - Eigen::RowVector4d(0, 0, 0, 1)).norm() < 1e-9)) {
    return ctx.fail(errc::invalid_argument, line,
                    std::string("'") + key + "' is not a rigid transform (rotation error " +
                        std::to_string(ortho) + ")",
                    "a calibration transform is not rigid");
  }
  // Project onto SO(3): the nearest rotation (removes the rounding of printed matrices).
  Eigen::JacobiSVD<Eigen::Matrix3d> svd(R, Eigen::ComputeFullU | Eigen::ComputeFullV);
  T = Eigen::Isometry3d::Identity();
  T.linear() = svd.matrixU() * svd.matrixV().transpose();
  T.translation() = M.topRightCorner<3, 1>();
  return status::success();
}

inline status get_transform_rows(const reader_ctx& ctx, const yaml_node& node, const char* key,
                                 Eigen::Isometry3d& T) {
  Eigen::Matrix4d M;
  if (!node.is_sequence() || node.items.size() != 4) {
    return ctx.fail(errc::parse_error, node.line,
                    std::string("'") + key + "' needs 4 rows of 4 numbers",
                    "a calibration transform has the wrong shape");
  }
  std::vector<double> row;
  for (int r = 0; r < 4; ++r) {
    QUADNAV_TRY(get_numbers(ctx, node.items[static_cast<std::size_t>(r)], key, 4, row));
    for (int c = 0; c < 4; ++c) M(r, c) = row[static_cast<std::size_t>(c)];
  }
  return to_isometry(ctx, M, node.line, key, T);
}

inline status get_model(const reader_ctx& ctx, const yaml_node& map, const char* camera_key,
                        const char* dist_model_key, const char* dist_coeffs_key,
                        camera_calibration& cam) {
  const yaml_node* n = nullptr;
  QUADNAV_TRY(get_member(ctx, map, camera_key, n));
  if (!n->is_scalar() || n->value != "pinhole") {
    return ctx.fail(errc::unsupported_format, n->line,
                    std::string("camera model '") + n->value + "' is not supported (pinhole only)",
                    "unsupported camera model");
  }
  // The distortion model and coefficients may be absent (an already rectified data set):
  // no distortion. `none` is accepted as a model name too.
  std::string dm = "none";
  const yaml_node* dmn = map.find(dist_model_key);
  const bool explicit_none = dmn != nullptr && dmn->is_scalar() && dmn->value == "none";
  if (dmn != nullptr) {
    if (!dmn->is_scalar() && dmn->kind != yaml_node::kind_t::null) {
      return ctx.fail(errc::parse_error, dmn->line,
                      std::string("'") + dist_model_key + "' is not a name",
                      "unsupported distortion model");
    }
    if (dmn->is_scalar()) dm = dmn->value;
  }
  model_kind kind;
  if (dm == "radial-tangential" || dm == "radtan" || dm == "plumb_bob" || dm == "none" ||
      dm.empty()) {
    kind = model_kind::pinhole_radtan;
  } else if (dm == "equidistant" || dm == "equi" || dm == "fisheye") {
    kind = model_kind::equidistant;
  } else {
    return ctx.fail(errc::unsupported_format, dmn->line,
                    "distortion model '" + dm + "' is not supported (radtan, equidistant, none)",
                    "unsupported distortion model");
  }
  std::vector<double> intr, dist;
  QUADNAV_TRY(get_member(ctx, map, "intrinsics", n));
  QUADNAV_TRY(get_numbers(ctx, *n, "intrinsics", 4, intr));
  if (const yaml_node* dn = map.find(dist_coeffs_key)) {
    QUADNAV_TRY(get_numbers(ctx, *dn, dist_coeffs_key, -1, dist));
    // radtan's optional k3 (OpenCV's 5-coefficient plumb_bob) only when it is zero
    if (dist.size() == 5 && kind == model_kind::pinhole_radtan && dist[4] == 0.0) dist.pop_back();
    if (!dist.empty() && dist.size() != 4) {
      return ctx.fail(errc::unsupported_format, dn->line,
                      std::string("'") + dist_coeffs_key + "' needs 4 numbers (or none), has " +
                          std::to_string(dist.size()) +
                          (dist.size() == 5 ? " (a non-zero k3 is not supported)" : ""),
                      "a calibration value has the wrong length");
    }
  }
  if (dist.empty()) dist.assign(4, 0.0);
  if (explicit_none && (dist[0] != 0.0 || dist[1] != 0.0 || dist[2] != 0.0 || dist[3] != 0.0)) {
    return ctx.fail(errc::invalid_argument, dmn->line,
                    "distortion model 'none' with non-zero distortion coefficients",
                    "distortion coefficients without a model");
  }
  std::vector<double> res;
  const yaml_node* rn = nullptr;
  QUADNAV_TRY(get_member(ctx, map, "resolution", rn));
  QUADNAV_TRY(get_numbers(ctx, *rn, "resolution", 2, res));
  if (!(res[0] >= 2 && res[1] >= 2 && res[0] <= 32767 && res[1] <= 32767) ||
      res[0] != std::floor(res[0]) || res[1] != std::floor(res[1])) {
    return ctx.fail(errc::invalid_argument, rn->line,
                    "resolution must be two integers in [2, 32767]", "bad image resolution");
  }
  any_camera<double>::params_t p;
  p << intr[0], intr[1], intr[2], intr[3], dist[0], dist[1], dist[2], dist[3];
  any_camera<double> model(kind, p);
  if (!model.validate().ok()) {
    return ctx.fail(errc::invalid_argument, map.find("intrinsics")->line,
                    "focal lengths must be positive", "bad intrinsics");
  }
  cam.model = model;
  cam.width = static_cast<int>(res[0]);
  cam.height = static_cast<int>(res[1]);
  return status::success();
}

/// `T_BS` of a sensor.yaml root: a map with `data` (16 numbers, row-major; `rows`/`cols` 4 when
/// present) or a sequence of 4 rows of 4.
inline status get_T_BS(const reader_ctx& ctx, const yaml_node& root, Eigen::Isometry3d& body_T_s) {
  const yaml_node* tbs = nullptr;
  QUADNAV_TRY(get_member(ctx, root, "T_BS", tbs));
  if (tbs->is_map()) {
    const yaml_node* data = nullptr;
    QUADNAV_TRY(get_member(ctx, *tbs, "data", data));
    std::vector<double> v, rc;
    for (const char* k : {"rows", "cols"}) {
      const yaml_node* d = tbs->find(k);
      double x = 0.0;
      if (d != nullptr && (!to_double(*d, x) || x != 4.0)) {
        return ctx.fail(errc::parse_error, d->line, std::string("T_BS ") + k + " must be 4",
                        "T_BS is not 4x4");
      }
    }
    QUADNAV_TRY(get_numbers(ctx, *data, "T_BS.data", 16, v));
    Eigen::Matrix4d M;
    for (int r = 0; r < 4; ++r)
      for (int c = 0; c < 4; ++c) M(r, c) = v[static_cast<std::size_t>(4 * r + c)];
    QUADNAV_TRY(to_isometry(ctx, M, data->line, "T_BS", body_T_s));
  } else {
    QUADNAV_TRY(get_transform_rows(ctx, *tbs, "T_BS", body_T_s));
  }
  return status::success();
}

}  // namespace detail

/// Parses `T_BS` (the sensor's pose in the body frame) of any EuRoC `sensor.yaml` (camera, IMU,
/// Vicon, Leica, ...) held in memory; `path` is the file name the diagnostic gives. Allocates;
/// `diagnostic` as `read_euroc_sensor_yaml`'s.
inline expected<Eigen::Isometry3d> parse_sensor_T_BS(std::string_view text,
                                                     const std::string& path = "<text>",
                                                     std::string* diagnostic = nullptr) {
  const detail::reader_ctx ctx{path, diagnostic};
  detail::yaml_node root;
  QUADNAV_TRY(detail::parse_text(ctx, text, root));
  Eigen::Isometry3d T = Eigen::Isometry3d::Identity();
  QUADNAV_TRY(detail::get_T_BS(ctx, root, T));
  return T;
}

/// Parses an EuRoC `sensor.yaml` of a camera held in memory (`path` names it in the
/// diagnostic). Allocates; `diagnostic` (optional) receives `"<path>:<line>: <what>"` on failure.
inline expected<camera_calibration> parse_euroc_sensor_yaml(std::string_view text,
                                                            const std::string& path = "<text>",
                                                            std::string* diagnostic = nullptr) {
  const detail::reader_ctx ctx{path, diagnostic};
  detail::yaml_node root;
  QUADNAV_TRY(detail::parse_text(ctx, text, root));
  camera_calibration cam;
  const detail::yaml_node* n = nullptr;
  if ((n = root.find("sensor_type")) != nullptr && n->is_scalar() && n->value != "camera") {
    return ctx.fail(errc::unsupported_format, n->line,
                    "sensor_type is '" + n->value + "', not 'camera'", "not a camera sensor.yaml");
  }
  QUADNAV_TRY(detail::get_model(ctx, root, "camera_model", "distortion_model",
                                "distortion_coefficients", cam));
  QUADNAV_TRY(detail::get_T_BS(ctx, root, cam.body_T_cam));
  if ((n = root.find("rate_hz")) != nullptr) {
    double r = 0.0;
    if (!detail::to_double(*n, r) || !(r > 0.0)) {
      return ctx.fail(errc::parse_error, n->line, "rate_hz must be a positive number",
                      "bad rate_hz");
    }
    cam.rate_hz = r;
  }
  if ((n = root.find("comment")) != nullptr && n->is_scalar()) cam.name = n->value;
  return cam;
}

/// Parses cameras `cam0` and `cam1` of a Kalibr camchain (`camchain.yaml` or
/// `camchain-imucam.yaml`) held in memory (`path` names it in the diagnostic). `cam1_T_cam0`
/// comes from cam1's `T_cn_cnm1` when present, otherwise from the two cameras' IMU extrinsics.
/// `body_T_cam` is the camera pose in the IMU frame (identity for cam0 and `cam0_T_cam1` for cam1
/// when the file has no IMU extrinsics).
inline expected<stereo_calibration> parse_kalibr_camchain(std::string_view text,
                                                          const std::string& path = "<text>",
                                                          std::string* diagnostic = nullptr) {
  const detail::reader_ctx ctx{path, diagnostic};
  detail::yaml_node root;
  QUADNAV_TRY(detail::parse_text(ctx, text, root));
  stereo_calibration out;
  bool has_imu[2] = {false, false};
  bool has_cn = false;
  Eigen::Isometry3d cn_T_cnm1 = Eigen::Isometry3d::Identity();
  for (int i = 0; i < 2; ++i) {
    const char* key = i == 0 ? "cam0" : "cam1";
    const detail::yaml_node* cam = nullptr;
    QUADNAV_TRY(detail::get_member(ctx, root, key, cam));
    if (!cam->is_map()) {
      return ctx.fail(errc::parse_error, cam->line, std::string("'") + key + "' is not a map",
                      "malformed camchain");
    }
    camera_calibration& c = i == 0 ? out.cam0 : out.cam1;
    c.name = key;
    QUADNAV_TRY(
        detail::get_model(ctx, *cam, "camera_model", "distortion_model", "distortion_coeffs", c));
    if (const detail::yaml_node* t = cam->find("T_cam_imu")) {
      Eigen::Isometry3d cam_T_imu;
      QUADNAV_TRY(detail::get_transform_rows(ctx, *t, "T_cam_imu", cam_T_imu));
      c.body_T_cam = cam_T_imu.inverse();
      has_imu[i] = true;
    } else if (const detail::yaml_node* t2 = cam->find("T_imu_cam")) {
      QUADNAV_TRY(detail::get_transform_rows(ctx, *t2, "T_imu_cam", c.body_T_cam));
      has_imu[i] = true;
    }
    if (i == 1) {
      if (const detail::yaml_node* t = cam->find("T_cn_cnm1")) {
        QUADNAV_TRY(detail::get_transform_rows(ctx, *t, "T_cn_cnm1", cn_T_cnm1));
        has_cn = true;
      }
    }
  }
  if (has_cn) {
    out.cam1_T_cam0 = cn_T_cnm1;
    if (!has_imu[0]) out.cam0.body_T_cam = Eigen::Isometry3d::Identity();
    if (!has_imu[1]) out.cam1.body_T_cam = out.cam0.body_T_cam * cn_T_cnm1.inverse();
  } else if (has_imu[0] && has_imu[1]) {
    out.cam1_T_cam0 = out.cam1.body_T_cam.inverse() * out.cam0.body_T_cam;
  } else {
    return ctx.fail(errc::parse_error, root.find("cam1")->line,
                    "cam1 needs T_cn_cnm1, or both cameras need T_cam_imu/T_imu_cam",
                    "the stereo extrinsics are missing");
  }
  return out;
}

/// Reads `T_BS` of a `sensor.yaml` file (see `parse_sensor_T_BS`).
inline expected<Eigen::Isometry3d> read_sensor_T_BS(const std::string& path,
                                                    std::string* diagnostic = nullptr) {
  std::string text;
  QUADNAV_TRY(detail::read_text(detail::reader_ctx{path, diagnostic}, text));
  return parse_sensor_T_BS(text, path, diagnostic);
}

/// Reads an EuRoC camera `sensor.yaml` file (see `parse_euroc_sensor_yaml`).
inline expected<camera_calibration> read_euroc_sensor_yaml(const std::string& path,
                                                           std::string* diagnostic = nullptr) {
  std::string text;
  QUADNAV_TRY(detail::read_text(detail::reader_ctx{path, diagnostic}, text));
  return parse_euroc_sensor_yaml(text, path, diagnostic);
}

/// Reads a Kalibr camchain file (see `parse_kalibr_camchain`).
inline expected<stereo_calibration> read_kalibr_camchain(const std::string& path,
                                                         std::string* diagnostic = nullptr) {
  std::string text;
  QUADNAV_TRY(detail::read_text(detail::reader_ctx{path, diagnostic}, text));
  return parse_kalibr_camchain(text, path, diagnostic);
}

/// The stereo calibration of an EuRoC folder's `cam0`/`cam1` `sensor.yaml` files (`mav0_dir`
/// is the folder holding cam0/ and cam1/): cam1_T_cam0 = T_BS1^-1 T_BS0.
inline expected<stereo_calibration> read_euroc_stereo(const std::string& mav0_dir,
                                                      std::string* diagnostic = nullptr) {
  auto c0 = read_euroc_sensor_yaml(mav0_dir + "/cam0/sensor.yaml", diagnostic);
  if (!c0) return c0.error();
  auto c1 = read_euroc_sensor_yaml(mav0_dir + "/cam1/sensor.yaml", diagnostic);
  if (!c1) return c1.error();
  stereo_calibration s;
  s.cam0 = *c0;
  s.cam1 = *c1;
  if (s.cam0.name.empty()) s.cam0.name = "cam0";
  if (s.cam1.name.empty()) s.cam1.name = "cam1";
  s.cam1_T_cam0 = s.cam1.body_T_cam.inverse() * s.cam0.body_T_cam;
  return s;
}

}  // namespace quadnav::camera
