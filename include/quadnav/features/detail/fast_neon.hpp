/// @file
/// NEON FAST-9 score row (16 pixels per step); equal to detail/fast_scalar.hpp bit for bit.
#pragma once

#include "quadnav/simd/backend.hpp"

#if QUADNAV_HAS_NEON
#include <arm_neon.h>

#include <cstddef>
#include <cstdint>

#include "quadnav/features/detail/fast_scalar.hpp"
#include "quadnav/features/detail/fast_simd_common.hpp"

namespace quadnav::features::detail {

inline void fast9_row_neon(const std::uint8_t* c, std::ptrdiff_t stride, int n, int threshold,
                           std::uint8_t* out) noexcept {
  std::ptrdiff_t off[16];
  fast_offsets(stride, off);
  const uint8x16_t t = vdupq_n_u8(static_cast<std::uint8_t>(threshold));
  auto vmin = [](uint8x16_t a, uint8x16_t b) { return vminq_u8(a, b); };
  auto vmax = [](uint8x16_t a, uint8x16_t b) { return vmaxq_u8(a, b); };
  auto block = [&](int x) {
    const std::uint8_t* p = c + x;
    const uint8x16_t v = vld1q_u8(p);
    uint8x16_t q[4];
    QUADNAV_UNROLL
    for (int k = 0; k < 4; ++k) q[k] = vld1q_u8(p + off[4 * k]);
    auto above = [&](int k) { return vqsubq_u8(vqsubq_u8(q[k], v), t); };
    auto below = [&](int k) { return vqsubq_u8(vqsubq_u8(v, q[k]), t); };
    const uint8x16_t okb = vmin(vmax(above(0), above(2)), vmax(above(1), above(3)));
    const uint8x16_t okd = vmin(vmax(below(0), below(2)), vmax(below(1), below(3)));
    if (vmaxvq_u8(vorrq_u8(okb, okd)) == 0) {
      vst1q_u8(out + x, vdupq_n_u8(0));
      return;
    }
    uint8x16_t b[16], d[16];
    QUADNAV_UNROLL
    for (int k = 0; k < 16; ++k) {
      const uint8x16_t r = vld1q_u8(p + off[k]);
      b[k] = vqsubq_u8(r, v);
      d[k] = vqsubq_u8(v, r);
    }
    // One arc reduction instead of two (see fast_avx2.hpp): with the opposite-pair minimum pd,
    // the dark score is 0 where pd = 0 and the bright score is 0 where pd > 0.
    uint8x16_t pd = vmax(d[0], d[8]);
    QUADNAV_UNROLL
    for (int k = 1; k < 8; ++k) pd = vmin(pd, vmax(d[k], d[k + 8]));
    const uint8x16_t use_b = vceqq_u8(pd, vdupq_n_u8(0));
    uint8x16_t e[16];
    QUADNAV_UNROLL
    for (int k = 0; k < 16; ++k) e[k] = vbslq_u8(use_b, b[k], d[k]);
    const uint8x16_t best = fast_best_arc(e, vmin, vmax);
    const uint8x16_t is_corner = vcgtq_u8(best, t);
    vst1q_u8(out + x, vandq_u8(vsubq_u8(best, vdupq_n_u8(1)), is_corner));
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
