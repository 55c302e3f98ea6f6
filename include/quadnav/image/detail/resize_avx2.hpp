/// @file
/// AVX2 rows of the bilinear downscale; equal to detail/resize_scalar.hpp bit for bit.
#pragma once

#include "quadnav/simd/backend.hpp"

#if QUADNAV_HAS_AVX2 && QUADNAV_HAS_SSE
#include <immintrin.h>

#include <cstdint>

#include "quadnav/image/detail/resize_scalar.hpp"
#include "quadnav/image/detail/resize_sse.hpp"

namespace quadnav::image::detail {

/// Two 8-output blocks per step, one in each 128-bit lane (the byte shuffle works per lane).
inline void resize_h_avx2(const std::uint8_t* src, const std::int32_t* x0, const std::int16_t* w0,
                          const std::int16_t* w1, const std::int32_t* bases,
                          const std::uint8_t* masks, int nblocks, std::int16_t* h,
                          int width) noexcept {
  int b = 0;
  for (; b + 2 <= nblocks; b += 2) {
    const __m256i s = _mm256_inserti128_si256(
        _mm256_castsi128_si256(_mm_loadu_si128(reinterpret_cast<const __m128i*>(src + bases[b]))),
        _mm_loadu_si128(reinterpret_cast<const __m128i*>(src + bases[b + 1])), 1);
    // masks of block b: [m0 | m1], of block b+1: [m0' | m1']; gather m0 and m0' in one vector.
    const std::uint8_t* m = masks + 32 * b;
    const __m256i m0 = _mm256_inserti128_si256(
        _mm256_castsi128_si256(_mm_loadu_si128(reinterpret_cast<const __m128i*>(m))),
        _mm_loadu_si128(reinterpret_cast<const __m128i*>(m + 32)), 1);
    const __m256i m1 = _mm256_inserti128_si256(
        _mm256_castsi128_si256(_mm_loadu_si128(reinterpret_cast<const __m128i*>(m + 16))),
        _mm_loadu_si128(reinterpret_cast<const __m128i*>(m + 48)), 1);
    const __m256i s0 = _mm256_shuffle_epi8(s, m0);
    const __m256i s1 = _mm256_shuffle_epi8(s, m1);
    const __m256i a =
        _mm256_mullo_epi16(s0, _mm256_loadu_si256(reinterpret_cast<const __m256i*>(w0 + 8 * b)));
    const __m256i c =
        _mm256_mullo_epi16(s1, _mm256_loadu_si256(reinterpret_cast<const __m256i*>(w1 + 8 * b)));
    _mm256_storeu_si256(reinterpret_cast<__m256i*>(h + 8 * b), _mm256_add_epi16(a, c));
  }
  for (; b < nblocks; ++b) {
    const __m128i r = resize_h_block_sse(src, bases[b], masks + 32 * b, w0 + 8 * b, w1 + 8 * b);
    _mm_storeu_si128(reinterpret_cast<__m128i*>(h + 8 * b), r);
  }
  resize_h_scalar(src, x0, w0, w1, h, 8 * nblocks, width);
}

inline void resize_v_avx2(const std::int16_t* h0, const std::int16_t* h1, int wy0, int wy1,
                          std::uint8_t* dst, int width) noexcept {
  const __m256i w = _mm256_set1_epi32(static_cast<int>(static_cast<std::uint32_t>(wy0 & 0xFFFF) |
                                                       (static_cast<std::uint32_t>(wy1) << 16)));
  const __m256i round = _mm256_set1_epi32(1 << 13);
  int x = 0;
  for (; x + 32 <= width; x += 32) {
    __m256i out[2];
    for (int k = 0; k < 2; ++k) {
      const __m256i a = _mm256_loadu_si256(reinterpret_cast<const __m256i*>(h0 + x + 16 * k));
      const __m256i b = _mm256_loadu_si256(reinterpret_cast<const __m256i*>(h1 + x + 16 * k));
      const __m256i lo = _mm256_srai_epi32(
          _mm256_add_epi32(_mm256_madd_epi16(_mm256_unpacklo_epi16(a, b), w), round), 14);
      const __m256i hi = _mm256_srai_epi32(
          _mm256_add_epi32(_mm256_madd_epi16(_mm256_unpackhi_epi16(a, b), w), round), 14);
      out[k] = _mm256_packs_epi32(lo, hi);  // in-lane: x order is restored per 128-bit lane
    }
    const __m256i p = _mm256_permute4x64_epi64(_mm256_packus_epi16(out[0], out[1]), 0xD8);
    _mm256_storeu_si256(reinterpret_cast<__m256i*>(dst + x), p);
  }
  resize_v_sse(h0 + x, h1 + x, wy0, wy1, dst + x, width - x);
}

}  // namespace quadnav::image::detail
#endif
