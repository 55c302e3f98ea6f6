/// @file
/// A reader for EuRoC/ASL IMU csv files (`imu0/data.csv`): `timestamp [ns], w_x, w_y, w_z,
/// a_x, a_y, a_z`. It accepts what is data and reports, by line number, what is not.
///
/// Real files are dirty: the MH_01_easy copy in ../shared/data has its timestamps rewritten in
/// scientific notation (`1.40363657975856E+018`) and ends with seven lines that are not data
/// (empty fields, a timestamp in seconds with no values, a note). The timestamp parser is exact
/// decimal arithmetic on integers (a double would lose the last digits of a 19-digit ns stamp):
/// integers, decimals and exponents are accepted when they denote a whole number of ns (a
/// fraction of a ns is rounded to nearest). Rules for a data line: exactly 7 comma-separated
/// fields, a positive timestamp, six finite numbers, and a time later than the previous
/// accepted line; anything else is reported and skipped. Lines starting with '#' are comments.
/// `read_euroc_imu_csv` reads a file, `parse_euroc_imu_csv` the same bytes held in memory.
/// Allocates (std::vector); meant for loading, not for a per-sample path.
#pragma once

#include <cmath>
#include <cstdint>
#include <cstdio>
#include <cstdlib>
#include <cstring>
#include <string>
#include <string_view>
#include <vector>

#include "quadnav/core/detail/text_input.hpp"
#include "quadnav/core/status.hpp"
#include "quadnav/imu/imu_model.hpp"

