/// @file
/// Trajectory files: readers and writers for TUM, EuRoC/ASL ground-truth csv and KITTI poses.
///
/// Formats (one pose a line; `#` starts a comment line; blank lines are skipped):
/// - **TUM** (`read_tum`, `write_tum`): `t tx ty tz qx qy qz qw`, time in seconds, the
///   quaternion in x y z w order (Sturm et al., IROS 2012; the format of evo and
///   rpg_trajectory_evaluation's `stamped_*.txt`). Fields may be separated by spaces, tabs or
///   commas.
/// - **EuRoC/ASL** (`read_euroc_csv`, `write_euroc_csv`): `t_ns, px, py, pz, qw, qx, qy, qz`
///   optionally followed by `vx, vy, vz, bwx, bwy, bwz, bax, bay, baz` (the 17 columns of
///   `state_groundtruth_estimate0/data.csv`); time in integer nanoseconds (a number in
///   scientific notation is accepted too), the quaternion in w x y z order.
/// - **KITTI** (`read_kitti`, `write_kitti`): the 12 numbers of the 3 x 4 matrix [R | t], row by
///   row. KITTI files carry no time: the reader stamps pose i with t = i (association then works
///   by index).
///
/// Quaternions of any finite length are normalised on reading (as evo and
/// rpg_trajectory_evaluation do when they build rotation matrices); a zero or non-finite
/// quaternion, a non-finite number, a wrong field count or a time that goes backwards is an error. The error's message names the file and the line,
/// e.g. `est.txt:17: expected 8 numbers (t tx ty tz qx qy qz qw), found 5`. The message is
/// written into an `error_text` buffer (the caller's, or a thread-local one when none is given);
/// it stays valid until that buffer is reused.
///
/// `read_*` read a file; `parse_*` read the same bytes held in memory (the file readers call them).
/// A line holding a NUL byte is a parse_error. These functions read and write whole files and
/// allocate (they are not per-frame code).
#pragma once

#include <cerrno>
#include <cmath>
#include <cstdint>
#include <cstdio>
#include <cstdlib>
#include <cstring>
#include <string>
#include <string_view>
#include <utility>
#include <vector>

#include <Eigen/Core>
#include <Eigen/Geometry>

#include "quadnav/core/detail/text_input.hpp"
#include "quadnav/core/status.hpp"

namespace quadnav::metrics {

/// A timed pose: `world_T_body` as position `p` and unit quaternion `q` (time `t` in seconds).
struct stamped_pose {
  double t = 0.0;
  Eigen::Vector3d p = Eigen::Vector3d::Zero();
  Eigen::Quaterniond q = Eigen::Quaterniond::Identity();
};

/// The extra columns of an EuRoC ground-truth state (velocity and IMU biases).
struct euroc_state_extra {
  Eigen::Vector3d v = Eigen::Vector3d::Zero();   ///< world velocity [m/s]
  Eigen::Vector3d bw = Eigen::Vector3d::Zero();  ///< gyro bias [rad/s]
  Eigen::Vector3d ba = Eigen::Vector3d::Zero();  ///< accelerometer bias [m/s^2]
};

/// A trajectory: poses in time order, plus (only when read from a 17-column EuRoC file, else
/// empty) one `euroc_state_extra` per pose.
struct trajectory {
  std::vector<stamped_pose> poses;
  std::vector<euroc_state_extra> extras;

  std::size_t size() const noexcept { return poses.size(); }
  bool empty() const noexcept { return poses.empty(); }
};

/// A caller-owned buffer for error messages that name a file and a line.
class error_text {
 public:
  static constexpr std::size_t k_capacity = 512;

  const char* c_str() const noexcept { return buf_; }
  /// printf-style; truncates to the capacity. Returns the buffer.
  template <class... Args>
  const char* format(const char* fmt, Args... args) noexcept {
    if constexpr (sizeof...(Args) == 0) {
      std::snprintf(buf_, k_capacity, "%s", fmt);
    } else {
      std::snprintf(buf_, k_capacity, fmt, args...);
    }
    return buf_;
  }

