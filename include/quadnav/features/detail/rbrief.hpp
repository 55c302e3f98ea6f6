/// @file
/// Steered BRIEF (rBRIEF) with the 31-pixel pattern: the 512 pattern points rotated by the
/// keypoint angle and rounded as OpenCV ORB and ORB-SLAM do (`cvRound(x cos - y sin)`, products
/// not fused), then 256 intensity comparisons on the blurred level.
#pragma once

#include <cmath>
#include <cstddef>
#include <cstdint>

#include <type_traits>

#include "quadnav/features/detail/brief_pattern.hpp"
#include "quadnav/features/detail/fp_barrier.hpp"
#include "quadnav/simd/backend.hpp"

#if QUADNAV_HAS_SSE || QUADNAV_HAS_AVX2
#include <immintrin.h>
#endif
#if QUADNAV_HAS_NEON
#include <arm_neon.h>
#endif

namespace quadnav::features::detail {

/// Round to nearest, ties to even (cvRound's rounding).
inline int round_even(float v) noexcept { return static_cast<int>(std::nearbyint(v)); }

/// The pattern points as floats, point 2i = (x1, y1) and 2i+1 = (x2, y2) of pair i.
struct rbrief_points {
  alignas(64) float x[512];
  alignas(64) float y[512];
  rbrief_points() noexcept {
    for (int i = 0; i < 256; ++i)
      for (int j = 0; j < 2; ++j) {
        x[2 * i + j] = static_cast<float>(brief_pattern_31[i][2 * j]);
        y[2 * i + j] = static_cast<float>(brief_pattern_31[i][2 * j + 1]);
      }
  }
};
inline const rbrief_points& rbrief_pattern_points() noexcept {
  static const rbrief_points points;
  return points;
}

/// Byte offsets of the 512 rotated pattern points: `round(x b + y a) * stride + round(x a - y b)`
/// (a = cos, b = sin), products rounded separately (no FMA), ties to even: OpenCV's rounding.
/// The SIMD versions give the same integers (IEEE products and sums, the same rounding mode).
template <class Backend>
inline void rbrief_offsets(float a, float b, std::ptrdiff_t stride, std::int32_t* off) noexcept {
  const rbrief_points& p = rbrief_pattern_points();
  const int st = static_cast<int>(stride);
#if QUADNAV_HAS_AVX2 && QUADNAV_HAS_SSE
  if constexpr (std::is_same_v<Backend, simd::avx2_t>) {
    const __m256 va = _mm256_set1_ps(a), vb = _mm256_set1_ps(b);
    const __m256i vs = _mm256_set1_epi32(st);
    for (int i = 0; i < 512; i += 8) {
      const __m256 x = _mm256_load_ps(p.x + i), y = _mm256_load_ps(p.y + i);
      __m256 xb = _mm256_mul_ps(x, vb), ya = _mm256_mul_ps(y, va);
      __m256 xa = _mm256_mul_ps(x, va), yb = _mm256_mul_ps(y, vb);
      QUADNAV_FP_BARRIER(xb);
      QUADNAV_FP_BARRIER(ya);
      QUADNAV_FP_BARRIER(xa);
      QUADNAV_FP_BARRIER(yb);
      const __m256i ry = _mm256_cvtps_epi32(_mm256_add_ps(xb, ya));
      const __m256i rx = _mm256_cvtps_epi32(_mm256_sub_ps(xa, yb));
      _mm256_storeu_si256(reinterpret_cast<__m256i*>(off + i),
                          _mm256_add_epi32(_mm256_mullo_epi32(ry, vs), rx));
    }
    return;
  }
#endif
#if QUADNAV_HAS_SSE
  if constexpr (std::is_same_v<Backend, simd::sse_t>) {
    const __m128 va = _mm_set1_ps(a), vb = _mm_set1_ps(b);
    const __m128i vs = _mm_set1_epi32(st);
    for (int i = 0; i < 512; i += 4) {
      const __m128 x = _mm_load_ps(p.x + i), y = _mm_load_ps(p.y + i);
      __m128 xb = _mm_mul_ps(x, vb), ya = _mm_mul_ps(y, va);
      __m128 xa = _mm_mul_ps(x, va), yb = _mm_mul_ps(y, vb);
      QUADNAV_FP_BARRIER(xb);
      QUADNAV_FP_BARRIER(ya);
      QUADNAV_FP_BARRIER(xa);
      QUADNAV_FP_BARRIER(yb);
      const __m128i ry = _mm_cvtps_epi32(_mm_add_ps(xb, ya));
      const __m128i rx = _mm_cvtps_epi32(_mm_sub_ps(xa, yb));
      _mm_storeu_si128(reinterpret_cast<__m128i*>(off + i),
                       _mm_add_epi32(_mm_mullo_epi32(ry, vs), rx));
    }
    return;
  }
#endif
#if QUADNAV_HAS_NEON
  if constexpr (std::is_same_v<Backend, simd::neon_t>) {
    const float32x4_t va = vdupq_n_f32(a), vb = vdupq_n_f32(b);
    const int32x4_t vs = vdupq_n_s32(st);
    for (int i = 0; i < 512; i += 4) {
      const float32x4_t x = vld1q_f32(p.x + i), y = vld1q_f32(p.y + i);
      float32x4_t xb = vmulq_f32(x, vb), ya = vmulq_f32(y, va);
      float32x4_t xa = vmulq_f32(x, va), yb = vmulq_f32(y, vb);
      QUADNAV_FP_BARRIER(xb);
      QUADNAV_FP_BARRIER(ya);
      QUADNAV_FP_BARRIER(xa);
      QUADNAV_FP_BARRIER(yb);
      const int32x4_t ry = vcvtnq_s32_f32(vaddq_f32(xb, ya));
      const int32x4_t rx = vcvtnq_s32_f32(vsubq_f32(xa, yb));
      vst1q_s32(off + i, vmlaq_s32(rx, ry, vs));
    }
    return;
  }
#endif
  for (int i = 0; i < 512; ++i) {
    float xb = p.x[i] * b, ya = p.y[i] * a, xa = p.x[i] * a, yb = p.y[i] * b;
    QUADNAV_FP_BARRIER(xb);
    QUADNAV_FP_BARRIER(ya);
    QUADNAV_FP_BARRIER(xa);
    QUADNAV_FP_BARRIER(yb);
    off[i] = round_even(xb + ya) * st + round_even(xa - yb);
  }
}

/// The 32-byte descriptor of the keypoint at `center` (on the blurred level) with angle
/// `angle_deg`. The caller guarantees 19 readable pixels around the centre.
template <class Backend = simd::best_backend>
inline void rbrief_describe(const std::uint8_t* center, std::ptrdiff_t stride, float angle_deg,
                            std::uint8_t* out) noexcept {
  const float angle = angle_deg * static_cast<float>(3.14159265358979323846 / 180.0);
  const float a = std::cos(angle), b = std::sin(angle);
  alignas(32) std::int32_t off[512];
  rbrief_offsets<Backend>(a, b, stride, off);
  for (int byte = 0; byte < 32; ++byte) {
    unsigned v = 0;
    const std::int32_t* o = off + 16 * byte;
    QUADNAV_UNROLL
    for (int bit = 0; bit < 8; ++bit)
      v |= static_cast<unsigned>(center[o[2 * bit]] < center[o[2 * bit + 1]]) << bit;
    out[byte] = static_cast<std::uint8_t>(v);
  }
}

}  // namespace quadnav::features::detail
