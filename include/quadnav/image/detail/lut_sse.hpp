/// @file
/// Byte LUT apply, SSSE3/SSE4.1 backend (16 bytes per step).
///
/// Two exact methods, both built from 16-entry `pshufb` lookups of the 256-entry table:
/// - blend tree: 16 `pshufb` on the low nibble, then a 4-level `pblendvb` tree that picks one of
///   the 16 results by the high nibble's bits (bit 4, 5, 6, 7 moved to each byte's sign bit).
/// - saturating offset: for slice k, index = sat_u8((x - 16k) + 0x70), which is < 0x80 (kept by
///   `pshufb`) only when x lies in [16k, 16k + 16); other lanes become zero and the 16 results are
///   OR-ed.
/// bench_agc measures both; `lut_row_sse` uses the faster (blend tree, bench/RESULTS.md).
/// The tail shorter than a vector goes to the scalar kernel, so no byte past `n` is touched and
/// in-place use stays exact.
#pragma once

#include "quadnav/simd/backend.hpp"

#if QUADNAV_HAS_SSE
#include <smmintrin.h>

#include <cstddef>
#include <cstdint>

#include "quadnav/image/detail/lut_scalar.hpp"

namespace quadnav::image::detail {

/// The table as 16 vectors of 16 entries.
struct lut_sse_tables {
  __m128i t[16];
  explicit lut_sse_tables(const std::uint8_t* table) noexcept {
    for (int k = 0; k < 16; ++k)
      t[k] = _mm_loadu_si128(reinterpret_cast<const __m128i*>(table + 16 * k));
  }
};

inline __m128i lut16_blend_sse(const lut_sse_tables& tb, __m128i x) noexcept {
  const __m128i lo = _mm_and_si128(x, _mm_set1_epi8(0x0F));
  __m128i r[16];
  for (int k = 0; k < 16; ++k) r[k] = _mm_shuffle_epi8(tb.t[k], lo);
  const __m128i m4 = _mm_slli_epi16(x, 3);  // bit 4 of each byte -> bit 7
  for (int k = 0; k < 8; ++k) r[k] = _mm_blendv_epi8(r[2 * k], r[2 * k + 1], m4);
  const __m128i m5 = _mm_slli_epi16(x, 2);
  for (int k = 0; k < 4; ++k) r[k] = _mm_blendv_epi8(r[2 * k], r[2 * k + 1], m5);
  const __m128i m6 = _mm_slli_epi16(x, 1);
  for (int k = 0; k < 2; ++k) r[k] = _mm_blendv_epi8(r[2 * k], r[2 * k + 1], m6);
  return _mm_blendv_epi8(r[0], r[1], x);
}

inline __m128i lut16_satoff_sse(const lut_sse_tables& tb, __m128i x) noexcept {
  const __m128i bias = _mm_set1_epi8(0x70);
  const __m128i step = _mm_set1_epi8(0x10);
  __m128i acc = _mm_setzero_si128();
  __m128i cur = x;
  for (int k = 0; k < 16; ++k) {
    acc = _mm_or_si128(acc, _mm_shuffle_epi8(tb.t[k], _mm_adds_epu8(cur, bias)));
    cur = _mm_sub_epi8(cur, step);
  }
  return acc;
}

/// Blend-tree kernel (the default SSE method). Same contract as lut_row_scalar.
inline void lut_row_sse_blend(const std::uint8_t* in, std::uint8_t* out, std::ptrdiff_t n,
                              const std::uint8_t* table) noexcept {
  const lut_sse_tables tb(table);
  std::ptrdiff_t i = 0;
  for (; i + 16 <= n; i += 16) {
    const __m128i x = _mm_loadu_si128(reinterpret_cast<const __m128i*>(in + i));
    _mm_storeu_si128(reinterpret_cast<__m128i*>(out + i), lut16_blend_sse(tb, x));
  }
  lut_row_scalar(in + i, out + i, n - i, table);
}

/// Saturating-offset kernel (kept for the benchmark). Same contract as lut_row_scalar.
inline void lut_row_sse_satoff(const std::uint8_t* in, std::uint8_t* out, std::ptrdiff_t n,
                               const std::uint8_t* table) noexcept {
  const lut_sse_tables tb(table);
  std::ptrdiff_t i = 0;
  for (; i + 16 <= n; i += 16) {
    const __m128i x = _mm_loadu_si128(reinterpret_cast<const __m128i*>(in + i));
    _mm_storeu_si128(reinterpret_cast<__m128i*>(out + i), lut16_satoff_sse(tb, x));
  }
  lut_row_scalar(in + i, out + i, n - i, table);
}

inline void lut_row_sse(const std::uint8_t* in, std::uint8_t* out, std::ptrdiff_t n,
                        const std::uint8_t* table) noexcept {
  lut_row_sse_blend(in, out, n, table);
}

}  // namespace quadnav::image::detail

#endif  // QUADNAV_HAS_SSE