 private:
  char buf_[k_capacity] = {};
};

/// The trajectory file formats quadnav reads and writes.
enum class trajectory_format : std::uint8_t { tum, euroc, kitti };

namespace detail {

inline error_text& thread_error_text() noexcept {
  static thread_local error_text text;
  return text;
}
inline error_text& pick(error_text* err) noexcept {
  return err != nullptr ? *err : thread_error_text();
}

/// The file name without its folders (messages stay short and readable).
inline const char* base_name(const std::string& path) noexcept {
  const char* s = path.c_str();
  const char* slash = std::strrchr(s, '/');
  return slash != nullptr ? slash + 1 : s;
}

/// Splits `line` into numbers separated by spaces, tabs or commas. Returns the number of fields
/// (parsed up to `cap`), or -1 - (index of the first field that is not a number).
inline int parse_numbers(const char* line, double* out, int cap) noexcept {
  int n = 0;
  const char* s = line;
  for (;;) {
    while (*s == ' ' || *s == '\t' || *s == ',' || *s == '\r' || *s == '\n') ++s;
    if (*s == '\0') break;
    char* end = nullptr;
    errno = 0;
    const double v = std::strtod(s, &end);
    const bool sep_ok = end != nullptr && end != s &&
                        (*end == '\0' || *end == ' ' || *end == '\t' || *end == ',' ||
                         *end == '\r' || *end == '\n');
    if (!sep_ok) return -1 - n;
    if (n < cap) out[n] = v;
    ++n;
    s = end;
  }
  return n;
}

/// Calls `fn(line_number, text)` on every line of `text` (lines end at '\n'; a last line without
/// one counts); `fn` returns an error to stop. A line holding a NUL byte is a parse_error naming
/// `name` and the line (a text reader would silently see only its start).
template <class Fn>
status for_each_line_in(std::string_view text, const std::string& name, error_text& err, Fn&& fn) {
  std::string line;
  int line_no = 0;
  std::size_t pos = 0;
  while (quadnav::detail::next_line(text, pos, line)) {
    ++line_no;
    if (line.find('\0') != std::string::npos) {
      return status(errc::parse_error,
                    err.format("%s:%d: the line holds a NUL byte", base_name(name), line_no));
    }
    status result = fn(line_no, line.c_str());
    if (!result.ok()) return result;
  }
  return status::success();
}

/// Reads the whole file `path` into `text`; an io_error naming the path when it cannot.
inline status read_text_file(const std::string& path, error_text& err, std::string& text) {
  errno = 0;
  if (!quadnav::detail::read_whole_file(path.c_str(), text)) {
    return status(errc::io_error, err.format("%s: cannot open or read the file: %s", path.c_str(),
                                             std::strerror(errno)));
  }
  return status::success();
}

/// Reads every line of a file; `fn(line_number, text)` returns false to stop (an error).
template <class Fn>
status for_each_line(const std::string& path, error_text& err, Fn&& fn) {
  std::string text;
  QUADNAV_TRY(read_text_file(path, err, text));
  return for_each_line_in(text, path, err, std::forward<Fn>(fn));
}

inline bool is_blank_or_comment(const char* s) noexcept {
  while (*s == ' ' || *s == '\t' || *s == '\r') ++s;
  return *s == '\0' || *s == '#' || *s == '%';
}

inline bool all_finite(const double* v, int n) noexcept {
  for (int i = 0; i < n; ++i)
    if (!std::isfinite(v[i])) return false;
  return true;
}

/// Common checks of a parsed line; writes the pose. Returns an error naming file:line.
inline status finish_pose(const std::string& path, int line_no, double t, const Eigen::Vector3d& p,
                          double qw, double qx, double qy, double qz, const trajectory& traj,
                          stamped_pose& out, error_text& err) {
  const double n2 = qw * qw + qx * qx + qy * qy + qz * qz;
  if (!(n2 > 1e-12)) {
    return status(errc::invalid_argument,
                  err.format("%s:%d: the quaternion has zero length", base_name(path), line_no));
  }
  if (!traj.poses.empty() && t < traj.poses.back().t) {
    return status(errc::out_of_order,
                  err.format("%s:%d: time %.9f goes backwards (previous line has %.9f)",
                             base_name(path), line_no, t, traj.poses.back().t));
  }
  out.t = t;
  out.p = p;
  out.q = Eigen::Quaterniond(qw, qx, qy, qz);
  // A length whose square overflows (a coefficient beyond ~1e154): scale first, or normalize()
  // would divide by infinity and give a zero quaternion.
  if (!std::isfinite(n2)) out.q.coeffs() /= out.q.coeffs().cwiseAbs().maxCoeff();
  out.q.normalize();
  return status::success();
}

inline status not_finite_error(const std::string& path, int line_no, error_text& err) {
  return status(errc::not_finite,
                err.format("%s:%d: a value is NaN or infinite", base_name(path), line_no));
}

inline status empty_error(const std::string& path, error_text& err) {
  return status(errc::empty_input, err.format("%s: the file holds no poses", base_name(path)));
}

}  // namespace detail

/// Parses a TUM trajectory (`t tx ty tz qx qy qz qw`) held in memory; `path` is the file name
/// the messages give. Allocates. On error the message names the file and line (written into
/// `*err`, or a thread-local buffer when `err` is null).
inline expected<trajectory> parse_tum(std::string_view text, const std::string& path = "<text>",
                                      error_text* err = nullptr) {
  error_text& e = detail::pick(err);
  trajectory traj;
  status s = detail::for_each_line_in(text, path, e, [&](int line_no, const char* line) -> status {
    if (detail::is_blank_or_comment(line)) return status::success();
    double v[8];
    const int n = detail::parse_numbers(line, v, 8);
    if (n < 0) {
      return status(errc::parse_error, e.format("%s:%d: field %d is not a number",
                                                detail::base_name(path), line_no, -n));
    }
    if (n != 8) {
      return status(errc::parse_error,
                    e.format("%s:%d: expected 8 numbers (t tx ty tz qx qy qz qw), found %d",
                             detail::base_name(path), line_no, n));
    }
    if (!detail::all_finite(v, 8)) return detail::not_finite_error(path, line_no, e);
    stamped_pose pose;
    QUADNAV_TRY(detail::finish_pose(path, line_no, v[0], Eigen::Vector3d(v[1], v[2], v[3]), v[7],
                                    v[4], v[5], v[6], traj, pose, e));
    traj.poses.push_back(pose);
    return status::success();
  });
  if (!s.ok()) return s;
  if (traj.empty()) return detail::empty_error(path, e);
  return traj;
}

/// Reads the file `path` with `parse_tum` (messages name the file without its folders; a file
/// that cannot be opened is an io_error naming the whole path).
inline expected<trajectory> read_tum(const std::string& path, error_text* err = nullptr) {
  error_text& e = detail::pick(err);
  std::string text;
  QUADNAV_TRY(detail::read_text_file(path, e, text));
  return parse_tum(text, path, &e);
}

/// Parses an EuRoC/ASL ground-truth csv (`t_ns, p, q(w x y z)[, v, bw, ba]`) held in memory; 8
/// or 17 columns, the same count on every line. Time is converted as evo does,
/// t = double(t_ns) / 1e9. `path` as `parse_tum`'s. Allocates.
inline expected<trajectory> parse_euroc_csv(std::string_view text,
                                            const std::string& path = "<text>",
                                            error_text* err = nullptr) {
  error_text& e = detail::pick(err);
  trajectory traj;
  int columns = 0;
  status s = detail::for_each_line_in(text, path, e, [&](int line_no, const char* line) -> status {
    if (detail::is_blank_or_comment(line)) return status::success();
    double v[17];
    const int n = detail::parse_numbers(line, v, 17);
    if (n < 0) {
      return status(errc::parse_error, e.format("%s:%d: field %d is not a number",
                                                detail::base_name(path), line_no, -n));
    }
    if (n != 8 && n != 17) {
      return status(errc::parse_error,
                    e.format("%s:%d: expected 8 (t_ns, p, q) or 17 (t_ns, p, q, v, bw, ba) "
                             "numbers, found %d",
                             detail::base_name(path), line_no, n));
    }
    if (columns != 0 && n != columns) {
      return status(errc::parse_error, e.format("%s:%d: %d columns where the lines before have %d",
                                                detail::base_name(path), line_no, n, columns));
    }
    columns = n;
    if (!detail::all_finite(v, n)) return detail::not_finite_error(path, line_no, e);
    stamped_pose pose;
    QUADNAV_TRY(detail::finish_pose(path, line_no, v[0] / 1e9, Eigen::Vector3d(v[1], v[2], v[3]),
                                    v[4], v[5], v[6], v[7], traj, pose, e));
    traj.poses.push_back(pose);
    if (n == 17) {
      euroc_state_extra x;
      x.v = Eigen::Vector3d(v[8], v[9], v[10]);
      x.bw = Eigen::Vector3d(v[11], v[12], v[13]);
      x.ba = Eigen::Vector3d(v[14], v[15], v[16]);
      traj.extras.push_back(x);
    }
    return status::success();
  });
  if (!s.ok()) return s;
  if (traj.empty()) return detail::empty_error(path, e);
  return traj;
}

/// Reads the file `path` with `parse_euroc_csv` (messages name the file without its folders; a
/// file that cannot be opened is an io_error naming the whole path).
inline expected<trajectory> read_euroc_csv(const std::string& path, error_text* err = nullptr) {
  error_text& e = detail::pick(err);
  std::string text;
  QUADNAV_TRY(detail::read_text_file(path, e, text));
  return parse_euroc_csv(text, path, &e);
}

/// Parses KITTI poses held in memory (12 numbers a line, the 3 x 4 [R | t] row by row); pose i
/// gets t = i. The rotation must be orthonormal within 1e-3 (it is re-orthonormalised through the
/// quaternion). `path` as `parse_tum`'s. Allocates.
inline expected<trajectory> parse_kitti(std::string_view text, const std::string& path = "<text>",
                                        error_text* err = nullptr) {
  error_text& e = detail::pick(err);
  trajectory traj;
  status s = detail::for_each_line_in(text, path, e, [&](int line_no, const char* line) -> status {
    if (detail::is_blank_or_comment(line)) return status::success();
    double v[12];
    const int n = detail::parse_numbers(line, v, 12);
    if (n < 0) {
      return status(errc::parse_error, e.format("%s:%d: field %d is not a number",
                                                detail::base_name(path), line_no, -n));
    }
    if (n != 12) {
      return status(errc::parse_error,
                    e.format("%s:%d: expected 12 numbers (a 3x4 pose matrix), found %d",
                             detail::base_name(path), line_no, n));
    }
    if (!detail::all_finite(v, 12)) return detail::not_finite_error(path, line_no, e);
    Eigen::Matrix3d r;
    r << v[0], v[1], v[2], v[4], v[5], v[6], v[8], v[9], v[10];
    if (!((r.transpose() * r - Eigen::Matrix3d::Identity()).cwiseAbs().maxCoeff() < 1e-3) ||
        !(r.determinant() > 0.0)) {
      return status(errc::invalid_argument,
                    e.format("%s:%d: the 3x3 block is not a rotation matrix",
                             detail::base_name(path), line_no));
    }
    Eigen::Quaterniond q(r);
    stamped_pose pose;
    QUADNAV_TRY(detail::finish_pose(path, line_no, static_cast<double>(traj.poses.size()),
                                    Eigen::Vector3d(v[3], v[7], v[11]), q.w(), q.x(), q.y(), q.z(),
                                    traj, pose, e));
    traj.poses.push_back(pose);
    return status::success();
  });
  if (!s.ok()) return s;
  if (traj.empty()) return detail::empty_error(path, e);
  return traj;
}

/// Reads the file `path` with `parse_kitti` (messages name the file without its folders; a file
/// that cannot be opened is an io_error naming the whole path).
inline expected<trajectory> read_kitti(const std::string& path, error_text* err = nullptr) {
  error_text& e = detail::pick(err);
  std::string text;
  QUADNAV_TRY(detail::read_text_file(path, e, text));
  return parse_kitti(text, path, &e);
}

/// Parses a trajectory held in memory in the given format (`path` names it in messages).
inline expected<trajectory> parse_trajectory(std::string_view text, trajectory_format format,
                                             const std::string& path = "<text>",
                                             error_text* err = nullptr) {
  switch (format) {
    case trajectory_format::tum:
      return parse_tum(text, path, err);
    case trajectory_format::euroc:
      return parse_euroc_csv(text, path, err);
    case trajectory_format::kitti:
      return parse_kitti(text, path, err);
  }
  return parse_tum(text, path, err);
}

/// Reads a trajectory in the given format.
inline expected<trajectory> read_trajectory(const std::string& path, trajectory_format format,
                                            error_text* err = nullptr) {
  switch (format) {
    case trajectory_format::tum:
      return read_tum(path, err);
    case trajectory_format::euroc:
      return read_euroc_csv(path, err);
    case trajectory_format::kitti:
      return read_kitti(path, err);
  }
  return read_tum(path, err);
}

namespace detail {

inline status open_for_writing(const std::string& path, std::FILE*& f, error_text& err) {
  f = std::fopen(path.c_str(), "wb");
  if (f == nullptr) {
    return status(errc::io_error,
                  err.format("%s: cannot create the file: %s", path.c_str(), std::strerror(errno)));
  }
  return status::success();
}

inline status close_written(const std::string& path, std::FILE* f, error_text& err) {
  const bool bad = std::ferror(f) != 0;
  const bool close_failed = std::fclose(f) != 0;
  if (bad || close_failed) {
    return status(errc::io_error, err.format("%s: write failed", path.c_str()));
  }
  return status::success();
}

}  // namespace detail

/// Writes a TUM file with 17 significant digits (reading it back gives the same doubles).
/// `header` (without `#`) is written as a comment line when not empty.
inline status write_tum(const std::string& path, const trajectory& traj,
                        const char* header = "t tx ty tz qx qy qz qw", error_text* err = nullptr) {
  error_text& e = detail::pick(err);
  std::FILE* f = nullptr;
  QUADNAV_TRY(detail::open_for_writing(path, f, e));
  if (header != nullptr && header[0] != '\0') std::fprintf(f, "# %s\n", header);
  for (const auto& s : traj.poses) {
    std::fprintf(f, "%.17g %.17g %.17g %.17g %.17g %.17g %.17g %.17g\n", s.t, s.p.x(), s.p.y(),
                 s.p.z(), s.q.x(), s.q.y(), s.q.z(), s.q.w());
  }
  return detail::close_written(path, f, e);
}

/// Writes an EuRoC/ASL csv with the standard header; time as integer ns (rounded). Writes 17
/// columns when `traj.extras` has one entry per pose, else 8.
inline status write_euroc_csv(const std::string& path, const trajectory& traj,
                              error_text* err = nullptr) {
  error_text& e = detail::pick(err);
  std::FILE* f = nullptr;
  QUADNAV_TRY(detail::open_for_writing(path, f, e));
  const bool full = traj.extras.size() == traj.poses.size() && !traj.poses.empty();
  std::fprintf(f,
               "#timestamp, p_RS_R_x [m], p_RS_R_y [m], p_RS_R_z [m], q_RS_w [], q_RS_x [], "
               "q_RS_y [], q_RS_z []%s\n",
               full ? ", v_RS_R_x [m s^-1], v_RS_R_y [m s^-1], v_RS_R_z [m s^-1], "
                      "b_w_RS_S_x [rad s^-1], b_w_RS_S_y [rad s^-1], b_w_RS_S_z [rad s^-1], "
                      "b_a_RS_S_x [m s^-2], b_a_RS_S_y [m s^-2], b_a_RS_S_z [m s^-2]"
                    : "");
  for (std::size_t i = 0; i < traj.poses.size(); ++i) {
    const auto& s = traj.poses[i];
    const long long ns = std::llround(s.t * 1e9);
    std::fprintf(f, "%lld,%.17g,%.17g,%.17g,%.17g,%.17g,%.17g,%.17g", ns, s.p.x(), s.p.y(), s.p.z(),
                 s.q.w(), s.q.x(), s.q.y(), s.q.z());
    if (full) {
      const auto& x = traj.extras[i];
      std::fprintf(f, ",%.17g,%.17g,%.17g,%.17g,%.17g,%.17g,%.17g,%.17g,%.17g", x.v.x(), x.v.y(),
                   x.v.z(), x.bw.x(), x.bw.y(), x.bw.z(), x.ba.x(), x.ba.y(), x.ba.z());
    }
    std::fputc('\n', f);
  }
  return detail::close_written(path, f, e);
}

/// Writes KITTI poses (the 3 x 4 [R | t] of each pose, time dropped).
inline status write_kitti(const std::string& path, const trajectory& traj,
                          error_text* err = nullptr) {
  error_text& e = detail::pick(err);
  std::FILE* f = nullptr;
  QUADNAV_TRY(detail::open_for_writing(path, f, e));
  for (const auto& s : traj.poses) {
    const Eigen::Matrix3d r = s.q.normalized().toRotationMatrix();
    std::fprintf(f, "%.17g %.17g %.17g %.17g %.17g %.17g %.17g %.17g %.17g %.17g %.17g %.17g\n",
                 r(0, 0), r(0, 1), r(0, 2), s.p.x(), r(1, 0), r(1, 1), r(1, 2), s.p.y(), r(2, 0),
                 r(2, 1), r(2, 2), s.p.z());
  }
  return detail::close_written(path, f, e);
}

/// Writes a trajectory in the given format.
inline status write_trajectory(const std::string& path, const trajectory& traj,
                               trajectory_format format, error_text* err = nullptr) {
  switch (format) {
    case trajectory_format::tum:
      return write_tum(path, traj, "t tx ty tz qx qy qz qw", err);
    case trajectory_format::euroc:
      return write_euroc_csv(path, traj, err);
    case trajectory_format::kitti:
      return write_kitti(path, traj, err);
  }
  return write_tum(path, traj, "t tx ty tz qx qy qz qw", err);
}

}  // namespace quadnav::metrics
