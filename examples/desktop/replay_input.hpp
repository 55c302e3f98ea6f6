// The input side of `quadnav replay` on EuRoC-format folders converted by other tools:
//  - load_gray8(): an image file as 8-bit grey whatever it holds (grey, RGB/RGBA, 16-bit);
//    16-bit images are scaled by the bit depth their content uses (10, 12, 14 or 16 bits),
//    decided once per sequence so that the brightness does not jump between frames;
//  - read_any_ground_truth(): the folder's ground truth, the first present of
//    groundtruth_tum.txt, mav0/state_groundtruth_estimate0, mav0/mocap0, mav0/vicon0 and
//    mav0/leica0 (data.csv; leica0 position only), with the sensor's T_BS from its sensor.yaml
//    (the Vicon marker or Leica prism is not the body origin). A malformed file is an error
//    naming the file and line, not a silent "no ground truth".
// Tool code: allocates freely.
#pragma once

#include <opencv2/core.hpp>
#include <opencv2/imgcodecs.hpp>

#include <cctype>
#include <cmath>
#include <cstdio>
#include <fstream>
#include <iterator>
#include <string>
#include <string_view>
#include <sys/stat.h>
#include <vector>

#include <Eigen/Geometry>

#include "quadnav/camera/calibration.hpp"
#include "quadnav/core/detail/text_input.hpp"
#include "quadnav/metrics/trajectory_io.hpp"

