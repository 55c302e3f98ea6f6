/// @file
/// Byte LUT apply, AVX2 backend (32 bytes per step): the SSE methods of lut_sse.hpp on 256-bit
/// vectors. `vpshufb` looks up within each 128-bit lane, so every 16-entry slice of the table is
/// broadcast to both lanes. Tails: one 16-byte SSE step, then the scalar kernel.
#pragma once

#include "quadnav/simd/backend.hpp"

#if QUADNAV_HAS_AVX2 && QUADNAV_HAS_SSE
#include <immintrin.h>

#include <cstddef>
#include <cstdint>

#include "quadnav/image/detail/lut_scalar.hpp"
#include "quadnav/image/detail/lut_sse.hpp"

namespace quadnav::image::detail {

struct lut_avx2_tables {
  __m256i t[16];
  explicit lut_avx2_tables(const std::uint8_t* table) noexcept {
    for (int k = 0; k < 16; ++k)
      t[k] = _mm256_broadcastsi128_si256(
          _mm_loadu_si128(reinterpret_cast<const __m128i*>(table + 16 * k)));
  }
};

inline __m256i lut32_blend_avx2(const lut_avx2_tables& tb, __m256i x) noexcept {
  const __m256i lo = _mm256_and_si256(x, _mm256_set1_epi8(0x0F));
  __m256i r[16];
  for (int k = 0; k < 16; ++k) r[k] = _mm256_shuffle_epi8(tb.t[k], lo);
  const __m256i m4 = _mm256_slli_epi16(x, 3);
  for (int k = 0; k < 8; ++k) r[k] = _mm256_blendv_epi8(r[2 * k], r[2 * k + 1], m4);
  const __m256i m5 = _mm256_slli_epi16(x, 2);
  for (int k = 0; k < 4; ++k) r[k] = _mm256_blendv_epi8(r[2 * k], r[2 * k + 1], m5);
  const __m256i m6 = _mm256_slli_epi16(x, 1);
  for (int k = 0; k < 2; ++k) r[k] = _mm256_blendv_epi8(r[2 * k], r[2 * k + 1], m6);
  return _mm256_blendv_epi8(r[0], r[1], x);
}

inline __m256i lut32_satoff_avx2(const lut_avx2_tables& tb, __m256i x) noexcept {
  const __m256i bias = _mm256_set1_epi8(0x70);
  const __m256i step = _mm256_set1_epi8(0x10);
  __m256i acc = _mm256_setzero_si256();
  __m256i cur = x;
  for (int k = 0; k < 16; ++k) {
    acc = _mm256_or_si256(acc, _mm256_shuffle_epi8(tb.t[k], _mm256_adds_epu8(cur, bias)));
    cur = _mm256_sub_epi8(cur, step);
  }
  return acc;
}

/// Blend-tree kernel (the default AVX2 method). Same contract as lut_row_scalar.
inline void lut_row_avx2_blend(const std::uint8_t* in, std::uint8_t* out, std::ptrdiff_t n,
                               const std::uint8_t* table) noexcept {
  const lut_avx2_tables tb(table);
  std::ptrdiff_t i = 0;
  for (; i + 32 <= n; i += 32) {
    const __m256i x = _mm256_loadu_si256(reinterpret_cast<const __m256i*>(in + i));
    _mm256_storeu_si256(reinterpret_cast<__m256i*>(out + i), lut32_blend_avx2(tb, x));
  }
  lut_row_sse_blend(in + i, out + i, n - i, table);
}

/// Saturating-offset kernel (kept for the benchmark). Same contract as lut_row_scalar.
inline void lut_row_avx2_satoff(const std::uint8_t* in, std::uint8_t* out, std::ptrdiff_t n,
                                const std::uint8_t* table) noexcept {
  const lut_avx2_tables tb(table);
  std::ptrdiff_t i = 0;
  for (; i + 32 <= n; i += 32) {
    const __m256i x = _mm256_loadu_si256(reinterpret_cast<const __m256i*>(in + i));
    _mm256_storeu_si256(reinterpret_cast<__m256i*>(out + i), lut32_satoff_avx2(tb, x));
  }
  lut_row_sse_satoff(in + i, out + i, n - i, table);
}

inline void lut_row_avx2(const std::uint8_t* in, std::uint8_t* out, std::ptrdiff_t n,
                         const std::uint8_t* table) noexcept {
  lut_row_avx2_blend(in, out, n, table);
}

}  // namespace quadnav::image::detail

#endif  // QUADNAV_HAS_AVX2 && QUADNAV_HAS_SSE
