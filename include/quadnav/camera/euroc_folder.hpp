/// @file
/// The stereo image list of an EuRoC-format folder (`mav0/cam0/data.csv`, `mav0/cam1/...`):
/// the pairs whose timestamp appears in both cameras' lists and whose files exist, with a count
/// of everything left out. Set-up / tool code: allocates and reads files; never throws.
///
/// `data.csv` as written by the EuRoC tools and by converters seen in the wild: an optional
/// header (`#timestamp [ns],filename`, or the same without `#`), CRLF or LF line ends, spaces
/// around the fields, comma or whitespace separators, blank and `#` comment lines. The
/// timestamp is an integer in nanoseconds (EuRoC) or, when it holds a `.`, seconds (converted to
/// the nearest nanosecond). A row without a file name means `<timestamp>.png`. Anything else (a
/// timestamp that is not a number, a negative one, a file name with no timestamp) is a
/// `parse_error` whose diagnostic names the file and the line.
#pragma once

#include <algorithm>
#include <cctype>
#include <cerrno>
#include <cmath>
#include <cstdint>
#include <cstdlib>
#include <fstream>
#include <iterator>
#include <map>
#include <string>
#include <string_view>
#include <sys/stat.h>
#include <vector>

#include "quadnav/core/detail/text_input.hpp"
#include "quadnav/core/status.hpp"

