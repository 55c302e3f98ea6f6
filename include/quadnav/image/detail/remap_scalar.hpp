/// @file
/// Remap through a fixed-point table, scalar backend: the definition of the result.
///
/// For destination pixel i, with p = src + y0[i] * stride + x0[i] (the top-left of a 2x2 block
/// inside the source), horizontal weights (a0, a1) = wx[2i], wx[2i+1] and vertical weights
/// (b0, b1) = wy[2i], wy[2i+1], each pair summing to 64 (or wx = (0, 0): no source pixel):
///
///     h_top = a0 p[0] + a1 p[1],   h_bot = a0 p[stride] + a1 p[stride + 1]
///     out   = (b0 h_top + b1 h_bot + 2048) >> 12
///
/// which is the bilinear blend with weights quantised to 1/64 pixel, rounded to nearest.
#pragma once

#include <cstddef>
#include <cstdint>

namespace quadnav::image::detail {

/// Fraction bits of the table's sub-pixel position (weights sum to 1 << remap_frac_bits).
inline constexpr int remap_frac_bits = 6;
inline constexpr int remap_one = 1 << remap_frac_bits;
inline constexpr int remap_shift = 2 * remap_frac_bits;
inline constexpr int remap_round = 1 << (remap_shift - 1);

/// One destination row of `n` pixels starting at table index 0 of the given row arrays.
inline void remap_row_scalar(const std::uint8_t* src, std::ptrdiff_t stride, const std::int16_t* x0,
                             const std::int16_t* y0, const std::uint8_t* wx, const std::uint8_t* wy,
                             std::uint8_t* out, int n) noexcept {
  for (int i = 0; i < n; ++i) {
    const std::uint8_t* p = src + static_cast<std::ptrdiff_t>(y0[i]) * stride + x0[i];
    const int a0 = wx[2 * i], a1 = wx[2 * i + 1];
    const int b0 = wy[2 * i], b1 = wy[2 * i + 1];
    const int top = a0 * p[0] + a1 * p[1];
    const int bot = a0 * p[stride] + a1 * p[stride + 1];
    out[i] = static_cast<std::uint8_t>((b0 * top + b1 * bot + remap_round) >> remap_shift);
  }
}

}  // namespace quadnav::image::detail
