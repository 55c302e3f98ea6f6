/// @file
/// The stereo image list of an EuRoC-format folder (`mav0/cam0/data.csv`, `mav0/cam1/...`):
/// the pairs whose timestamp appears in both cameras' lists and whose files exist. Set-up /
/// tool code: allocates and reads files.
#pragma once

#include <cstdint>
#include <cstdlib>
#include <fstream>
#include <map>
#include <string>
#include <sys/stat.h>
#include <vector>

#include "quadnav/core/status.hpp"

namespace quadnav::camera {

/// One synchronised stereo pair.
struct euroc_stereo_pair {
  std::int64_t timestamp_ns = 0;
  std::string left, right;  ///< paths of the cam0 and cam1 images
};

namespace detail {
inline bool file_exists(const std::string& p) {
  struct stat st {};
  return ::stat(p.c_str(), &st) == 0 && S_ISREG(st.st_mode);
}
/// timestamp -> file name of one camera's data.csv; `false` when the file cannot be read.
inline bool read_image_list(const std::string& csv, std::map<std::int64_t, std::string>& out) {
  std::ifstream in(csv);
  if (!in) return false;
  std::string line;
  while (std::getline(in, line)) {
    if (!line.empty() && line.back() == '\r') line.pop_back();
    if (line.empty() || line[0] == '#') continue;
    const auto comma = line.find(',');
    if (comma == std::string::npos) continue;
    char* end = nullptr;
    const long long t = std::strtoll(line.c_str(), &end, 10);
    if (end != line.c_str() + comma) continue;
    std::string name = line.substr(comma + 1);
    while (!name.empty() && name.front() == ' ') name.erase(name.begin());
    out[t] = name;
  }
  return true;
}
}  // namespace detail

/// Lists the stereo pairs of `mav0_dir` (the folder holding cam0/ and cam1/), in time order.
/// Rows whose image file is missing in either camera are skipped (EuRoC cuts often lack a few).
inline expected<std::vector<euroc_stereo_pair>> list_euroc_stereo_pairs(
    const std::string& mav0_dir) {
  std::map<std::int64_t, std::string> l, r;
  if (!detail::read_image_list(mav0_dir + "/cam0/data.csv", l) ||
      !detail::read_image_list(mav0_dir + "/cam1/data.csv", r)) {
    return status(errc::io_error, "cannot read cam0/data.csv or cam1/data.csv");
  }
  std::vector<euroc_stereo_pair> pairs;
  for (const auto& [t, name] : l) {
    const auto it = r.find(t);
    if (it == r.end()) continue;
    euroc_stereo_pair p;
    p.timestamp_ns = t;
    p.left = mav0_dir + "/cam0/data/" + name;
    p.right = mav0_dir + "/cam1/data/" + it->second;
    if (detail::file_exists(p.left) && detail::file_exists(p.right)) pairs.push_back(p);
  }
  if (pairs.empty()) return status(errc::empty_input, "no stereo pair with both images present");
  return pairs;
}

}  // namespace quadnav::camera
