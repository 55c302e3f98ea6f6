/// @file
/// Remap through a fixed-point table, AVX2 backend (16 pixels per step).
///
/// The 2x2 blocks are fetched with `vpgatherdd`: a 32-bit load per pixel and row. So that no
/// load reaches past the source row, the window starts at xw = min(x0, width - 4) and the pair
/// (p[0], p[1]) is shifted down by 8 (x0 - xw) bits with `vpsrlvd` (the kernel needs a source
/// at least 4 pixels wide; narrower sources use the SSE kernel). The pairs are packed to 16-bit
/// words, then blended as in remap_sse.hpp: `vpmaddubsw`, `vpmaddwd`, rounding shift, packs.
/// Exactly the scalar arithmetic; tails go to the SSE kernel.
#pragma once

#include "quadnav/simd/backend.hpp"

#if QUADNAV_HAS_AVX2 && QUADNAV_HAS_SSE
#include <immintrin.h>

#include <cstddef>
#include <cstdint>

#include "quadnav/image/detail/remap_scalar.hpp"
#include "quadnav/image/detail/remap_sse.hpp"

namespace quadnav::image::detail {

/// 8 (p0 | p1 << 8) words (in 32-bit lanes) of the row pair at `src` for pixels x0/y0[0..8).
inline void remap_gather8_avx2(const std::uint8_t* src, int stride32, __m256i xmax,
                               const std::int16_t* x0, const std::int16_t* y0, __m256i& top,
                               __m256i& bot) noexcept {
  const __m256i x = _mm256_cvtepi16_epi32(_mm_loadu_si128(reinterpret_cast<const __m128i*>(x0)));
  const __m256i y = _mm256_cvtepi16_epi32(_mm_loadu_si128(reinterpret_cast<const __m128i*>(y0)));
  const __m256i xw = _mm256_min_epi32(x, xmax);
  const __m256i sh = _mm256_slli_epi32(_mm256_sub_epi32(x, xw), 3);
  const __m256i addr = _mm256_add_epi32(_mm256_mullo_epi32(y, _mm256_set1_epi32(stride32)), xw);
  const __m256i mask = _mm256_set1_epi32(0xFFFF);
  const int* base = reinterpret_cast<const int*>(src);
  const int* base2 = reinterpret_cast<const int*>(src + stride32);
  top = _mm256_and_si256(_mm256_srlv_epi32(_mm256_i32gather_epi32(base, addr, 1), sh), mask);
  bot = _mm256_and_si256(_mm256_srlv_epi32(_mm256_i32gather_epi32(base2, addr, 1), sh), mask);
}

/// Precondition: src_width >= 4 and the whole source is below 2^31 bytes.
inline void remap_row_avx2(const std::uint8_t* src, std::ptrdiff_t stride, int src_width,
                           const std::int16_t* x0, const std::int16_t* y0, const std::uint8_t* wx,
                           const std::uint8_t* wy, std::uint8_t* out, int n) noexcept {
  int i = 0;
  const int stride32 = static_cast<int>(stride);
  const __m256i xmax = _mm256_set1_epi32(src_width - 4);
  const __m256i round = _mm256_set1_epi32(remap_round);
  const __m256i zero = _mm256_setzero_si256();
  for (; i + 16 <= n; i += 16) {
    __m256i ta, ba, tb, bb;
    remap_gather8_avx2(src, stride32, xmax, x0 + i, y0 + i, ta, ba);
    remap_gather8_avx2(src, stride32, xmax, x0 + i + 8, y0 + i + 8, tb, bb);
    // packus_epi32 interleaves the 128-bit lanes; permute back to pixel order 0..15.
    const __m256i top = _mm256_permute4x64_epi64(_mm256_packus_epi32(ta, tb), 0xD8);
    const __m256i bot = _mm256_permute4x64_epi64(_mm256_packus_epi32(ba, bb), 0xD8);
    const __m256i wxv = _mm256_loadu_si256(reinterpret_cast<const __m256i*>(wx + 2 * i));
    const __m256i wyv = _mm256_loadu_si256(reinterpret_cast<const __m256i*>(wy + 2 * i));
    const __m256i ht = _mm256_maddubs_epi16(top, wxv);
    const __m256i hb = _mm256_maddubs_epi16(bot, wxv);
    // In-lane unpacks: lo holds pixels 0-3 | 8-11, hi 4-7 | 12-15, for h and for wy alike.
    __m256i v_lo =
        _mm256_madd_epi16(_mm256_unpacklo_epi16(ht, hb), _mm256_unpacklo_epi8(wyv, zero));
    __m256i v_hi =
        _mm256_madd_epi16(_mm256_unpackhi_epi16(ht, hb), _mm256_unpackhi_epi8(wyv, zero));
    v_lo = _mm256_srli_epi32(_mm256_add_epi32(v_lo, round), remap_shift);
    v_hi = _mm256_srli_epi32(_mm256_add_epi32(v_hi, round), remap_shift);
    const __m256i w16 = _mm256_packs_epi32(v_lo, v_hi);          // pixels 0-7 | 8-15
    const __m256i b8 = _mm256_packus_epi16(w16, w16);            // 0-7,0-7 | 8-15,8-15
    const __m256i ordered = _mm256_permute4x64_epi64(b8, 0x08);  // qwords 0, 2 first
    _mm_storeu_si128(reinterpret_cast<__m128i*>(out + i), _mm256_castsi256_si128(ordered));
  }
  remap_row_sse(src, stride, x0 + i, y0 + i, wx + 2 * i, wy + 2 * i, out + i, n - i);
}

}  // namespace quadnav::image::detail
#endif
