/// @file
/// AVX2 rows of the 7x7 Gaussian; equal to detail/blur_scalar.hpp bit for bit.
#pragma once

#include "quadnav/simd/backend.hpp"

#if QUADNAV_HAS_AVX2 && QUADNAV_HAS_SSE
#include <immintrin.h>

#include <cstdint>

#include "quadnav/image/detail/blur_scalar.hpp"
#include "quadnav/image/detail/blur_sse.hpp"

namespace quadnav::image::detail {

inline void blur_v_avx2(const std::uint8_t* const r[7], std::int16_t* v, int width) noexcept {
  const __m256i k0 = _mm256_set1_epi16(static_cast<short>(gauss7_q7[0]));
  const __m256i k1 = _mm256_set1_epi16(static_cast<short>(gauss7_q7[1]));
  const __m256i k2 = _mm256_set1_epi16(static_cast<short>(gauss7_q7[2]));
  const __m256i k3 = _mm256_set1_epi16(static_cast<short>(gauss7_q7[3]));
  auto ld = [](const std::uint8_t* p) {
    return _mm256_cvtepu8_epi16(_mm_loadu_si128(reinterpret_cast<const __m128i*>(p)));
  };
  int x = 0;
  for (; x + 16 <= width; x += 16) {
    __m256i s = _mm256_mullo_epi16(ld(r[3] + x), k0);
    s = _mm256_add_epi16(s, _mm256_mullo_epi16(_mm256_add_epi16(ld(r[2] + x), ld(r[4] + x)), k1));
    s = _mm256_add_epi16(s, _mm256_mullo_epi16(_mm256_add_epi16(ld(r[1] + x), ld(r[5] + x)), k2));
    s = _mm256_add_epi16(s, _mm256_mullo_epi16(_mm256_add_epi16(ld(r[0] + x), ld(r[6] + x)), k3));
    _mm256_storeu_si256(reinterpret_cast<__m256i*>(v + x), s);
  }
  blur_v_scalar(r, v, x, width);
}

inline void blur_h_avx2(const std::int16_t* v, std::uint8_t* dst, int width) noexcept {
  const __m256i ka = _mm256_set1_epi32(gauss7_q7[3] | (gauss7_q7[2] << 16));
  const __m256i kb = _mm256_set1_epi32(gauss7_q7[1] | (gauss7_q7[0] << 16));
  const __m256i kc = _mm256_set1_epi32(gauss7_q7[1] | (gauss7_q7[2] << 16));
  const __m256i kd = _mm256_set1_epi32(gauss7_q7[3]);
  const __m256i round = _mm256_set1_epi32(1 << 13);
  auto ld = [](const std::int16_t* p) {
    return _mm256_loadu_si256(reinterpret_cast<const __m256i*>(p));
  };
  int x = 0;
  for (; x + 32 <= width; x += 32) {
    __m256i out[2];
    for (int k = 0; k < 2; ++k) {
      const std::int16_t* p = v + x + 16 * k;
      const __m256i a = ld(p - 3), b = ld(p - 2), c = ld(p - 1), d = ld(p), e = ld(p + 1),
                    f = ld(p + 2), g = ld(p + 3), h = ld(p + 4);
      __m256i lo = _mm256_madd_epi16(_mm256_unpacklo_epi16(a, b), ka);
      lo = _mm256_add_epi32(lo, _mm256_madd_epi16(_mm256_unpacklo_epi16(c, d), kb));
      lo = _mm256_add_epi32(lo, _mm256_madd_epi16(_mm256_unpacklo_epi16(e, f), kc));
      lo = _mm256_add_epi32(lo, _mm256_madd_epi16(_mm256_unpacklo_epi16(g, h), kd));
      __m256i hi = _mm256_madd_epi16(_mm256_unpackhi_epi16(a, b), ka);
      hi = _mm256_add_epi32(hi, _mm256_madd_epi16(_mm256_unpackhi_epi16(c, d), kb));
      hi = _mm256_add_epi32(hi, _mm256_madd_epi16(_mm256_unpackhi_epi16(e, f), kc));
      hi = _mm256_add_epi32(hi, _mm256_madd_epi16(_mm256_unpackhi_epi16(g, h), kd));
      lo = _mm256_srai_epi32(_mm256_add_epi32(lo, round), 14);
      hi = _mm256_srai_epi32(_mm256_add_epi32(hi, round), 14);
      out[k] = _mm256_packs_epi32(lo, hi);  // in-lane packing restores x order per lane
    }
    const __m256i p = _mm256_permute4x64_epi64(_mm256_packus_epi16(out[0], out[1]), 0xD8);
    _mm256_storeu_si256(reinterpret_cast<__m256i*>(dst + x), p);
  }
  blur_h_sse(v + x, dst + x, width - x);
}

}  // namespace quadnav::image::detail
#endif
