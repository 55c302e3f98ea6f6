/// @file
/// The FAST-9 arc reduction written once for any SIMD register type: given the 16 saturated
/// circle differences, the largest over the 16 arcs of 9 of the arc minimum (min over 9 by
/// doubling: pairs, quads, octets, plus the ninth).
#pragma once

namespace quadnav::features::detail {

template <class V, class Min, class Max>
inline V fast_best_arc(const V (&x)[16], Min vmin, Max vmax) noexcept {
  V m2[16], m4[16];
  for (int i = 0; i < 16; ++i) m2[i] = vmin(x[i], x[(i + 1) & 15]);
  for (int i = 0; i < 16; ++i) m4[i] = vmin(m2[i], m2[(i + 2) & 15]);
  V best = vmin(vmin(m4[0], m4[4]), x[8]);
  for (int i = 1; i < 16; ++i) best = vmax(best, vmin(vmin(m4[i], m4[(i + 4) & 15]), x[(i + 8) & 15]));
  return best;
}

}  // namespace quadnav::features::detail
