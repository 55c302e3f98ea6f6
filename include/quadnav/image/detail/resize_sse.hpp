/// @file
/// SSE4.1 rows of the bilinear downscale; equal to detail/resize_scalar.hpp bit for bit.
#pragma once

#include "quadnav/simd/backend.hpp"

#if QUADNAV_HAS_SSE
#include <immintrin.h>

#include <cstdint>

#include "quadnav/image/detail/resize_scalar.hpp"

namespace quadnav::image::detail {

/// One block of 8 outputs: 16 source bytes from `base`, two byte shuffles give the left and right
/// neighbours as 16-bit lanes, then `s0 * w0 + s1 * w1`.
inline __m128i resize_h_block_sse(const std::uint8_t* src, int base, const std::uint8_t* masks,
                                  const std::int16_t* w0, const std::int16_t* w1) noexcept {
  const __m128i s = _mm_loadu_si128(reinterpret_cast<const __m128i*>(src + base));
  const __m128i m0 = _mm_loadu_si128(reinterpret_cast<const __m128i*>(masks));
  const __m128i m1 = _mm_loadu_si128(reinterpret_cast<const __m128i*>(masks + 16));
  const __m128i s0 = _mm_shuffle_epi8(s, m0);
  const __m128i s1 = _mm_shuffle_epi8(s, m1);
  const __m128i a = _mm_mullo_epi16(s0, _mm_loadu_si128(reinterpret_cast<const __m128i*>(w0)));
  const __m128i b = _mm_mullo_epi16(s1, _mm_loadu_si128(reinterpret_cast<const __m128i*>(w1)));
  return _mm_add_epi16(a, b);
}

/// Blocks [0, nblocks) of 8 outputs each are done with shuffles (`bases`, `masks` from the
/// table); outputs from 8 * nblocks to `width` fall back to the scalar row.
inline void resize_h_sse(const std::uint8_t* src, const std::int32_t* x0, const std::int16_t* w0,
                         const std::int16_t* w1, const std::int32_t* bases,
                         const std::uint8_t* masks, int nblocks, std::int16_t* h,
                         int width) noexcept {
  for (int b = 0; b < nblocks; ++b) {
    const __m128i r = resize_h_block_sse(src, bases[b], masks + 32 * b, w0 + 8 * b, w1 + 8 * b);
    _mm_storeu_si128(reinterpret_cast<__m128i*>(h + 8 * b), r);
  }
  resize_h_scalar(src, x0, w0, w1, h, 8 * nblocks, width);
}

inline void resize_v_sse(const std::int16_t* h0, const std::int16_t* h1, int wy0, int wy1,
                         std::uint8_t* dst, int width) noexcept {
  const __m128i w = _mm_set1_epi32(static_cast<int>(static_cast<std::uint32_t>(wy0 & 0xFFFF) |
                                                    (static_cast<std::uint32_t>(wy1) << 16)));
  const __m128i round = _mm_set1_epi32(1 << 13);
  int x = 0;
  for (; x + 16 <= width; x += 16) {
    __m128i out[2];
    for (int k = 0; k < 2; ++k) {
      const __m128i a = _mm_loadu_si128(reinterpret_cast<const __m128i*>(h0 + x + 8 * k));
      const __m128i b = _mm_loadu_si128(reinterpret_cast<const __m128i*>(h1 + x + 8 * k));
      const __m128i lo =
          _mm_srai_epi32(_mm_add_epi32(_mm_madd_epi16(_mm_unpacklo_epi16(a, b), w), round), 14);
      const __m128i hi =
          _mm_srai_epi32(_mm_add_epi32(_mm_madd_epi16(_mm_unpackhi_epi16(a, b), w), round), 14);
      out[k] = _mm_packs_epi32(lo, hi);
    }
    _mm_storeu_si128(reinterpret_cast<__m128i*>(dst + x), _mm_packus_epi16(out[0], out[1]));
  }
  resize_v_scalar(h0, h1, wy0, wy1, dst, x, width);
}

}  // namespace quadnav::image::detail
#endif
