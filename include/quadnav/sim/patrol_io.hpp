/// @file
/// Files of a simulated run (what `quadnav simulate` writes):
/// - `imu0.csv`: EuRoC/ASL IMU csv (`#timestamp [ns], w_RS_S_x..z [rad s^-1], a_RS_S_x..z [m s^-2]`),
///   readable by imu/euroc_reader.hpp;
/// - `groundtruth.csv` (EuRoC 17 columns: p, q, v and the TRUE biases) and `groundtruth_tum.txt`;
/// - `visual_poses_tum.txt`: the published visual poses at their exposure times (TUM);
/// - `visual_poses.csv`: every camera frame with its arrival time, validity and flags:
///   `t_meas_ns, t_arrival_ns, valid, flags, px, py, pz, qw, qx, qy, qz, camera_z`.
/// And one that `quadnav simulate --route FILE` reads: a route of `x y` waypoints
/// (`parse_route_points`).
/// These allocate and do I/O; they are not per-sample code.
#pragma once

#include <cinttypes>
#include <cmath>
#include <cstdio>
#include <string>
#include <string_view>
#include <vector>

#include "quadnav/core/status.hpp"
#include "quadnav/imu/imu_model.hpp"
#include "quadnav/metrics/trajectory_io.hpp"
#include "quadnav/sim/visual_pose_model.hpp"