namespace quadnav::camera {

/// One synchronised stereo pair.
struct euroc_stereo_pair {
  std::int64_t timestamp_ns = 0;
  std::string left, right;  ///< paths of the cam0 and cam1 images
};

/// What `list_euroc_stereo_pairs` read and what it left out (never silently).
struct euroc_pair_report {
  std::size_t cam0_rows = 0, cam1_rows = 0;  ///< image rows of each data.csv
  std::size_t only_cam0 = 0, only_cam1 = 0;  ///< timestamps listed by one camera only
  std::size_t missing_files = 0;             ///< pairs with a listed file absent on disk
  std::size_t duplicates = 0;                ///< repeated timestamps (the first row is kept)
  std::size_t pairs = 0;                     ///< pairs returned
  std::string first_missing;                 ///< path of the first absent file ("" if none)
  /// Pairs that could not be used, of any kind (one camera only, absent file).
  std::size_t left_out() const noexcept { return std::max(only_cam0, only_cam1) + missing_files; }
};

namespace detail {
inline bool file_exists(const std::string& p) {
  struct stat st {};
  return ::stat(p.c_str(), &st) == 0 && S_ISREG(st.st_mode);
}

inline std::string trim(const std::string& s) {
  std::size_t a = 0, b = s.size();
  while (a < b && (s[a] == ' ' || s[a] == '\t' || s[a] == '\r')) ++a;
  while (b > a && (s[b - 1] == ' ' || s[b - 1] == '\t' || s[b - 1] == '\r')) --b;
  return s.substr(a, b - a);
}

/// Parses a timestamp field: integer nanoseconds, or seconds when it holds a '.' or an
/// exponent. False when it is not a finite non-negative number or does not fit in int64 ns.
inline bool parse_stamp_ns(const std::string& f, std::int64_t& ns) {
  if (f.empty()) return false;
  char* end = nullptr;
  if (f.find_first_of(".eE") == std::string::npos) {
    errno = 0;
    const long long t = std::strtoll(f.c_str(), &end, 10);
    if (end != f.c_str() + f.size() || t < 0 || errno == ERANGE) return false;  // beyond int64
    ns = static_cast<std::int64_t>(t);
    return true;
  }
  const double s = std::strtod(f.c_str(), &end);
  if (end != f.c_str() + f.size() || !std::isfinite(s) || s < 0 || s > 9.2e9) return false;
  ns = static_cast<std::int64_t>(std::llround(s * 1e9));
  return true;
}

/// timestamp -> file name of the text of one camera's data.csv (`csv` names it in the
/// diagnostic). `parse_error` (diagnostic "<csv>:<line>: <what>") on a malformed row.
inline status parse_image_list(std::string_view text, const std::string& csv,
                               std::map<std::int64_t, std::string>& out, std::size_t& rows,
                               std::size_t& duplicates, std::string* diagnostic) {
  std::string line;
  int line_no = 0;
  bool seen_data = false;
  std::size_t pos = 0;
  while (quadnav::detail::next_line(text, pos, line)) {
    ++line_no;
    if (line_no == 1 && line.size() >= 3 && static_cast<unsigned char>(line[0]) == 0xEF &&
        static_cast<unsigned char>(line[1]) == 0xBB && static_cast<unsigned char>(line[2]) == 0xBF)
      line.erase(0, 3);  // UTF-8 byte-order mark
    const std::string t = trim(line);
    if (t.empty() || t[0] == '#') continue;
    std::size_t sep = t.find(',');
    if (sep == std::string::npos) sep = t.find_first_of(" \t");
    const std::string stamp = trim(t.substr(0, sep));
    std::string name = sep == std::string::npos ? std::string() : trim(t.substr(sep + 1));
    std::int64_t ns = 0;
    if (!parse_stamp_ns(stamp, ns)) {
      const bool numeric_start =
          !stamp.empty() && (std::isdigit(static_cast<unsigned char>(stamp[0])) != 0);
      if (!seen_data && !numeric_start) {  // a header row without '#'
        seen_data = true;
        continue;
      }
      if (diagnostic != nullptr)
        *diagnostic = csv + ":" + std::to_string(line_no) + ": timestamp '" + stamp +
                      "' is not a non-negative number (integer ns or seconds with a '.')";
      return status(errc::parse_error, "malformed row in a camera's data.csv");
    }
    seen_data = true;
    if (name.empty()) name = stamp + ".png";
    ++rows;
    if (!out.emplace(ns, name).second) ++duplicates;
  }
  return status::success();
}

/// timestamp -> file name of one camera's data.csv (see `parse_image_list`). `io_error` when the
/// file cannot be read.
inline status read_image_list(const std::string& csv, std::map<std::int64_t, std::string>& out,
                              std::size_t& rows, std::size_t& duplicates, std::string* diagnostic) {
  std::ifstream in(csv, std::ios::binary);
  if (!in) {
    if (diagnostic != nullptr) *diagnostic = csv + ": cannot open the file";
    return status(errc::io_error, "cannot read a camera's data.csv");
  }
  const std::string text{std::istreambuf_iterator<char>(in), std::istreambuf_iterator<char>()};
  return parse_image_list(text, csv, out, rows, duplicates, diagnostic);
}
}  // namespace detail

/// Lists the stereo pairs of `mav0_dir` (the folder holding cam0/ and cam1/), in time order:
/// the timestamps both data.csv files list (exactly; EuRoC's cameras are hardware-triggered),
/// whose two image files exist. Everything left out is counted in `report` (optional).
/// Errors: `io_error` (a data.csv unreadable), `parse_error` (a malformed row), `empty_input`
/// (no usable pair); `diagnostic` (optional) then names the file and line or says why.
inline expected<std::vector<euroc_stereo_pair>> list_euroc_stereo_pairs(
    const std::string& mav0_dir, euroc_pair_report* report = nullptr,
    std::string* diagnostic = nullptr) {
  std::map<std::int64_t, std::string> l, r;
  euroc_pair_report rep;
  QUADNAV_TRY(detail::read_image_list(mav0_dir + "/cam0/data.csv", l, rep.cam0_rows, rep.duplicates,
                                      diagnostic));
  QUADNAV_TRY(detail::read_image_list(mav0_dir + "/cam1/data.csv", r, rep.cam1_rows, rep.duplicates,
                                      diagnostic));
  std::vector<euroc_stereo_pair> pairs;
  for (const auto& [t, name] : l) {
    const auto it = r.find(t);
    if (it == r.end()) {
      ++rep.only_cam0;
      continue;
    }
    euroc_stereo_pair p;
    p.timestamp_ns = t;
    p.left = mav0_dir + "/cam0/data/" + name;
    p.right = mav0_dir + "/cam1/data/" + it->second;
    const bool lf = detail::file_exists(p.left), rf = detail::file_exists(p.right);
    if (lf && rf) {
      pairs.push_back(p);
    } else {
      ++rep.missing_files;
      if (rep.first_missing.empty()) rep.first_missing = lf ? p.right : p.left;
    }
  }
  for (const auto& kv : r)
    if (l.find(kv.first) == l.end()) ++rep.only_cam1;
  rep.pairs = pairs.size();
  if (report != nullptr) *report = rep;
  if (pairs.empty()) {
    if (diagnostic != nullptr) {
      *diagnostic =
          mav0_dir + ": no stereo pair with both images present (cam0/data.csv " +
          std::to_string(rep.cam0_rows) + " rows, cam1/data.csv " + std::to_string(rep.cam1_rows) +
          " rows, " + std::to_string(l.size() - rep.only_cam0) + " common timestamps, " +
          std::to_string(rep.missing_files) + " with an absent file" +
          (rep.first_missing.empty() ? std::string() : ", e.g. " + rep.first_missing) + ")";
    }
    return status(errc::empty_input, "no stereo pair with both images present");
  }
  return pairs;
}

}  // namespace quadnav::camera
