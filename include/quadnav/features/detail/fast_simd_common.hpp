/// @file
/// The FAST-9 arc reduction written once for any SIMD register type: given the 16 saturated
/// circle differences, the largest over the 16 arcs of 9 of the arc minimum (min over 9 by
/// doubling: pairs, quads, octets, then two overlapping octets).
#pragma once

#include "quadnav/config.hpp"

namespace quadnav::features::detail {

template <class V, class Min, class Max>
inline V fast_best_arc(const V (&x)[16], Min vmin, Max vmax) noexcept {
  // Each stage needs only the one before it (16 live registers, not 32): minima over runs of
  // 2, 4 and 8, then a run of 9 as two overlapping runs of 8 (i..i+7 and i+1..i+8).
  V m2[16], m4[16], m8[16];
  QUADNAV_UNROLL
  for (int i = 0; i < 16; ++i) m2[i] = vmin(x[i], x[(i + 1) & 15]);
  QUADNAV_UNROLL
  for (int i = 0; i < 16; ++i) m4[i] = vmin(m2[i], m2[(i + 2) & 15]);
  QUADNAV_UNROLL
  for (int i = 0; i < 16; ++i) m8[i] = vmin(m4[i], m4[(i + 4) & 15]);
  V best = vmin(m8[0], m8[1]);
  QUADNAV_UNROLL
  for (int i = 1; i < 16; ++i) best = vmax(best, vmin(m8[i], m8[(i + 1) & 15]));
  return best;
}

}  // namespace quadnav::features::detail
