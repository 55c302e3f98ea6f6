/// @file
/// AVX-512 (BW) FAST-9 score row (64 pixels per step); equal to detail/fast_scalar.hpp bit for
/// bit. The computation of fast_avx2.hpp (one arc reduction on the polarity that the
/// opposite-pair minimum selects) with mask registers for the selections, and only the quick
/// 4-pixel rejection: a whole 64-pixel block rarely fails the opposite-pair test where the quick
/// test passed, so that test cost more than it saved (EuRoC frame, all levels, threshold 7:
/// 0.34 against 0.39 ms with it; also faster on a dark LOL frame and on a flat-background photo).
#pragma once

#include "quadnav/simd/backend.hpp"

#if QUADNAV_HAS_AVX512 && QUADNAV_HAS_AVX2 && QUADNAV_HAS_SSE
#include <immintrin.h>

#include <cstddef>
#include <cstdint>

#include "quadnav/features/detail/fast_avx2.hpp"
#include "quadnav/features/detail/fast_scalar.hpp"
#include "quadnav/features/detail/fast_simd_common.hpp"

namespace quadnav::features::detail {

inline void fast9_row_avx512(const std::uint8_t* c, std::ptrdiff_t stride, int n, int threshold,
                             std::uint8_t* out) noexcept {
  if (n < 64) return fast9_row_avx2(c, stride, n, threshold, out);
  std::ptrdiff_t off[16];
  fast_offsets(stride, off);
  const __m512i t = _mm512_set1_epi8(static_cast<char>(threshold));
  const __m512i one = _mm512_set1_epi8(1);
  const __m512i zero = _mm512_setzero_si512();
  auto vmin = [](__m512i a, __m512i b) { return _mm512_min_epu8(a, b); };
  auto vmax = [](__m512i a, __m512i b) { return _mm512_max_epu8(a, b); };
  auto ld = [](const std::uint8_t* p) { return _mm512_loadu_si512(static_cast<const void*>(p)); };
  auto st = [out](int x, __m512i r) { _mm512_storeu_si512(static_cast<void*>(out + x), r); };
  auto block = [&](int x) {
    const std::uint8_t* p = c + x;
    const __m512i v = ld(p);
    // Quick rejection: a 9-arc holds circle pixel 0 or 8, and 4 or 12.
    __m512i q[4];
    QUADNAV_UNROLL
    for (int k = 0; k < 4; ++k) q[k] = ld(p + off[4 * k]);
    auto above = [&](int k) { return _mm512_subs_epu8(_mm512_subs_epu8(q[k], v), t); };
    auto below = [&](int k) { return _mm512_subs_epu8(_mm512_subs_epu8(v, q[k]), t); };
    const __m512i okb = vmin(vmax(above(0), above(2)), vmax(above(1), above(3)));
    const __m512i okd = vmin(vmax(below(0), below(2)), vmax(below(1), below(3)));
    const __m512i ok = _mm512_or_si512(okb, okd);
    if (_mm512_test_epi8_mask(ok, ok) == 0) {
      st(x, zero);
      return;
    }
    // The dark opposite-pair minimum (the polarity selector). The differences are recomputed
    // from (L1-resident) loads below rather than kept, which leaves registers for the arcs.
    __m512i pd = zero;
    QUADNAV_UNROLL
    for (int k = 0; k < 8; ++k) {
      const __m512i r0 = ld(p + off[k]), r1 = ld(p + off[k + 8]);
      const __m512i dd = vmax(_mm512_subs_epu8(v, r0), _mm512_subs_epu8(v, r1));
      pd = k == 0 ? dd : vmin(pd, dd);
    }
    // One arc reduction (see fast_avx2.hpp): the bright differences where pd = 0, else the dark.
    const __mmask64 use_b = _mm512_cmpeq_epi8_mask(pd, zero);
    __m512i e[16];
    QUADNAV_UNROLL
    for (int k = 0; k < 16; ++k) {
      const __m512i r = ld(p + off[k]);
      e[k] = _mm512_mask_subs_epu8(_mm512_subs_epu8(v, r), use_b, r, v);
    }
    const __m512i best = fast_best_arc(e, vmin, vmax);
    const __mmask64 is_corner = _mm512_cmpgt_epu8_mask(best, t);
    st(x, _mm512_maskz_sub_epi8(is_corner, best, one));
  };
  int x = 0;
  for (; x + 64 <= n; x += 64) block(x);
  // The tail: one more vector ending at n (pixels are independent, so recomputing a few is
  // exact and reads nothing outside [c - 3, c + n + 3) on each row).
  if (x < n) block(n - 64);
}

}  // namespace quadnav::features::detail
#endif