namespace quadnav::imu {

/// A line that was not accepted as data: its 1-based number and why.
struct csv_issue {
  std::size_t line = 0;
  const char* reason = "";
};

namespace detail {

/// Parses a decimal number (optionally with '.' and an e/E exponent) into integer nanoseconds
/// exactly. Returns false on malformed text, a negative value, or overflow (0 is a valid time:
/// simulated sequences start there).
inline bool parse_exact_ns(const char* s, const char* end, std::int64_t& out) noexcept {
  while (s < end && (*s == ' ' || *s == '\t')) ++s;
  while (end > s && (end[-1] == ' ' || end[-1] == '\t' || end[-1] == '\r' || end[-1] == '\n'))
    --end;
  if (s == end) return false;
  if (*s == '+') ++s;
  std::uint64_t mant = 0;
  int digits = 0, frac = 0, dropped = 0;
  bool any = false, dot = false;
  int round_digit = -1;
  for (; s < end; ++s) {
    const char c = *s;
    if (c >= '0' && c <= '9') {
      any = true;
      if (digits < 19) {
        if (mant != 0 || c != '0') ++digits;
        mant = mant * 10u + static_cast<std::uint64_t>(c - '0');
        if (dot) ++frac;
      } else {
        // Beyond 19 significant digits: remember the first for rounding, scale the rest.
        if (round_digit < 0) round_digit = c - '0';
        if (!dot) ++dropped;
      }
    } else if (c == '.' && !dot) {
      dot = true;
    } else {
      break;
    }
  }
  if (!any) return false;
  long exp10 = 0;
  if (s < end && (*s == 'e' || *s == 'E')) {
    ++s;
    bool neg = false;
    if (s < end && (*s == '+' || *s == '-')) neg = *s++ == '-';
    if (s == end) return false;
    long e = 0;
    for (; s < end && *s >= '0' && *s <= '9'; ++s) {
      e = e * 10 + (*s - '0');
      if (e > 100) return false;
    }
    exp10 = neg ? -e : e;
  }
  if (s != end) return false;
  long shift = exp10 - frac + dropped;
  if (round_digit >= 5 && shift < 0) ++mant;  // crude but only for > 19 digits
  while (shift < 0) {
    const std::uint64_t rem = mant % 10u;
    mant /= 10u;
    if (shift == -1 && rem >= 5u) ++mant;
    ++shift;
  }
  while (shift > 0) {
    if (mant > static_cast<std::uint64_t>(INT64_MAX) / 10u) return false;
    mant *= 10u;
    --shift;
  }
  if (mant > static_cast<std::uint64_t>(INT64_MAX)) return false;
  out = static_cast<std::int64_t>(mant);
  return true;
}

inline bool parse_double_field(const char* s, const char* end, double& out) noexcept {
  while (s < end && (*s == ' ' || *s == '\t')) ++s;
  while (end > s && (end[-1] == ' ' || end[-1] == '\t' || end[-1] == '\r' || end[-1] == '\n'))
    --end;
  if (s == end) return false;
  char buf[64];
  const std::size_t n = static_cast<std::size_t>(end - s);
  if (n >= sizeof buf) return false;
  std::memcpy(buf, s, n);
  buf[n] = '\0';
  char* e = nullptr;
  out = std::strtod(buf, &e);
  return e == buf + n && std::isfinite(out);
}

}  // namespace detail

/// Parses one csv data line into `sample`; returns nullptr on success or the reason it is not data.
inline const char* parse_euroc_imu_line(const char* line, imu_sample<double>& sample) noexcept {
  const char* fields[8];
  const char* ends[8];
  int nf = 0;
  const char* p = line;
  fields[0] = p;
  for (;; ++p) {
    if (*p == ',' || *p == '\0' || *p == '\n' || *p == '\r') {
      if (nf >= 7) return "more than 7 fields";
      ends[nf++] = p;
      if (*p != ',') break;
      fields[nf] = p + 1;
    }
  }
  if (nf != 7) return "fewer than 7 fields";
  std::int64_t t = 0;
  if (!detail::parse_exact_ns(fields[0], ends[0], t))
    return "timestamp is not a non-negative number of ns";
  double v[6];
  for (int i = 0; i < 6; ++i)
    if (!detail::parse_double_field(fields[i + 1], ends[i + 1], v[i]))
      return "a gyro/accel field is empty or not a finite number";
  sample.t_ns = t;
  sample.gyro = Eigen::Vector3d(v[0], v[1], v[2]);
  sample.accel = Eigen::Vector3d(v[3], v[4], v[5]);
  return nullptr;
}

/// Parses the bytes of an EuRoC/ASL IMU csv held in memory, with the rules of
/// `read_euroc_imu_csv` (lines end at '\n'; a last line without one counts). Appends the
/// accepted samples to `out` (time-increasing) and, when `issues` is given, one entry per
/// rejected non-comment line: a line longer than 4095 characters or holding a NUL byte is
/// reported and skipped like any other line that is not data. Fails with `empty_input` (no data
/// line at all), leaving `out` unchanged.
inline status parse_euroc_imu_csv(std::string_view text, std::vector<imu_sample<double>>& out,
                                  std::vector<csv_issue>* issues = nullptr) {
  std::vector<imu_sample<double>> got;
  char line[4096];
  std::size_t lineno = 0;
  std::size_t pos = 0;
  std::int64_t last_t = 0;
  while (pos < text.size()) {
    std::size_t end = text.find('\n', pos);
    if (end == std::string_view::npos) end = text.size();
    const std::string_view raw = text.substr(pos, end - pos);
    pos = end + 1;
    ++lineno;
    if (raw.size() >= sizeof line) {
      if (issues != nullptr) issues->push_back({lineno, "line longer than 4095 characters"});
      continue;
    }
    if (raw.find('\0') != std::string_view::npos) {
      if (issues != nullptr) issues->push_back({lineno, "line holds a NUL byte"});
      continue;
    }
    std::memcpy(line, raw.data(), raw.size());
    line[raw.size()] = '\0';
    const char* p = line;
    while (*p == ' ' || *p == '\t') ++p;
    if (*p == '#') continue;
    if (*p == '\0' || *p == '\r') {
      if (issues != nullptr) issues->push_back({lineno, "empty line"});
      continue;
    }
    imu_sample<double> s;
    const char* why = parse_euroc_imu_line(line, s);
    if (why == nullptr && !got.empty() && s.t_ns <= last_t)
      why = "timestamp not after the previous sample";
    if (why != nullptr) {
      if (issues != nullptr) issues->push_back({lineno, why});
      continue;
    }
    last_t = s.t_ns;
    got.push_back(s);
  }
  if (got.empty()) return status(errc::empty_input, "euroc imu csv: no data line");
  out.insert(out.end(), got.begin(), got.end());
  return status::success();
}

/// Reads an EuRoC/ASL IMU csv (see `parse_euroc_imu_csv`). Appends the accepted samples to `out`
/// (time-increasing) and, when `issues` is given, one entry per rejected non-comment line. Fails
/// with `io_error` (cannot open or read) or `empty_input` (no data line at all); in both cases
/// `out` is unchanged.
inline status read_euroc_imu_csv(const char* path, std::vector<imu_sample<double>>& out,
                                 std::vector<csv_issue>* issues = nullptr) {
  std::string text;
  if (!quadnav::detail::read_whole_file(path, text))
    return status(errc::io_error, "euroc imu csv: cannot open or read the file");
  return parse_euroc_imu_csv(text, out, issues);
}

}  // namespace quadnav::imu