namespace quadnav_cli {

namespace replay_input_detail {
inline bool exists(const std::string& p) {
  struct stat st {};
  return ::stat(p.c_str(), &st) == 0 && S_ISREG(st.st_mode);
}
}  // namespace replay_input_detail

/// The bit depth a 16-bit sequence uses (0 until the first 16-bit frame is seen).
struct depth_state {
  int bits = 0;
};

/// Reads `path` as 8-bit grey into `out`. 8-bit files as they are (colour converted by the
/// decoder's luminance weights); 16-bit files shifted right by `bits - 8`, where `bits` is the
/// smallest of 10, 12, 14, 16 that holds the sequence's largest value so far (12-bit cameras
/// stored in 16-bit PNGs stay bright; a later brighter frame raises it). False with `why` set
/// when the file cannot be decoded or has a depth other than 8/16 bits.
inline bool load_gray8(const std::string& path, cv::Mat& out, depth_state& ds, std::string& why) {
  cv::Mat m = cv::imread(path, cv::IMREAD_GRAYSCALE | cv::IMREAD_ANYDEPTH);
  if (m.empty()) {
    why = path + ": cannot decode the image";
    return false;
  }
  if (m.depth() == CV_8U) {
    out = m;
    return true;
  }
  if (m.depth() != CV_16U) {
    why = path + ": unsupported pixel depth (8- or 16-bit images only)";
    return false;
  }
  double mn = 0, mx = 0;
  cv::minMaxLoc(m, &mn, &mx);
  int need = 10;
  while (need < 16 && mx > static_cast<double>((1 << need) - 1)) need += 2;
  if (need > ds.bits) ds.bits = need;
  m.convertTo(out, CV_8U, 1.0 / static_cast<double>(1 << (ds.bits - 8)));
  return true;
}

/// A ground truth of the folder: poses (orientation identity when position only) of the frame
/// `body_T_sensor` puts in the body frame.
struct ground_truth {
  quadnav::metrics::trajectory traj;
  std::string file;  ///< "" when the folder has none
  bool position_only = false;
  Eigen::Isometry3d body_T_sensor = Eigen::Isometry3d::Identity();
};

namespace replay_input_detail {
/// EuRoC ground-truth csv with 4 (t, p: leica0), 8 (t, p, q_wxyz: mocap0, vicon0) or 17
/// columns (state estimate); a header with or without '#'; t in ns. `text` is the file's
/// content, `path` names it in `err`.
inline bool parse_gt_csv(std::string_view text, const std::string& path, ground_truth& gt,
                         std::string& err) {
  std::string line;
  int line_no = 0, columns = 0;
  bool seen = false;
  std::size_t pos = 0;
  while (quadnav::detail::next_line(text, pos, line)) {
    ++line_no;
    std::size_t a = 0;
    while (a < line.size() && (line[a] == ' ' || line[a] == '\t' || line[a] == '\r')) ++a;
    if (a == line.size() || line[a] == '#') continue;
    double v[17];
    const int n = quadnav::metrics::detail::parse_numbers(line.c_str() + a, v, 17);
    if (n < 0) {
      if (!seen && std::isalpha(static_cast<unsigned char>(line[a])) != 0) {  // header
        seen = true;
        continue;
      }
      err = path + ":" + std::to_string(line_no) + ": field " + std::to_string(-n) +
            " is not a number";
      return false;
    }
    seen = true;
    if (n != 4 && n != 8 && n != 17) {
      err = path + ":" + std::to_string(line_no) + ": " + std::to_string(n) +
            " fields (expected 4: t p, 8: t p q, or 17: an EuRoC state)";
      return false;
    }
    if (columns == 0) columns = n;
    if (n != columns) {
      err = path + ":" + std::to_string(line_no) + ": " + std::to_string(n) +
            " fields, earlier rows " + std::to_string(columns);
      return false;
    }
    bool finite = true;
    for (int i = 0; i < n; ++i) finite = finite && std::isfinite(v[i]);
    if (!finite) {
      err = path + ":" + std::to_string(line_no) + ": a value is not finite";
      return false;
    }
    quadnav::metrics::stamped_pose p;
    p.t = v[0] * 1e-9;
    p.p = Eigen::Vector3d(v[1], v[2], v[3]);
    if (n >= 8) {
      const Eigen::Quaterniond q(v[4], v[5], v[6], v[7]);
      if (!(q.norm() > 0.5 && q.norm() < 2.0)) {  // a unit quaternion, as printed
        err = path + ":" + std::to_string(line_no) + ": the quaternion is not a rotation";
        return false;
      }
      p.q = q.normalized();
    }
    if (!gt.traj.poses.empty() && !(p.t > gt.traj.poses.back().t)) {
      err = path + ":" + std::to_string(line_no) + ": time stamps do not increase";
      return false;
    }
    gt.traj.poses.push_back(p);
  }
  if (gt.traj.poses.empty()) {
    err = path + ": no ground-truth rows";
    return false;
  }
  gt.position_only = columns == 4;
  return true;
}

/// The file `path` through `parse_gt_csv`.
inline bool read_gt_csv(const std::string& path, ground_truth& gt, std::string& err) {
  std::ifstream in(path, std::ios::binary);
  if (!in) {
    err = path + ": cannot open the file";
    return false;
  }
  const std::string text{std::istreambuf_iterator<char>(in), std::istreambuf_iterator<char>()};
  return parse_gt_csv(text, path, gt, err);
}
}  // namespace replay_input_detail

/// Finds and reads the folder's ground truth (see the file comment). True with `gt.file` empty
/// when there is none; false with `err` ("<file>:<line>: ...") when the one found is malformed.
inline bool read_any_ground_truth(const std::string& folder, ground_truth& gt, std::string& err) {
  using replay_input_detail::exists;
  gt = ground_truth{};
  const std::string tum = folder + "/groundtruth_tum.txt";
  if (exists(tum)) {
    quadnav::metrics::error_text et;
    auto r = quadnav::metrics::read_tum(tum, &et);
    if (!r) {
      err = et.c_str();
      if (err.empty()) err = tum + ": " + r.error().message();
      return false;
    }
    gt.traj = std::move(*r);
    gt.file = tum;
    return true;
  }
  for (const char* sub : {"state_groundtruth_estimate0", "mocap0", "vicon0", "leica0"}) {
    const std::string dir = folder + "/mav0/" + sub;
    const std::string csv = dir + "/data.csv";
    if (!exists(csv)) continue;
    if (!replay_input_detail::read_gt_csv(csv, gt, err)) return false;
    gt.file = csv;
    // The state estimate is of the body (IMU) frame; the trackers' markers and prisms are
    // not: their sensor.yaml T_BS places them.
    const std::string yaml = dir + "/sensor.yaml";
    if (std::string(sub) != "state_groundtruth_estimate0" && exists(yaml)) {
      std::string diag;
      auto T = quadnav::camera::read_sensor_T_BS(yaml, &diag);
      if (!T) {
        err = diag.empty() ? yaml + ": " + T.error().message() : diag;
        return false;
      }
      gt.body_T_sensor = *T;
    }
    return true;
  }
  return true;
}

}  // namespace quadnav_cli
