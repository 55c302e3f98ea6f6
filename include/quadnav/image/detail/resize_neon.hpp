/// @file
/// NEON (AArch64) rows of the bilinear downscale; equal to detail/resize_scalar.hpp bit for bit.
#pragma once

#include "quadnav/simd/backend.hpp"

#if QUADNAV_HAS_NEON
#include <arm_neon.h>

#include <cstdint>

#include "quadnav/image/detail/resize_scalar.hpp"

namespace quadnav::image::detail {

/// Table lookups with the same masks as SSE (an index >= 16 gives 0 in `vqtbl1q_u8`).
inline void resize_h_neon(const std::uint8_t* src, const std::int32_t* x0, const std::int16_t* w0,
                          const std::int16_t* w1, const std::int32_t* bases,
                          const std::uint8_t* masks, int nblocks, std::int16_t* h,
                          int width) noexcept {
  for (int b = 0; b < nblocks; ++b) {
    const uint8x16_t s = vld1q_u8(src + bases[b]);
    const uint16x8_t s0 = vreinterpretq_u16_u8(vqtbl1q_u8(s, vld1q_u8(masks + 32 * b)));
    const uint16x8_t s1 = vreinterpretq_u16_u8(vqtbl1q_u8(s, vld1q_u8(masks + 32 * b + 16)));
    const uint16x8_t a = vmulq_u16(s0, vreinterpretq_u16_s16(vld1q_s16(w0 + 8 * b)));
    const uint16x8_t r = vmlaq_u16(a, s1, vreinterpretq_u16_s16(vld1q_s16(w1 + 8 * b)));
    vst1q_s16(h + 8 * b, vreinterpretq_s16_u16(r));
  }
  resize_h_scalar(src, x0, w0, w1, h, 8 * nblocks, width);
}

inline void resize_v_neon(const std::int16_t* h0, const std::int16_t* h1, int wy0, int wy1,
                          std::uint8_t* dst, int width) noexcept {
  const int16x4_t a0 = vdup_n_s16(static_cast<std::int16_t>(wy0));
  const int16x4_t a1 = vdup_n_s16(static_cast<std::int16_t>(wy1));
  int x = 0;
  for (; x + 8 <= width; x += 8) {
    const int16x8_t p = vld1q_s16(h0 + x);
    const int16x8_t q = vld1q_s16(h1 + x);
    int32x4_t lo = vmull_s16(vget_low_s16(p), a0);
    lo = vmlal_s16(lo, vget_low_s16(q), a1);
    int32x4_t hi = vmull_s16(vget_high_s16(p), a0);
    hi = vmlal_s16(hi, vget_high_s16(q), a1);
    // (v + 2^13) >> 14 with v >= 0: a rounding narrowing shift.
    const uint16x4_t l = vqrshrun_n_s32(lo, 14);
    const uint16x4_t hh = vqrshrun_n_s32(hi, 14);
    vst1_u8(dst + x, vqmovn_u16(vcombine_u16(l, hh)));
  }
  resize_v_scalar(h0, h1, wy0, wy1, dst, x, width);
}

}  // namespace quadnav::image::detail
#endif
