/// @file
/// SSE4.1 rows of the 7x7 Gaussian; equal to detail/blur_scalar.hpp bit for bit.
#pragma once

#include "quadnav/simd/backend.hpp"

#if QUADNAV_HAS_SSE
#include <immintrin.h>

#include <cstdint>

#include "quadnav/image/detail/blur_scalar.hpp"

namespace quadnav::image::detail {

inline void blur_v_sse(const std::uint8_t* const r[7], std::int16_t* v, int width) noexcept {
  const __m128i k0 = _mm_set1_epi16(static_cast<short>(gauss7_q7[0]));
  const __m128i k1 = _mm_set1_epi16(static_cast<short>(gauss7_q7[1]));
  const __m128i k2 = _mm_set1_epi16(static_cast<short>(gauss7_q7[2]));
  const __m128i k3 = _mm_set1_epi16(static_cast<short>(gauss7_q7[3]));
  auto ld = [](const std::uint8_t* p) {
    return _mm_cvtepu8_epi16(_mm_loadl_epi64(reinterpret_cast<const __m128i*>(p)));
  };
  int x = 0;
  for (; x + 8 <= width; x += 8) {
    __m128i s = _mm_mullo_epi16(ld(r[3] + x), k0);
    s = _mm_add_epi16(s, _mm_mullo_epi16(_mm_add_epi16(ld(r[2] + x), ld(r[4] + x)), k1));
    s = _mm_add_epi16(s, _mm_mullo_epi16(_mm_add_epi16(ld(r[1] + x), ld(r[5] + x)), k2));
    s = _mm_add_epi16(s, _mm_mullo_epi16(_mm_add_epi16(ld(r[0] + x), ld(r[6] + x)), k3));
    _mm_storeu_si128(reinterpret_cast<__m128i*>(v + x), s);
  }
  blur_v_scalar(r, v, x, width);
}

/// Pairs (v[x-3], v[x-2]), (v[x-1], v[x]), (v[x+1], v[x+2]), (v[x+3], v[x+4]) times
/// (K3, K2), (K1, K0), (K1, K2), (K3, 0) with madd; reads v up to width + 4 + 7.
inline void blur_h_sse(const std::int16_t* v, std::uint8_t* dst, int width) noexcept {
  const __m128i ka = _mm_set1_epi32(gauss7_q7[3] | (gauss7_q7[2] << 16));
  const __m128i kb = _mm_set1_epi32(gauss7_q7[1] | (gauss7_q7[0] << 16));
  const __m128i kc = _mm_set1_epi32(gauss7_q7[1] | (gauss7_q7[2] << 16));
  const __m128i kd = _mm_set1_epi32(gauss7_q7[3]);
  const __m128i round = _mm_set1_epi32(1 << 13);
  auto ld = [](const std::int16_t* p) {
    return _mm_loadu_si128(reinterpret_cast<const __m128i*>(p));
  };
  int x = 0;
  for (; x + 16 <= width; x += 16) {
    __m128i out[2];
    for (int k = 0; k < 2; ++k) {
      const std::int16_t* p = v + x + 8 * k;
      const __m128i a = ld(p - 3), b = ld(p - 2), c = ld(p - 1), d = ld(p), e = ld(p + 1),
                    f = ld(p + 2), g = ld(p + 3), h = ld(p + 4);
      __m128i lo = _mm_madd_epi16(_mm_unpacklo_epi16(a, b), ka);
      lo = _mm_add_epi32(lo, _mm_madd_epi16(_mm_unpacklo_epi16(c, d), kb));
      lo = _mm_add_epi32(lo, _mm_madd_epi16(_mm_unpacklo_epi16(e, f), kc));
      lo = _mm_add_epi32(lo, _mm_madd_epi16(_mm_unpacklo_epi16(g, h), kd));
      __m128i hi = _mm_madd_epi16(_mm_unpackhi_epi16(a, b), ka);
      hi = _mm_add_epi32(hi, _mm_madd_epi16(_mm_unpackhi_epi16(c, d), kb));
      hi = _mm_add_epi32(hi, _mm_madd_epi16(_mm_unpackhi_epi16(e, f), kc));
      hi = _mm_add_epi32(hi, _mm_madd_epi16(_mm_unpackhi_epi16(g, h), kd));
      lo = _mm_srai_epi32(_mm_add_epi32(lo, round), 14);
      hi = _mm_srai_epi32(_mm_add_epi32(hi, round), 14);
      out[k] = _mm_packs_epi32(lo, hi);
    }
    _mm_storeu_si128(reinterpret_cast<__m128i*>(dst + x), _mm_packus_epi16(out[0], out[1]));
  }
  blur_h_scalar(v, dst, x, width);
}

}  // namespace quadnav::image::detail
#endif
