/// @file
/// Remap through a fixed-point table, SSSE3/SSE4.1 backend (16 pixels per step).
///
/// The 2x2 blocks are gathered with scalar 16-bit loads (x86 has no byte gather before AVX2);
/// each 16-bit word holds the pair (p[0], p[1]) in the order `pmaddubsw` wants against the
/// interleaved weights (a0, a1). The horizontal pass is `pmaddubsw` (u8 x s8, at most
/// 255 * 64 = 16320, no saturation), the vertical pass `pmaddwd` on interleaved (h_top, h_bot)
/// and (b0, b1), then the rounding shift and two packs. Exactly the scalar arithmetic; the
/// tail of a row goes to the scalar kernel.
#pragma once

#include "quadnav/simd/backend.hpp"

#if QUADNAV_HAS_SSE
#include <smmintrin.h>
#include <tmmintrin.h>

#include <cstddef>
#include <cstdint>
#include <cstring>

#include "quadnav/image/detail/remap_scalar.hpp"

namespace quadnav::image::detail {

/// Blends 8 pixels: `top`/`bot` hold 8 (p0, p1) byte pairs, `wx`/`wy` 8 weight pairs each.
inline __m128i remap_blend8_sse(__m128i top, __m128i bot, __m128i wxv, __m128i wyv) noexcept {
  const __m128i ht = _mm_maddubs_epi16(top, wxv);
  const __m128i hb = _mm_maddubs_epi16(bot, wxv);
  const __m128i round = _mm_set1_epi32(remap_round);
  const __m128i wy_lo = _mm_cvtepu8_epi16(wyv);
  const __m128i wy_hi = _mm_cvtepu8_epi16(_mm_srli_si128(wyv, 8));
  __m128i v_lo = _mm_madd_epi16(_mm_unpacklo_epi16(ht, hb), wy_lo);
  __m128i v_hi = _mm_madd_epi16(_mm_unpackhi_epi16(ht, hb), wy_hi);
  v_lo = _mm_srli_epi32(_mm_add_epi32(v_lo, round), remap_shift);
  v_hi = _mm_srli_epi32(_mm_add_epi32(v_hi, round), remap_shift);
  return _mm_packs_epi32(v_lo, v_hi);  // 8 x int16 in [0, 255]
}

inline void remap_row_sse(const std::uint8_t* src, std::ptrdiff_t stride, const std::int16_t* x0,
                          const std::int16_t* y0, const std::uint8_t* wx, const std::uint8_t* wy,
                          std::uint8_t* out, int n) noexcept {
  int i = 0;
  alignas(16) std::uint16_t top[16];
  alignas(16) std::uint16_t bot[16];
  for (; i + 16 <= n; i += 16) {
    for (int k = 0; k < 16; ++k) {
      const std::uint8_t* p = src + static_cast<std::ptrdiff_t>(y0[i + k]) * stride + x0[i + k];
      std::memcpy(&top[k], p, 2);
      std::memcpy(&bot[k], p + stride, 2);
    }
    const __m128i t0 = _mm_load_si128(reinterpret_cast<const __m128i*>(top));
    const __m128i t1 = _mm_load_si128(reinterpret_cast<const __m128i*>(top + 8));
    const __m128i b0 = _mm_load_si128(reinterpret_cast<const __m128i*>(bot));
    const __m128i b1 = _mm_load_si128(reinterpret_cast<const __m128i*>(bot + 8));
    const __m128i wx0 = _mm_loadu_si128(reinterpret_cast<const __m128i*>(wx + 2 * i));
    const __m128i wx1 = _mm_loadu_si128(reinterpret_cast<const __m128i*>(wx + 2 * i + 16));
    const __m128i wy0 = _mm_loadu_si128(reinterpret_cast<const __m128i*>(wy + 2 * i));
    const __m128i wy1 = _mm_loadu_si128(reinterpret_cast<const __m128i*>(wy + 2 * i + 16));
    const __m128i r0 = remap_blend8_sse(t0, b0, wx0, wy0);
    const __m128i r1 = remap_blend8_sse(t1, b1, wx1, wy1);
    _mm_storeu_si128(reinterpret_cast<__m128i*>(out + i), _mm_packus_epi16(r0, r1));
  }
  remap_row_scalar(src, stride, x0 + i, y0 + i, wx + 2 * i, wy + 2 * i, out + i, n - i);
}

}  // namespace quadnav::image::detail
#endif
