/// @file
/// KITTI odometry folders (Geiger et al., CVPR 2012), in the data set's own layout:
///
///     ROOT/sequences/NN/calib.txt     P0: .. P1: .. (P2, P3, Tr: ...) 3x4 projection matrices
///     ROOT/sequences/NN/times.txt     one time in seconds per frame
///     ROOT/sequences/NN/image_0/*.png the left (cam0) images, 000000.png, 000001.png, ...
///     ROOT/sequences/NN/image_1/*.png the right (cam1) images
///     ROOT/poses/NN.txt               ground truth: one 3x4 cam0-to-world pose per frame
///
/// - `parse_kitti_calib` / `read_kitti_calib`: calib.txt as the library's `stereo_calibration`.
///   The matrices are those of the rectified cameras, so the rig is row-aligned pinhole with no
///   distortion: fx = P0[0], cx = P0[2], fy = P0[5], cy = P0[6]; cam1 sits `baseline` =
///   P0[3] / P0[0] - P1[3] / P1[0] to the right of cam0 (KITTI's P0 has P0[3] = 0, so this is
///   -P1[3] / P1[0]). body_T_cam is the identity for cam0 (the body is cam0) and a shift by the
///   baseline along x for cam1. The file holds no image size: the caller gives it.
/// - `parse_kitti_times` / `read_kitti_times`: times.txt.
/// - `find_kitti_sequence`: the sequence folder and its poses file from either ROOT (with one
///   sequence) or ROOT/sequences/NN itself.
/// - `list_kitti_frames`: one stereo frame per times.txt line, image_0/%06d.png and
///   image_1/%06d.png; frames with an absent image are left out and counted.
/// - `read_kitti_ground_truth`: poses/NN.txt (`metrics::read_kitti`) with the times attached.
///
/// Set-up / tool code: allocates and reads files; never throws. Errors are statuses; the
/// optional `diagnostic` receives `"<file>:<line>: <what>"` (or `"<file>: <what>"`).
#pragma once

#include <climits>
#include <cmath>
#include <cstdio>
#include <cstdlib>
#include <string>
#include <string_view>
#include <sys/stat.h>
#include <vector>

#include <Eigen/Core>
#include <Eigen/Geometry>

#include "quadnav/camera/calibration.hpp"
#include "quadnav/camera/camera.hpp"
#include "quadnav/core/detail/text_input.hpp"
#include "quadnav/core/status.hpp"
#include "quadnav/metrics/trajectory_io.hpp"