namespace quadnav::sim {

/// Writes IMU samples as an EuRoC/ASL csv (17 significant digits).
inline status write_euroc_imu_csv(const std::string& path,
                                  const std::vector<imu::imu_sample<double>>& imu) {
  std::FILE* f = std::fopen(path.c_str(), "wb");
  if (f == nullptr) return status(errc::io_error, "write_euroc_imu_csv: cannot create the file");
  std::fprintf(f,
               "#timestamp [ns],w_RS_S_x [rad s^-1],w_RS_S_y [rad s^-1],w_RS_S_z [rad s^-1],"
               "a_RS_S_x [m s^-2],a_RS_S_y [m s^-2],a_RS_S_z [m s^-2]\n");
  for (const auto& s : imu) {
    std::fprintf(f, "%" PRId64 ",%.17g,%.17g,%.17g,%.17g,%.17g,%.17g\n", s.t_ns, s.gyro.x(),
                 s.gyro.y(), s.gyro.z(), s.accel.x(), s.accel.y(), s.accel.z());
  }
  const bool bad = std::ferror(f) != 0;
  if (std::fclose(f) != 0 || bad)
    return status(errc::io_error, "write_euroc_imu_csv: write failed");
  return status::success();
}

/// The valid visual poses as a trajectory stamped with their exposure times.
inline metrics::trajectory visual_trajectory(const std::vector<visual_pose_measurement>& v) {
  metrics::trajectory t;
  for (const auto& m : v) {
    if (!m.valid) continue;
    metrics::stamped_pose p;
    p.t = m.t_meas;
    p.p = m.p;
    p.q = m.q;
    t.poses.push_back(p);
  }
  return t;
}

/// Writes every camera frame with its arrival time, validity, flags and (optionally, one per
/// frame, else NaN) the camera height.
inline status write_visual_csv(const std::string& path,
                               const std::vector<visual_pose_measurement>& v,
                               const std::vector<double>& camera_height = {}) {
  std::FILE* f = std::fopen(path.c_str(), "wb");
  if (f == nullptr) return status(errc::io_error, "write_visual_csv: cannot create the file");
  std::fprintf(f,
               "#t_meas [ns],t_arrival [ns],valid,flags,p_x [m],p_y [m],p_z [m],q_w,q_x,q_y,"
               "q_z,camera_z [m]\n");
  for (std::size_t i = 0; i < v.size(); ++i) {
    const auto& m = v[i];
    const double cz = i < camera_height.size() ? camera_height[i] : std::nan("");
    std::fprintf(f, "%lld,%lld,%d,%u,%.17g,%.17g,%.17g,%.17g,%.17g,%.17g,%.17g,%.17g\n",
                 std::llround(m.t_meas * 1e9), std::llround(m.t_arrival * 1e9), m.valid ? 1 : 0,
                 static_cast<unsigned>(m.flags), m.p.x(), m.p.y(), m.p.z(), m.q.w(), m.q.x(),
                 m.q.y(), m.q.z(), cz);
  }
  const bool bad = std::ferror(f) != 0;
  if (std::fclose(f) != 0 || bad) return status(errc::io_error, "write_visual_csv: write failed");
  return status::success();
}

/// Parses the bytes of a file written by `write_visual_csv` held in memory (`path` is the name
/// the messages give). 11 or 12 numbers a row (camera_z is not read); a NaN or infinite value,
/// flags that are not an integer in [0, 255] or a quaternion whose norm is not within (0.5, 2)
/// is an error naming the line in `err` (or a thread-local buffer).
inline expected<std::vector<visual_pose_measurement>> parse_visual_csv(
    std::string_view text, const std::string& path = "<text>", metrics::error_text* err = nullptr) {
  metrics::error_text& e = metrics::detail::pick(err);
  std::vector<visual_pose_measurement> out;
  const status s = metrics::detail::for_each_line_in(
      text, path, e, [&](int line_no, const char* line) -> status {
        if (metrics::detail::is_blank_or_comment(line)) return status::success();
        double v[12];
        const int n = metrics::detail::parse_numbers(line, v, 12);
        if (n != 12 && n != 11) {
          return status(errc::parse_error, e.format("%s:%d: expected 12 fields",
                                                    metrics::detail::base_name(path), line_no));
        }
        if (!metrics::detail::all_finite(v, 11)) {
          return status(errc::not_finite, e.format("%s:%d: a value is NaN or infinite",
                                                   metrics::detail::base_name(path), line_no));
        }
        if (!(v[3] >= 0.0 && v[3] <= 255.0) || v[3] != std::floor(v[3])) {
          return status(errc::parse_error,
                        e.format("%s:%d: flags (field 4) must be an integer in [0, 255]",
                                 metrics::detail::base_name(path), line_no));
        }
        visual_pose_measurement m;
        m.t_meas = v[0] * 1e-9;
        m.t_arrival = v[1] * 1e-9;
        m.valid = v[2] != 0.0;
        m.flags = static_cast<std::uint8_t>(v[3]);
        m.p = Eigen::Vector3d(v[4], v[5], v[6]);
        m.q = Eigen::Quaterniond(v[7], v[8], v[9], v[10]);
        const double qn = m.q.norm();
        if (!(qn > 0.5 && qn < 2.0)) {
          return status(errc::invalid_argument,
                        e.format("%s:%d: the quaternion's norm %g is not a rotation's (1)",
                                 metrics::detail::base_name(path), line_no, qn));
        }
        m.q.normalize();
        out.push_back(m);
        return status::success();
      });
  if (!s.ok()) return s;
  return out;
}

/// Reads a file written by `write_visual_csv` (see `parse_visual_csv`).
inline expected<std::vector<visual_pose_measurement>> read_visual_csv(
    const std::string& path, metrics::error_text* err = nullptr) {
  metrics::error_text& e = metrics::detail::pick(err);
  std::string text;
  QUADNAV_TRY(metrics::detail::read_text_file(path, e, text));
  return parse_visual_csv(text, path, &e);
}

/// Parses a route file held in memory (`path` is the name the messages give): one waypoint
/// `x y` (metres, in the route frame) per line, separated by spaces, tabs or a comma; `#` or `%`
/// starts a comment line; blank lines are skipped. A line without exactly two numbers
/// (`parse_error`), a NaN or infinite coordinate (`not_finite`) or fewer than two waypoints in
/// all (`empty_input`) is an error naming the file and line in `err` (or a thread-local buffer).
inline expected<std::vector<Eigen::Vector2d>> parse_route_points(
    std::string_view text, const std::string& path = "<text>", metrics::error_text* err = nullptr) {
  metrics::error_text& e = metrics::detail::pick(err);
  std::vector<Eigen::Vector2d> out;
  const status s = metrics::detail::for_each_line_in(
      text, path, e, [&](int line_no, const char* line) -> status {
        if (metrics::detail::is_blank_or_comment(line)) return status::success();
        double v[3];
        const int n = metrics::detail::parse_numbers(line, v, 3);
        if (n != 2) {
          return status(errc::parse_error, e.format("%s:%d: expected 'x y' (two numbers)",
                                                    metrics::detail::base_name(path), line_no));
        }
        if (!metrics::detail::all_finite(v, 2)) {
          return status(errc::not_finite, e.format("%s:%d: a coordinate is NaN or infinite",
                                                   metrics::detail::base_name(path), line_no));
        }
        out.emplace_back(v[0], v[1]);
        return status::success();
      });
  if (!s.ok()) return s;
  if (out.size() < 2) {
    return status(errc::empty_input,
                  e.format("%s: a route needs at least two waypoints, found %d",
                           metrics::detail::base_name(path), static_cast<int>(out.size())));
  }
  return out;
}

/// Reads a route file (see `parse_route_points`).
inline expected<std::vector<Eigen::Vector2d>> read_route_points(
    const std::string& path, metrics::error_text* err = nullptr) {
  metrics::error_text& e = metrics::detail::pick(err);
  std::string text;
  QUADNAV_TRY(metrics::detail::read_text_file(path, e, text));
  return parse_route_points(text, path, &e);
}

}  // namespace quadnav::sim
