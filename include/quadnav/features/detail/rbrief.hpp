/// @file
/// Steered BRIEF (rBRIEF) with the 31-pixel pattern: the 512 pattern points rotated by the
/// keypoint angle and rounded as OpenCV ORB and ORB-SLAM do (`cvRound(x cos - y sin)`, products
/// not fused), then 256 intensity comparisons on the blurred level.
#pragma once

#include <cmath>
#include <cstddef>
#include <cstdint>

#include "quadnav/features/detail/brief_pattern.hpp"
#include "quadnav/features/detail/fp_barrier.hpp"

namespace quadnav::features::detail {

/// Round to nearest, ties to even (cvRound's rounding).
inline int round_even(float v) noexcept { return static_cast<int>(std::nearbyint(v)); }

/// The 32-byte descriptor of the keypoint at `center` (on the blurred level) with angle
/// `angle_deg`. The caller guarantees 19 readable pixels around the centre.
inline void rbrief_describe(const std::uint8_t* center, std::ptrdiff_t stride, float angle_deg,
                            std::uint8_t* out) noexcept {
  const float angle = angle_deg * static_cast<float>(3.14159265358979323846 / 180.0);
  const float a = std::cos(angle), b = std::sin(angle);
  std::ptrdiff_t off[512];
  for (int i = 0; i < 256; ++i) {
    for (int j = 0; j < 2; ++j) {
      const float px = static_cast<float>(brief_pattern_31[i][2 * j]);
      const float py = static_cast<float>(brief_pattern_31[i][2 * j + 1]);
      float xb = px * b, ya = py * a, xa = px * a, yb = py * b;
      QUADNAV_FP_BARRIER(xb);
      QUADNAV_FP_BARRIER(ya);
      QUADNAV_FP_BARRIER(xa);
      QUADNAV_FP_BARRIER(yb);
      const int ry = round_even(xb + ya);
      const int rx = round_even(xa - yb);
      off[2 * i + j] = static_cast<std::ptrdiff_t>(ry) * stride + rx;
    }
  }
  for (int byte = 0; byte < 32; ++byte) {
    unsigned v = 0;
    const std::ptrdiff_t* o = off + 16 * byte;
    for (int bit = 0; bit < 8; ++bit)
      v |= static_cast<unsigned>(center[o[2 * bit]] < center[o[2 * bit + 1]]) << bit;
    out[byte] = static_cast<std::uint8_t>(v);
  }
}

}  // namespace quadnav::features::detail
