/// @file
/// Byte LUT apply, AArch64 NEON backend (16 bytes per step).
///
/// The 256-entry table is four 64-byte slices held in `uint8x16x4_t`. `vqtbl4q_u8` looks up the
/// first slice (indices >= 64 give 0), then `vqtbx4q_u8` looks up slices 1..3 with the index
/// lowered by 64, 128 and 192 (wrapping); `tbx` leaves a lane unchanged when its index is out of
/// range, so each lane ends with exactly the entry of its own slice. The tail goes to the scalar
/// kernel (no byte past `n` is touched; in place stays exact).
#pragma once

#include "quadnav/simd/backend.hpp"

#if QUADNAV_HAS_NEON
#include <arm_neon.h>

#include <cstddef>
#include <cstdint>

#include "quadnav/image/detail/lut_scalar.hpp"

namespace quadnav::image::detail {

inline void lut_row_neon(const std::uint8_t* in, std::uint8_t* out, std::ptrdiff_t n,
                         const std::uint8_t* table) noexcept {
  const uint8x16x4_t t0 = vld1q_u8_x4(table);
  const uint8x16x4_t t1 = vld1q_u8_x4(table + 64);
  const uint8x16x4_t t2 = vld1q_u8_x4(table + 128);
  const uint8x16x4_t t3 = vld1q_u8_x4(table + 192);
  const uint8x16_t k64 = vdupq_n_u8(64);
  std::ptrdiff_t i = 0;
  for (; i + 32 <= n; i += 32) {  // two vectors per step hide the tbl latency
    const uint8x16_t xa = vld1q_u8(in + i);
    const uint8x16_t xb = vld1q_u8(in + i + 16);
    uint8x16_t ra = vqtbl4q_u8(t0, xa);
    uint8x16_t rb = vqtbl4q_u8(t0, xb);
    const uint8x16_t xa1 = vsubq_u8(xa, k64);
    const uint8x16_t xb1 = vsubq_u8(xb, k64);
    ra = vqtbx4q_u8(ra, t1, xa1);
    rb = vqtbx4q_u8(rb, t1, xb1);
    const uint8x16_t xa2 = vsubq_u8(xa1, k64);
    const uint8x16_t xb2 = vsubq_u8(xb1, k64);
    ra = vqtbx4q_u8(ra, t2, xa2);
    rb = vqtbx4q_u8(rb, t2, xb2);
    ra = vqtbx4q_u8(ra, t3, vsubq_u8(xa2, k64));
    rb = vqtbx4q_u8(rb, t3, vsubq_u8(xb2, k64));
    vst1q_u8(out + i, ra);
    vst1q_u8(out + i + 16, rb);
  }
  for (; i + 16 <= n; i += 16) {
    const uint8x16_t x = vld1q_u8(in + i);
    uint8x16_t r = vqtbl4q_u8(t0, x);
    const uint8x16_t x1 = vsubq_u8(x, k64);
    r = vqtbx4q_u8(r, t1, x1);
    const uint8x16_t x2 = vsubq_u8(x1, k64);
    r = vqtbx4q_u8(r, t2, x2);
    r = vqtbx4q_u8(r, t3, vsubq_u8(x2, k64));
    vst1q_u8(out + i, r);
  }
  lut_row_scalar(in + i, out + i, n - i, table);
}

}  // namespace quadnav::image::detail

#endif  // QUADNAV_HAS_NEON
