/// @file
/// SSE4.1 FAST-9 score row (16 pixels per step); equal to detail/fast_scalar.hpp bit for bit.
#pragma once

#include "quadnav/simd/backend.hpp"

#if QUADNAV_HAS_SSE
#include <immintrin.h>

#include <cstddef>
#include <cstdint>

#include "quadnav/features/detail/fast_scalar.hpp"
#include "quadnav/features/detail/fast_simd_common.hpp"

namespace quadnav::features::detail {

inline void fast9_row_sse(const std::uint8_t* c, std::ptrdiff_t stride, int n, int threshold,
                          std::uint8_t* out) noexcept {
  std::ptrdiff_t off[16];
  fast_offsets(stride, off);
  const __m128i t = _mm_set1_epi8(static_cast<char>(threshold));
  const __m128i one = _mm_set1_epi8(1);
  auto vmin = [](__m128i a, __m128i b) { return _mm_min_epu8(a, b); };
  auto vmax = [](__m128i a, __m128i b) { return _mm_max_epu8(a, b); };
  auto ld = [](const std::uint8_t* p) {
    return _mm_loadu_si128(reinterpret_cast<const __m128i*>(p));
  };
  auto block = [&](int x) {
    const std::uint8_t* p = c + x;
    const __m128i v = ld(p);
    // Quick rejection: a 9-arc holds circle pixel 0 or 8, and 4 or 12.
    __m128i q[4];
    QUADNAV_UNROLL
    for (int k = 0; k < 4; ++k) q[k] = ld(p + off[4 * k]);
    auto above = [&](int k) { return _mm_subs_epu8(_mm_subs_epu8(q[k], v), t); };
    auto below = [&](int k) { return _mm_subs_epu8(_mm_subs_epu8(v, q[k]), t); };
    const __m128i okb = vmin(vmax(above(0), above(2)), vmax(above(1), above(3)));
    const __m128i okd = vmin(vmax(below(0), below(2)), vmax(below(1), below(3)));
    const __m128i ok = _mm_or_si128(okb, okd);
    if (_mm_testz_si128(ok, ok)) {
      _mm_storeu_si128(reinterpret_cast<__m128i*>(out + x), _mm_setzero_si128());
      return;
    }
    __m128i b[16], d[16];
    QUADNAV_UNROLL
    for (int k = 0; k < 16; ++k) {
      const __m128i r = ld(p + off[k]);
      b[k] = _mm_subs_epu8(r, v);
      d[k] = _mm_subs_epu8(v, r);
    }
    // One arc reduction instead of two (see fast_avx2.hpp): with the opposite-pair minima pb, pd,
    // the dark score is 0 where pd = 0 and the bright score is 0 where pd > 0.
    __m128i pd = vmax(d[0], d[8]);
    QUADNAV_UNROLL
    for (int k = 1; k < 8; ++k) pd = vmin(pd, vmax(d[k], d[k + 8]));
    const __m128i use_b = _mm_cmpeq_epi8(pd, _mm_setzero_si128());
    __m128i e[16];
    QUADNAV_UNROLL
    for (int k = 0; k < 16; ++k) e[k] = _mm_blendv_epi8(d[k], b[k], use_b);
    const __m128i best = fast_best_arc(e, vmin, vmax);
    const __m128i is_corner = _mm_xor_si128(
        _mm_cmpeq_epi8(_mm_subs_epu8(best, t), _mm_setzero_si128()), _mm_set1_epi8(-1));
    _mm_storeu_si128(reinterpret_cast<__m128i*>(out + x),
                     _mm_and_si128(_mm_sub_epi8(best, one), is_corner));
  };
  int x = 0;
  for (; x + 16 <= n; x += 16) block(x);
  // The tail: one more vector ending at n (pixels are independent, so recomputing a few is
  // exact and reads nothing outside [c - 3, c + n + 3) on each row).
  if (x < n && n >= 16) {
    block(n - 16);
    x = n;
  }
  fast9_row_scalar(c, stride, x, n, threshold, out);
}

}  // namespace quadnav::features::detail
#endif
