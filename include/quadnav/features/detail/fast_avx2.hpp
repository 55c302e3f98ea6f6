/// @file
/// AVX2 FAST-9 score row (32 pixels per step); equal to detail/fast_scalar.hpp bit for bit.
#pragma once

#include "quadnav/simd/backend.hpp"

#if QUADNAV_HAS_AVX2 && QUADNAV_HAS_SSE
#include <immintrin.h>

#include <cstddef>
#include <cstdint>

#include "quadnav/features/detail/fast_scalar.hpp"
#include "quadnav/features/detail/fast_simd_common.hpp"
#include "quadnav/features/detail/fast_sse.hpp"

namespace quadnav::features::detail {

inline void fast9_row_avx2(const std::uint8_t* c, std::ptrdiff_t stride, int n, int threshold,
                           std::uint8_t* out) noexcept {
  std::ptrdiff_t off[16];
  fast_offsets(stride, off);
  const __m256i t = _mm256_set1_epi8(static_cast<char>(threshold));
  const __m256i one = _mm256_set1_epi8(1);
  auto vmin = [](__m256i a, __m256i b) { return _mm256_min_epu8(a, b); };
  auto vmax = [](__m256i a, __m256i b) { return _mm256_max_epu8(a, b); };
  auto ld = [](const std::uint8_t* p) {
    return _mm256_loadu_si256(reinterpret_cast<const __m256i*>(p));
  };
  auto block = [&](int x) {
    const std::uint8_t* p = c + x;
    const __m256i v = ld(p);
    __m256i q[4];
    QUADNAV_UNROLL
    for (int k = 0; k < 4; ++k) q[k] = ld(p + off[4 * k]);
    auto above = [&](int k) { return _mm256_subs_epu8(_mm256_subs_epu8(q[k], v), t); };
    auto below = [&](int k) { return _mm256_subs_epu8(_mm256_subs_epu8(v, q[k]), t); };
    const __m256i okb = vmin(vmax(above(0), above(2)), vmax(above(1), above(3)));
    const __m256i okd = vmin(vmax(below(0), below(2)), vmax(below(1), below(3)));
    const __m256i ok = _mm256_or_si256(okb, okd);
    if (_mm256_testz_si256(ok, ok)) {
      _mm256_storeu_si256(reinterpret_cast<__m256i*>(out + x), _mm256_setzero_si256());
      return;
    }
    __m256i b[16], d[16];
    QUADNAV_UNROLL
    for (int k = 0; k < 16; ++k) {
      const __m256i r = ld(p + off[k]);
      b[k] = _mm256_subs_epu8(r, v);
      d[k] = _mm256_subs_epu8(v, r);
    }
    // Second rejection: a 9-arc holds k or k + 8 for every k, so each of the 8 opposite pairs
    // needs a pixel beyond the threshold.
    __m256i pb = vmax(b[0], b[8]), pd = vmax(d[0], d[8]);
    QUADNAV_UNROLL
    for (int k = 1; k < 8; ++k) {
      pb = vmin(pb, vmax(b[k], b[k + 8]));
      pd = vmin(pd, vmax(d[k], d[k + 8]));
    }
    const __m256i ok2 = _mm256_or_si256(_mm256_subs_epu8(pb, t), _mm256_subs_epu8(pd, t));
    if (_mm256_testz_si256(ok2, ok2)) {
      _mm256_storeu_si256(reinterpret_cast<__m256i*>(out + x), _mm256_setzero_si256());
      return;
    }
    // One arc reduction instead of two: a bright arc with a positive minimum holds both pixels
    // of one opposite pair (its ends), so pd = 0; likewise pb = 0 under a dark arc. Hence the
    // dark score is 0 wherever pd = 0 and the bright score is 0 wherever pd > 0, and the score
    // is the arc reduction of b where pd = 0 and of d elsewhere.
    const __m256i use_b = _mm256_cmpeq_epi8(pd, _mm256_setzero_si256());
    __m256i e[16];
    QUADNAV_UNROLL
    for (int k = 0; k < 16; ++k) e[k] = _mm256_blendv_epi8(d[k], b[k], use_b);
    const __m256i best = fast_best_arc(e, vmin, vmax);
    const __m256i is_corner = _mm256_xor_si256(
        _mm256_cmpeq_epi8(_mm256_subs_epu8(best, t), _mm256_setzero_si256()), _mm256_set1_epi8(-1));
    _mm256_storeu_si256(reinterpret_cast<__m256i*>(out + x),
                        _mm256_and_si256(_mm256_sub_epi8(best, one), is_corner));
  };
  int x = 0;
  for (; x + 32 <= n; x += 32) block(x);
  // The tail: one more vector ending at n (pixels are independent, so recomputing a few is
  // exact and reads nothing outside [c - 3, c + n + 3) on each row).
  if (x < n && n >= 32) {
    block(n - 32);
    x = n;
  }
  fast9_row_sse(c + x, stride, n - x, threshold, out + x);
}

}  // namespace quadnav::features::detail
#endif