namespace quadnav::camera {

namespace kitti_detail {

inline bool is_dir(const std::string& p) {
  struct stat st {};
  return ::stat(p.c_str(), &st) == 0 && S_ISDIR(st.st_mode);
}

inline bool is_file(const std::string& p) {
  struct stat st {};
  return ::stat(p.c_str(), &st) == 0 && S_ISREG(st.st_mode);
}

inline std::string trim(std::string_view s) {
  std::size_t a = 0, b = s.size();
  while (a < b && (s[a] == ' ' || s[a] == '\t' || s[a] == '\r')) ++a;
  while (b > a && (s[b - 1] == ' ' || s[b - 1] == '\t' || s[b - 1] == '\r')) --b;
  return std::string(s.substr(a, b - a));
}

inline std::string strip_slashes(std::string p) {
  while (p.size() > 1 && p.back() == '/') p.pop_back();
  return p;
}

inline std::string base_name(const std::string& p) {
  const std::size_t s = p.rfind('/');
  return s == std::string::npos ? p : p.substr(s + 1);
}

inline std::string parent(const std::string& p) {
  const std::size_t s = p.rfind('/');
  if (s == std::string::npos) return ".";
  return s == 0 ? std::string("/") : p.substr(0, s);
}

}  // namespace kitti_detail

/// Parses a KITTI calib.txt held in memory (`path` names it in the diagnostic) for images of
/// `width` x `height` pixels. P0 and P1 are required, each with 12 finite numbers of the form
/// [f 0 cx tx; 0 f' cy 0; 0 0 1 0] with positive focal lengths; other keys (P2, P3, Tr,
/// R0_rect, ...) are read as `KEY: numbers` and otherwise ignored. cam1 must lie to the right
/// of cam0 (a positive baseline). Allocates.
inline expected<stereo_calibration> parse_kitti_calib(std::string_view text, int width, int height,
                                                      const std::string& path = "<text>",
                                                      std::string* diagnostic = nullptr) {
  const detail::reader_ctx ctx{path, diagnostic};
  if (!(width >= 2 && height >= 2 && width <= 32767 && height <= 32767)) {
    return ctx.fail(errc::invalid_argument, 0,
                    "image size " + std::to_string(width) + "x" + std::to_string(height) +
                        " is not in [2, 32767]",
                    "bad image size for a KITTI calibration");
  }
  double P[2][12] = {};
  int line_of[2] = {0, 0};
  std::string line;
  std::size_t pos = 0;
  int line_no = 0;
  while (quadnav::detail::next_line(text, pos, line)) {
    ++line_no;
    const std::string t = kitti_detail::trim(line);
    if (t.empty() || t[0] == '#') continue;
    const std::size_t colon = t.find(':');
    if (colon == std::string::npos || colon == 0) {
      return ctx.fail(errc::parse_error, line_no, "expected 'KEY: numbers', found '" + t + "'",
                      "malformed KITTI calib.txt line");
    }
    const std::string key = kitti_detail::trim(std::string_view(t).substr(0, colon));
    const std::string values = t.substr(colon + 1);
    double v[12];
    const int n = metrics::detail::parse_numbers(values.c_str(), v, 12);
    if (n < 0) {
      return ctx.fail(errc::parse_error, line_no,
                      key + ": value " + std::to_string(-n) + " is not a number",
                      "a KITTI calibration value is not a number");
    }
    const int cam = key == "P0" ? 0 : key == "P1" ? 1 : -1;
    if (cam < 0) continue;  // P2, P3 (the colour cameras), Tr, R0_rect, ...
    if (line_of[cam] != 0) {
      return ctx.fail(errc::parse_error, line_no,
                      key + " given twice (first on line " + std::to_string(line_of[cam]) + ")",
                      "a KITTI calibration key is repeated");
    }
    if (n != 12) {
      return ctx.fail(errc::parse_error, line_no,
                      key + " needs 12 numbers (a 3x4 projection matrix), has " + std::to_string(n),
                      "a KITTI projection matrix has the wrong length");
    }
    for (int i = 0; i < 12; ++i) {
      if (!std::isfinite(v[i])) {
        return ctx.fail(errc::not_finite, line_no, key + ": a value is NaN or infinite",
                        "a KITTI calibration value is not finite");
      }
      P[cam][i] = v[i];
    }
    // A rectified camera: [f 0 cx tx; 0 f' cy 0; 0 0 1 0].
    const double* p = P[cam];
    const bool shape = p[1] == 0.0 && p[4] == 0.0 && p[7] == 0.0 && p[8] == 0.0 && p[9] == 0.0 &&
                       p[10] == 1.0 && p[11] == 0.0;
    if (!shape) {
      return ctx.fail(errc::invalid_argument, line_no,
                      key +
                          " is not the projection matrix of a rectified camera "
                          "(expected [fx 0 cx tx; 0 fy cy 0; 0 0 1 0])",
                      "a KITTI projection matrix is not rectified");
    }
    if (!(p[0] > 0.0) || !(p[5] > 0.0)) {
      return ctx.fail(errc::invalid_argument, line_no, key + ": focal lengths must be positive",
                      "bad KITTI intrinsics");
    }
    line_of[cam] = line_no;
  }
  for (int cam = 0; cam < 2; ++cam) {
    if (line_of[cam] == 0) {
      return ctx.fail(errc::parse_error, 0, std::string("no P") + std::to_string(cam) + " line",
                      "a KITTI projection matrix is missing");
    }
  }
  const double baseline = P[0][3] / P[0][0] - P[1][3] / P[1][0];
  if (!(baseline > 0.0)) {
    return ctx.fail(errc::invalid_argument, line_of[1],
                    "P1 puts cam1 " + std::to_string(-baseline) +
                        " m to the left of cam0 (expected a positive baseline: -P1[3] / P1[0] > 0)",
                    "the KITTI stereo baseline is not positive");
  }
  stereo_calibration s;
  for (int cam = 0; cam < 2; ++cam) {
    const double* p = P[cam];
    any_camera<double>::params_t k;
    k << p[0], p[5], p[2], p[6], 0.0, 0.0, 0.0, 0.0;
    camera_calibration& c = cam == 0 ? s.cam0 : s.cam1;
    c.model = any_camera<double>(model_kind::pinhole_radtan, k);
    c.width = width;
    c.height = height;
    c.name = cam == 0 ? "cam0" : "cam1";
    c.body_T_cam = Eigen::Isometry3d::Identity();
  }
  s.cam1.body_T_cam.translation() = Eigen::Vector3d(baseline, 0.0, 0.0);
  s.cam1_T_cam0 = s.cam1.body_T_cam.inverse() * s.cam0.body_T_cam;
  return s;
}

/// Reads a KITTI calib.txt (see `parse_kitti_calib`).
inline expected<stereo_calibration> read_kitti_calib(const std::string& path, int width, int height,
                                                     std::string* diagnostic = nullptr) {
  std::string text;
  QUADNAV_TRY(detail::read_text(detail::reader_ctx{path, diagnostic}, text));
  return parse_kitti_calib(text, width, height, path, diagnostic);
}

/// Parses a KITTI times.txt held in memory: one finite, non-negative time in seconds per line,
/// strictly increasing; blank lines are skipped. `empty_input` when it holds no time. Allocates.
inline expected<std::vector<double>> parse_kitti_times(std::string_view text,
                                                       const std::string& path = "<text>",
                                                       std::string* diagnostic = nullptr) {
  const detail::reader_ctx ctx{path, diagnostic};
  std::vector<double> times;
  std::string line;
  std::size_t pos = 0;
  int line_no = 0;
  while (quadnav::detail::next_line(text, pos, line)) {
    ++line_no;
    const std::string t = kitti_detail::trim(line);
    if (t.empty()) continue;
    double v[2];
    const int n = metrics::detail::parse_numbers(t.c_str(), v, 2);
    if (n != 1) {
      return ctx.fail(errc::parse_error, line_no,
                      n < 0
                          ? "'" + t + "' is not a time in seconds"
                          : "expected one time in seconds, found " + std::to_string(n) + " numbers",
                      "malformed KITTI times.txt line");
    }
    if (!std::isfinite(v[0]) || v[0] < 0.0) {
      return ctx.fail(errc::invalid_argument, line_no, "the time is negative, NaN or infinite",
                      "bad KITTI time");
    }
    if (!times.empty() && !(v[0] > times.back())) {
      return ctx.fail(errc::out_of_order, line_no,
                      "time " + t + " does not increase (the line before has " +
                          std::to_string(times.back()) + ")",
                      "KITTI times do not increase");
    }
    times.push_back(v[0]);
  }
  if (times.empty()) return ctx.fail(errc::empty_input, 0, "no times", "KITTI times.txt is empty");
  return times;
}

/// Reads a KITTI times.txt (see `parse_kitti_times`).
inline expected<std::vector<double>> read_kitti_times(const std::string& path,
                                                      std::string* diagnostic = nullptr) {
  std::string text;
  QUADNAV_TRY(detail::read_text(detail::reader_ctx{path, diagnostic}, text));
  return parse_kitti_times(text, path, diagnostic);
}

/// Where a KITTI sequence's files are.
struct kitti_sequence_paths {
  std::string sequence_dir;  ///< ROOT/sequences/NN (holds calib.txt, times.txt, image_0, image_1)
  std::string name;          ///< NN
  std::string poses;         ///< ROOT/poses/NN.txt, "" when absent
};

/// True when `folder` looks like a KITTI odometry folder: it holds `sequences/` or it is a
/// sequence folder (holds `image_0/` and `calib.txt`).
inline bool is_kitti_folder(const std::string& folder) {
  const std::string f = kitti_detail::strip_slashes(folder);
  return kitti_detail::is_dir(f + "/sequences") ||
         (kitti_detail::is_dir(f + "/image_0") && kitti_detail::is_file(f + "/calib.txt"));
}

/// The sequence of `folder`: either a sequence folder itself (its poses are then looked for in
/// ../../poses/NN.txt) or a data set root whose `sequences/` holds exactly one sequence folder.
/// Errors (`diagnostic` says which): no sequence, several (name one), no calib.txt or times.txt.
inline expected<kitti_sequence_paths> find_kitti_sequence(const std::string& folder,
                                                          std::string* diagnostic = nullptr) {
  const auto fail = [diagnostic](errc code, const std::string& what, const char* message) {
    if (diagnostic != nullptr) *diagnostic = what;
    return status(code, message);
  };
  const std::string f = kitti_detail::strip_slashes(folder);
  kitti_sequence_paths out;
  std::string root;
  if (kitti_detail::is_dir(f + "/image_0")) {
    out.sequence_dir = f;
    // The root two levels up, from the resolved path (a relative "00" or "./00" has no
    // folders to strip in its text).
    char resolved[PATH_MAX];
    const std::string abs = ::realpath(f.c_str(), resolved) != nullptr ? std::string(resolved) : f;
    out.name = kitti_detail::base_name(abs);
    root = kitti_detail::parent(kitti_detail::parent(abs));
  } else if (kitti_detail::is_dir(f + "/sequences")) {
    std::vector<std::string> found;
    // KITTI numbers its sequences 00 to 21; other names are looked for as NN too.
    for (int i = 0; i < 100; ++i) {
      char nn[8];
      std::snprintf(nn, sizeof nn, "%02d", i);
      if (kitti_detail::is_dir(f + "/sequences/" + nn + "/image_0")) found.push_back(nn);
    }
    if (found.empty()) {
      return fail(errc::io_error, f + "/sequences: no sequence folder NN with image_0/ (00 to 99)",
                  "no KITTI sequence");
    }
    if (found.size() > 1) {
      return fail(errc::invalid_argument,
                  f + "/sequences: holds " + std::to_string(found.size()) + " sequences (" +
                      found.front() + " to " + found.back() + "); give sequences/NN instead",
                  "several KITTI sequences");
    }
    out.name = found.front();
    out.sequence_dir = f + "/sequences/" + out.name;
    root = f;
  } else {
    return fail(errc::io_error,
                f + ": neither sequences/ nor image_0/ (not a KITTI odometry folder)",
                "not a KITTI folder");
  }
  for (const char* file : {"calib.txt", "times.txt"}) {
    if (!kitti_detail::is_file(out.sequence_dir + "/" + file)) {
      return fail(errc::io_error, out.sequence_dir + "/" + file + ": cannot open the file",
                  "a KITTI sequence file is missing");
    }
  }
  const std::string poses = root + "/poses/" + out.name + ".txt";
  if (kitti_detail::is_file(poses)) out.poses = poses;
  return out;
}

/// One stereo frame of a KITTI sequence.
struct kitti_frame {
  std::size_t index = 0;  ///< the line of times.txt (0-based), the image number
  double t = 0.0;         ///< s
  std::string left, right;
};

/// What `list_kitti_frames` read and what it left out.
struct kitti_frame_report {
  std::size_t times = 0;          ///< lines of times.txt
  std::size_t missing_files = 0;  ///< frames with image_0 or image_1 absent
  std::string first_missing;      ///< path of the first absent image ("" if none)
  std::size_t frames = 0;         ///< frames returned
};

/// The frames of `sequence_dir` in order: one per times.txt line i with image_0/%06d.png and
/// image_1/%06d.png present (absent ones are counted in `report`). Errors: those of
/// `read_kitti_times`, `empty_input` when no frame has both images.
inline expected<std::vector<kitti_frame>> list_kitti_frames(const std::string& sequence_dir,
                                                            kitti_frame_report* report = nullptr,
                                                            std::string* diagnostic = nullptr) {
  const std::string dir = kitti_detail::strip_slashes(sequence_dir);
  auto times = read_kitti_times(dir + "/times.txt", diagnostic);
  if (!times) return times.error();
  kitti_frame_report rep;
  rep.times = times->size();
  std::vector<kitti_frame> frames;
  frames.reserve(times->size());
  for (std::size_t i = 0; i < times->size(); ++i) {
    char name[32];
    std::snprintf(name, sizeof name, "%06zu.png", i);
    kitti_frame fr;
    fr.index = i;
    fr.t = (*times)[i];
    fr.left = dir + "/image_0/" + name;
    fr.right = dir + "/image_1/" + name;
    const bool lf = kitti_detail::is_file(fr.left), rf = kitti_detail::is_file(fr.right);
    if (lf && rf) {
      frames.push_back(std::move(fr));
    } else {
      ++rep.missing_files;
      if (rep.first_missing.empty()) rep.first_missing = lf ? fr.right : fr.left;
    }
  }
  rep.frames = frames.size();
  if (report != nullptr) *report = rep;
  if (frames.empty()) {
    if (diagnostic != nullptr)
      *diagnostic = dir + ": no frame of times.txt's " + std::to_string(rep.times) +
                    " has both image_0/ and image_1/ images (first absent: " + rep.first_missing +
                    ")";
    return status(errc::empty_input, "no KITTI frame with both images present");
  }
  return frames;
}

/// Parses KITTI ground-truth poses held in memory (`metrics::parse_kitti`: 12 numbers a line,
/// cam0-to-world [R | t]) and gives pose i the time `times[i]`. The pose count must equal the
/// number of times. Allocates.
inline expected<metrics::trajectory> parse_kitti_ground_truth(std::string_view text,
                                                              const std::vector<double>& times,
                                                              const std::string& path = "<text>",
                                                              std::string* diagnostic = nullptr) {
  metrics::error_text et;
  auto traj = metrics::parse_kitti(text, path, &et);
  if (!traj) {
    if (diagnostic != nullptr) {
      // metrics names the file without its folders; the diagnostic gives the whole path
      std::string m = et.c_str();
      const std::string base = kitti_detail::base_name(path);
      if (m.compare(0, base.size(), base) == 0) m = path + m.substr(base.size());
      *diagnostic = m;
    }
    return traj.error();
  }
  if (traj->poses.size() != times.size()) {
    if (diagnostic != nullptr)
      *diagnostic = path + ": " + std::to_string(traj->poses.size()) +
                    " poses, but times.txt has " + std::to_string(times.size()) +
                    " frames (one pose per frame expected)";
    return status(errc::invalid_argument, "KITTI poses and times differ in count");
  }
  for (std::size_t i = 0; i < times.size(); ++i) traj->poses[i].t = times[i];
  return traj;
}

/// Reads KITTI ground-truth poses (see `parse_kitti_ground_truth`).
inline expected<metrics::trajectory> read_kitti_ground_truth(const std::string& path,
                                                             const std::vector<double>& times,
                                                             std::string* diagnostic = nullptr) {
  std::string text;
  QUADNAV_TRY(detail::read_text(detail::reader_ctx{path, diagnostic}, text));
  return parse_kitti_ground_truth(text, times, path, diagnostic);
}

}  // namespace quadnav::camera
