/// @file
/// Stereo matching of features along rectified rows (the tracker's own matcher until
/// vo/stereo_match.hpp lands): for each left feature, the right features whose row lies within
/// a band of +-`row_tolerance` scale^octave pixels (ORB-SLAM's 2 sigma row band), on an adjacent
/// octave, with a disparity in [min_disparity, max_disparity], and the smallest Hamming distance
/// (below `max_hamming`, and below `ratio` times the second best). The right column is the
/// keypoint's rectified column: no patch-based sub-pixel refinement (the keypoints are already
/// sub-pixel after rectification of their positions; see docs/vo.md).
///
/// `prepare(n)` allocates the sort buffer for up to n right features; match() never allocates.
#pragma once

#include <algorithm>
#include <cmath>
#include <cstddef>
#include <cstdint>
#include <vector>

#include "quadnav/core/span.hpp"
#include "quadnav/core/status.hpp"
#include "quadnav/vo/types.hpp"

namespace quadnav::vo::detail {

struct stereo_row_params {
  float row_tolerance = 2.0f;    ///< row band at octave 0 (pixels), times scale^octave
  float min_disparity = 1.0f;    ///< pixels (far limit)
  float max_disparity = 160.0f;  ///< pixels (near limit)
  int max_hamming = 75;          ///< ORB-SLAM's (TH_HIGH + TH_LOW) / 2
  float ratio = 0.9f;            ///< best / second-best distance ratio
};

class stereo_row_matcher {
 public:
  explicit stereo_row_matcher(const stereo_row_params& p = {}) : p_(p) {}

  /// Allocates for up to `max_right` right features.
  void prepare(std::size_t max_right) { order_.assign(max_right, 0u); }

  /// Sets `ur` of each left feature (or -1 when it has no match); returns the number matched.
  /// `scale_factor`: the pyramid scale per octave. No allocation (after prepare()).
  expected<std::size_t> match(span<stereo_feature> left, span<const stereo_feature> right,
                              double scale_factor) noexcept {
    if (right.size() > order_.size())
      return status(errc::capacity_exceeded,
                    "stereo_row_matcher: more right features than prepared");
    if (!(scale_factor >= 1.0))
      return status(errc::invalid_argument, "stereo_row_matcher: bad scale");
    float scale_pow[32];
    scale_pow[0] = 1.0f;
    for (int i = 1; i < 32; ++i) scale_pow[i] = scale_pow[i - 1] * static_cast<float>(scale_factor);
    const std::size_t nr = right.size();
    for (std::size_t i = 0; i < nr; ++i) order_[i] = static_cast<std::uint32_t>(i);
    std::sort(order_.begin(), order_.begin() + static_cast<std::ptrdiff_t>(nr),
              [&](std::uint32_t a, std::uint32_t b) { return right[a].v < right[b].v; });
    float max_band = 0;
    for (const stereo_feature& r : right)
      max_band = std::max(max_band, p_.row_tolerance * scale_pow[std::clamp(r.octave, 0, 31)]);
    for (const stereo_feature& l : left)
      max_band = std::max(max_band, p_.row_tolerance * scale_pow[std::clamp(l.octave, 0, 31)]);
    std::size_t matched = 0;
    for (stereo_feature& l : left) {
      l.ur = -1.0f;
      const float lo = l.v - max_band;
      // First right feature with v >= lo (binary search over the sorted order).
      std::size_t a = 0, b = nr;
      while (a < b) {
        const std::size_t mid = (a + b) / 2;
        if (right[order_[mid]].v < lo)
          a = mid + 1;
        else
          b = mid;
      }
      int best = 256, second = 256;
      float best_u = -1.0f;
      for (std::size_t k = a; k < nr; ++k) {
        const stereo_feature& r = right[order_[k]];
        if (r.v > l.v + max_band) break;
        if (std::abs(r.octave - l.octave) > 1) continue;
        const float band =
            p_.row_tolerance * scale_pow[std::clamp(std::max(r.octave, l.octave), 0, 31)];
        if (std::abs(r.v - l.v) > band) continue;
        const float d = l.u - r.u;
        if (d < p_.min_disparity || d > p_.max_disparity) continue;
        const int h = hamming256(l.desc, r.desc);
        if (h < best) {
          second = best;
          best = h;
          best_u = r.u;
        } else if (h < second) {
          second = h;
        }
      }
      if (best <= p_.max_hamming &&
          (second == 256 || static_cast<float>(best) < p_.ratio * static_cast<float>(second))) {
        l.ur = best_u;
        ++matched;
      }
    }
    return matched;
  }

 private:
  stereo_row_params p_;
  std::vector<std::uint32_t> order_;
};

}  // namespace quadnav::vo::detail
