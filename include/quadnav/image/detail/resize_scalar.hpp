/// @file
/// Scalar reference of the bilinear downscale rows (defines the result of every backend).
#pragma once

#include <cstddef>
#include <cstdint>

namespace quadnav::image::detail {

/// Horizontal pass: `h[x] = src[x0[x]] * w0[x] + src[x0[x] + 1] * w1[x]` (Q7 weights, w0 + w1 =
/// 128), for x in [begin, end).
inline void resize_h_scalar(const std::uint8_t* src, const std::int32_t* x0, const std::int16_t* w0,
                            const std::int16_t* w1, std::int16_t* h, int begin, int end) noexcept {
  for (int x = begin; x < end; ++x) {
    const std::uint8_t* s = src + x0[x];
    h[x] = static_cast<std::int16_t>(s[0] * w0[x] + s[1] * w1[x]);
  }
}

/// Vertical pass: `dst[x] = (h0[x] * wy0 + h1[x] * wy1 + 2^13) >> 14`, for x in [begin, end).
inline void resize_v_scalar(const std::int16_t* h0, const std::int16_t* h1, int wy0, int wy1,
                            std::uint8_t* dst, int begin, int end) noexcept {
  for (int x = begin; x < end; ++x) {
    dst[x] = static_cast<std::uint8_t>((h0[x] * wy0 + h1[x] * wy1 + (1 << 13)) >> 14);
  }
}

}  // namespace quadnav::image::detail
