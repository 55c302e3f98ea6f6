// The invariants shared by the trajectory-reader targets (metrics/trajectory_io.hpp).
#pragma once

#include <cmath>
#include <cstring>
#include <string>

#include "fuzz_common.hpp"
#include "quadnav/metrics/trajectory_io.hpp"

namespace quadnav_fuzz {

/// Parses `text` in `format` and checks: a success holds finite poses with unit quaternions, in
/// non-decreasing time (KITTI: t = index), extras empty or one per pose (EuRoC 17 columns); a
/// failure has the message in the caller's error_text, naming the file and, except for an
/// empty file, a line of the input.
inline void check_trajectory(std::string_view text, quadnav::metrics::trajectory_format format) {
  using namespace quadnav;
  using namespace quadnav::metrics;
  static const std::string name = "fuzz.txt";
  error_text err;
  const auto r = parse_trajectory(text, format, name, &err);
  if (r.has_value()) {
    const trajectory& t = *r;
    QUADNAV_FUZZ_CHECK(!t.empty());
    QUADNAV_FUZZ_CHECK(t.extras.empty() || t.extras.size() == t.poses.size());
    if (format != trajectory_format::euroc) QUADNAV_FUZZ_CHECK(t.extras.empty());
    for (std::size_t i = 0; i < t.poses.size(); ++i) {
      const stamped_pose& p = t.poses[i];
      QUADNAV_FUZZ_CHECK(std::isfinite(p.t) && p.p.allFinite() && p.q.coeffs().allFinite());
      QUADNAV_FUZZ_CHECK(std::abs(p.q.norm() - 1.0) < 1e-9);
      if (i > 0) QUADNAV_FUZZ_CHECK(p.t >= t.poses[i - 1].t);
      if (format == trajectory_format::kitti) QUADNAV_FUZZ_CHECK(p.t == static_cast<double>(i));
    }
    for (const euroc_state_extra& x : t.extras)
      QUADNAV_FUZZ_CHECK(x.v.allFinite() && x.bw.allFinite() && x.ba.allFinite());
    QUADNAV_FUZZ_CHECK(t.poses.size() <= count_lines(text));
  } else {
    const status s = r.error();
    QUADNAV_FUZZ_CHECK(std::strcmp(s.message(), err.c_str()) == 0);
    QUADNAV_FUZZ_CHECK(s.code() == errc::parse_error || s.code() == errc::invalid_argument ||
                       s.code() == errc::out_of_order || s.code() == errc::not_finite ||
                       s.code() == errc::empty_input);
    if (s.code() == errc::empty_input) {
      QUADNAV_FUZZ_CHECK(names_file(s.message(), name));
    } else {
      QUADNAV_FUZZ_CHECK(names_line(s.message(), name, count_lines(text)));
    }
  }
}

}  // namespace quadnav_fuzz
