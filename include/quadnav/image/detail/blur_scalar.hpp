/// @file
/// Scalar reference of the 7x7 Gaussian (sigma 2) rows; defines every backend's result.
#pragma once

#include <cstdint>

namespace quadnav::image::detail {

/// The 7-tap Gaussian of sigma 2 in Q7: round(128 * g_k / sum g) with g_k = exp(-k^2 / 8);
/// the taps sum to 128 exactly.
inline constexpr int gauss7_q7[4] = {28, 24, 17, 9};  // centre, +-1, +-2, +-3

/// Vertical pass over 7 rows r[0..6] (row y-3 .. y+3): `v[x] = sum_k K_k r_k[x]` (<= 32640).
inline void blur_v_scalar(const std::uint8_t* const r[7], std::int16_t* v, int begin,
                          int end) noexcept {
  for (int x = begin; x < end; ++x) {
    const int s = gauss7_q7[0] * r[3][x] + gauss7_q7[1] * (r[2][x] + r[4][x]) +
                  gauss7_q7[2] * (r[1][x] + r[5][x]) + gauss7_q7[3] * (r[0][x] + r[6][x]);
    v[x] = static_cast<std::int16_t>(s);
  }
}

/// Horizontal pass: `dst[x] = (sum_k K_k v[x + k] + 2^13) >> 14`; `v` is valid on [-3, end + 3).
inline void blur_h_scalar(const std::int16_t* v, std::uint8_t* dst, int begin, int end) noexcept {
  for (int x = begin; x < end; ++x) {
    const int s = gauss7_q7[0] * v[x] + gauss7_q7[1] * (v[x - 1] + v[x + 1]) +
                  gauss7_q7[2] * (v[x - 2] + v[x + 2]) + gauss7_q7[3] * (v[x - 3] + v[x + 3]);
    dst[x] = static_cast<std::uint8_t>((s + (1 << 13)) >> 14);
  }
}

}  // namespace quadnav::image::detail
