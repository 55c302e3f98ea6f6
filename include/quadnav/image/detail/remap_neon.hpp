/// @file
/// Remap through a fixed-point table, AArch64 NEON backend (16 pixels per step).
///
/// NEON has no gather: the 2x2 blocks are fetched with scalar 16-bit loads into two small
/// stack arrays, which `vld2q_u8` de-interleaves into p[0] and p[1] vectors (the weight pairs
/// likewise). Horizontal pass `vmull_u8`/`vmlal_u8` (u16, at most 16320), vertical pass
/// `vmull_u16`/`vmlal_u16` (u32), then `vrshrn_n_u32(v, 12)` = (v + 2048) >> 12 and `vmovn`.
/// Exactly the scalar arithmetic; the tail goes to the scalar kernel.
#pragma once

#include "quadnav/simd/backend.hpp"

#if QUADNAV_HAS_NEON
#include <arm_neon.h>

#include <cstddef>
#include <cstdint>
#include <cstring>

#include "quadnav/image/detail/remap_scalar.hpp"

namespace quadnav::image::detail {

inline uint8x8_t remap_blend8_neon(uint8x8_t t0, uint8x8_t t1, uint8x8_t b0, uint8x8_t b1,
                                   uint8x8_t a0, uint8x8_t a1, uint8x8_t c0,
                                   uint8x8_t c1) noexcept {
  const uint16x8_t ht = vmlal_u8(vmull_u8(t0, a0), t1, a1);
  const uint16x8_t hb = vmlal_u8(vmull_u8(b0, a0), b1, a1);
  const uint16x8_t w0 = vmovl_u8(c0);
  const uint16x8_t w1 = vmovl_u8(c1);
  const uint32x4_t v_lo =
      vmlal_u16(vmull_u16(vget_low_u16(ht), vget_low_u16(w0)), vget_low_u16(hb), vget_low_u16(w1));
  const uint32x4_t v_hi = vmlal_u16(vmull_u16(vget_high_u16(ht), vget_high_u16(w0)),
                                    vget_high_u16(hb), vget_high_u16(w1));
  const uint16x8_t r =
      vcombine_u16(vrshrn_n_u32(v_lo, remap_shift), vrshrn_n_u32(v_hi, remap_shift));
  return vmovn_u16(r);
}

inline void remap_row_neon(const std::uint8_t* src, std::ptrdiff_t stride, const std::int16_t* x0,
                           const std::int16_t* y0, const std::uint8_t* wx, const std::uint8_t* wy,
                           std::uint8_t* out, int n) noexcept {
  int i = 0;
  alignas(16) std::uint8_t top[32];
  alignas(16) std::uint8_t bot[32];
  for (; i + 16 <= n; i += 16) {
    for (int k = 0; k < 16; ++k) {
      const std::uint8_t* p = src + static_cast<std::ptrdiff_t>(y0[i + k]) * stride + x0[i + k];
      std::memcpy(&top[2 * k], p, 2);
      std::memcpy(&bot[2 * k], p + stride, 2);
    }
    const uint8x16x2_t t = vld2q_u8(top);
    const uint8x16x2_t b = vld2q_u8(bot);
    const uint8x16x2_t a = vld2q_u8(wx + 2 * i);
    const uint8x16x2_t c = vld2q_u8(wy + 2 * i);
    const uint8x8_t lo = remap_blend8_neon(
        vget_low_u8(t.val[0]), vget_low_u8(t.val[1]), vget_low_u8(b.val[0]), vget_low_u8(b.val[1]),
        vget_low_u8(a.val[0]), vget_low_u8(a.val[1]), vget_low_u8(c.val[0]), vget_low_u8(c.val[1]));
    const uint8x8_t hi =
        remap_blend8_neon(vget_high_u8(t.val[0]), vget_high_u8(t.val[1]), vget_high_u8(b.val[0]),
                          vget_high_u8(b.val[1]), vget_high_u8(a.val[0]), vget_high_u8(a.val[1]),
                          vget_high_u8(c.val[0]), vget_high_u8(c.val[1]));
    vst1q_u8(out + i, vcombine_u8(lo, hi));
  }
  remap_row_scalar(src, stride, x0 + i, y0 + i, wx + 2 * i, wy + 2 * i, out + i, n - i);
}

}  // namespace quadnav::image::detail
#endif
