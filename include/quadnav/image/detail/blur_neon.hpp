/// @file
/// NEON rows of the 7x7 Gaussian; equal to detail/blur_scalar.hpp bit for bit.
#pragma once

#include "quadnav/simd/backend.hpp"

#if QUADNAV_HAS_NEON
#include <arm_neon.h>

#include <cstdint>

#include "quadnav/image/detail/blur_scalar.hpp"

namespace quadnav::image::detail {

inline void blur_v_neon(const std::uint8_t* const r[7], std::int16_t* v, int width) noexcept {
  int x = 0;
  for (; x + 16 <= width; x += 16) {
    for (int half = 0; half < 2; ++half) {
      auto ld = [&](int k) {
        const uint8x16_t q = vld1q_u8(r[k] + x);
        return half == 0 ? vmovl_u8(vget_low_u8(q)) : vmovl_u8(vget_high_u8(q));
      };
      uint16x8_t s = vmulq_n_u16(ld(3), static_cast<std::uint16_t>(gauss7_q7[0]));
      s = vmlaq_n_u16(s, vaddq_u16(ld(2), ld(4)), static_cast<std::uint16_t>(gauss7_q7[1]));
      s = vmlaq_n_u16(s, vaddq_u16(ld(1), ld(5)), static_cast<std::uint16_t>(gauss7_q7[2]));
      s = vmlaq_n_u16(s, vaddq_u16(ld(0), ld(6)), static_cast<std::uint16_t>(gauss7_q7[3]));
      vst1q_s16(v + x + 8 * half, vreinterpretq_s16_u16(s));
    }
  }
  blur_v_scalar(r, v, x, width);
}

inline void blur_h_neon(const std::int16_t* v, std::uint8_t* dst, int width) noexcept {
  int x = 0;
  for (; x + 8 <= width; x += 8) {
    uint16x4_t res[2];
    for (int half = 0; half < 2; ++half) {
      const std::int16_t* p = v + x + 4 * half;
      int32x4_t s = vmull_n_s16(vld1_s16(p), static_cast<std::int16_t>(gauss7_q7[0]));
      // v <= 32640: the sum of two may exceed int16, so the pairs are widened first.
      const int32x4_t s1 = vaddl_s16(vld1_s16(p - 1), vld1_s16(p + 1));
      const int32x4_t s2 = vaddl_s16(vld1_s16(p - 2), vld1_s16(p + 2));
      const int32x4_t s3 = vaddl_s16(vld1_s16(p - 3), vld1_s16(p + 3));
      s = vmlaq_n_s32(s, s1, gauss7_q7[1]);
      s = vmlaq_n_s32(s, s2, gauss7_q7[2]);
      s = vmlaq_n_s32(s, s3, gauss7_q7[3]);
      res[half] = vqrshrun_n_s32(s, 14);
    }
    vst1_u8(dst + x, vqmovn_u16(vcombine_u16(res[0], res[1])));
  }
  blur_h_scalar(v, dst, x, width);
}

}  // namespace quadnav::image::detail
#endif
