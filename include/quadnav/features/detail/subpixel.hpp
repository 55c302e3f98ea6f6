/// @file
/// Keypoint positions in level-0 pixels: the level pixel's centre mapped as the pyramid's
/// bilinear resize maps it, and a sub-pixel offset from the FAST scores around a 3x3 maximum.
#pragma once

#include <algorithm>
#include <cstddef>
#include <cstdint>

namespace quadnav::features::detail {

/// The vertex of the parabola through (-1, a), (0, b), (1, c), in [-0.5, 0.5]; 0 when the three
/// values are not a strict peak at 0 (a flat or rising side).
inline float parabola_peak(int a, int b, int c) noexcept {
  const int curv = a - 2 * b + c;  // < 0 at a strict peak
  if (curv >= 0) return 0.0f;
  const float t = 0.5f * static_cast<float>(a - c) / static_cast<float>(curv);
  return std::min(0.5f, std::max(-0.5f, t));
}

/// Sub-pixel offset of the score peak at `p` (a pointer into a score map of row stride
/// `stride`): a 1-D parabola fit across the peak in x and in y, each over the 3x3 neighbourhood's
/// column (row) sums, so the diagonal neighbours count as well.
inline void score_peak_offset(const std::uint8_t* p, std::ptrdiff_t stride, float& dx,
                              float& dy) noexcept {
  const std::uint8_t* up = p - stride;
  const std::uint8_t* dn = p + stride;
  const int cl = up[-1] + p[-1] + dn[-1], cc = up[0] + p[0] + dn[0], cr = up[1] + p[1] + dn[1];
  const int ru = up[-1] + up[0] + up[1], rc = p[-1] + p[0] + p[1], rd = dn[-1] + dn[0] + dn[1];
  dx = parabola_peak(cl, cc, cr);
  dy = parabola_peak(ru, rc, rd);
}

/// Level-l coordinate `x` (pixel centres at integers) in level-0 pixels, for a level made by
/// resizes with the half-pixel-centre mapping (cv::resize, image/resize.hpp) whose sizes
/// compose to `ratio` = level-0 size / level-l size: (x + 0.5) ratio - 0.5.
inline float level_to_base(float x, float ratio) noexcept { return (x + 0.5f) * ratio - 0.5f; }

}  // namespace quadnav::features::detail
