/// @file
/// Keypoint orientation by the intensity centroid (Rosin 1999; Rublee et al. 2011, eq. 2-3) over
/// the circular patch of ORB-SLAM and OpenCV ORB, and OpenCV's fastAtan2 polynomial.
#pragma once

#include <cmath>
#include <cstddef>
#include <cstdint>
#include <cstdlib>

#include <type_traits>

#include "quadnav/features/detail/fp_barrier.hpp"
#include "quadnav/simd/backend.hpp"

#if QUADNAV_HAS_SSE || QUADNAV_HAS_AVX2
#include <immintrin.h>
#endif
#if QUADNAV_HAS_NEON
#include <arm_neon.h>
#endif

namespace quadnav::features::detail {

/// Half widths of the circular patch of radius `half` (15 for a 31-pixel patch): row v spans
/// [-umax[v], umax[v]]. Built as ORB-SLAM and OpenCV build it, symmetric about the diagonal.
inline void circular_patch(int half, int* umax) noexcept {
  const int vmax = static_cast<int>(std::floor(half * std::sqrt(2.0) / 2 + 1));
  const int vmin = static_cast<int>(std::ceil(half * std::sqrt(2.0) / 2));
  const double hp2 = static_cast<double>(half) * half;
  for (int v = 0; v <= vmax; ++v)
    umax[v] = static_cast<int>(std::lround(std::sqrt(hp2 - static_cast<double>(v) * v)));
  for (int v = half, v0 = 0; v >= vmin; --v) {
    while (umax[v0] == umax[v0 + 1]) ++v0;
    umax[v] = v0;
    ++v0;
  }
}

/// Image moments m10 (sum u I) and m01 (sum v I) over the circular patch at `center`.
inline void patch_moments(const std::uint8_t* center, std::ptrdiff_t stride, const int* umax,
                          int half, int& m10, int& m01) noexcept {
  int a = 0, b = 0;
  for (int u = -half; u <= half; ++u) a += u * center[u];
  for (int v = 1; v <= half; ++v) {
    int vsum = 0;
    const int d = umax[v];
    const std::uint8_t* up = center - v * stride;
    const std::uint8_t* dn = center + v * stride;
    for (int u = -d; u <= d; ++u) {
      const int p = dn[u], m = up[u];
      vsum += p - m;
      a += u * (p + m);
    }
    b += v * vsum;
  }
  m10 = a;
  m01 = b;
}

/// Per-row weights of the patch moments for SIMD: for row v (0..30 = -15..15) and column
/// u = -15..16, `wu = u` and `wv = v` inside the circle, 0 outside (and 0 for u = 16).
struct moment_weights {
  alignas(32) std::int8_t wu[31][32];
  alignas(32) std::int8_t wv[31][32];
  alignas(32) std::int16_t wu16[31][32];
  alignas(32) std::int16_t wv16[31][32];
  explicit moment_weights(const int* umax) noexcept {
    for (int r = 0; r < 31; ++r) {
      const int v = r - 15;
      const int d = umax[v < 0 ? -v : v];
      for (int c = 0; c < 32; ++c) {
        const int u = c - 15;
        const bool in = u >= -d && u <= d;
        wu[r][c] = static_cast<std::int8_t>(in ? u : 0);
        wv[r][c] = static_cast<std::int8_t>(in ? v : 0);
        wu16[r][c] = wu[r][c];
        wv16[r][c] = wv[r][c];
      }
    }
  }
};

/// patch_moments with backend `Backend` (radius 15 only); equal to the scalar sums. Reads the 32
/// bytes [x - 15, x + 17) of each of the 31 rows.
template <class Backend>
inline void patch_moments_simd(const std::uint8_t* center, std::ptrdiff_t stride,
                               [[maybe_unused]] const moment_weights& w, const int* umax, int& m10,
                               int& m01) noexcept {
#if QUADNAV_HAS_AVX2 && QUADNAV_HAS_SSE
  if constexpr (std::is_same_v<Backend, simd::avx2_t>) {
    const __m256i ones = _mm256_set1_epi16(1);
    __m256i a10 = _mm256_setzero_si256(), a01 = _mm256_setzero_si256();
    const std::uint8_t* p = center - 15 * stride - 15;
    for (int r = 0; r < 31; ++r, p += stride) {
      const __m256i px = _mm256_loadu_si256(reinterpret_cast<const __m256i*>(p));
      const __m256i su =
          _mm256_maddubs_epi16(px, _mm256_load_si256(reinterpret_cast<const __m256i*>(w.wu[r])));
      const __m256i sv =
          _mm256_maddubs_epi16(px, _mm256_load_si256(reinterpret_cast<const __m256i*>(w.wv[r])));
      a10 = _mm256_add_epi32(a10, _mm256_madd_epi16(su, ones));
      a01 = _mm256_add_epi32(a01, _mm256_madd_epi16(sv, ones));
    }
    auto hsum = [](__m256i v) {
      __m128i s = _mm_add_epi32(_mm256_castsi256_si128(v), _mm256_extracti128_si256(v, 1));
      s = _mm_add_epi32(s, _mm_shuffle_epi32(s, 0x4E));
      s = _mm_add_epi32(s, _mm_shuffle_epi32(s, 0xB1));
      return _mm_cvtsi128_si32(s);
    };
    m10 = hsum(a10);
    m01 = hsum(a01);
    return;
  }
#endif
#if QUADNAV_HAS_SSE
  if constexpr (std::is_same_v<Backend, simd::sse_t>) {
    const __m128i ones = _mm_set1_epi16(1);
    __m128i a10 = _mm_setzero_si128(), a01 = _mm_setzero_si128();
    const std::uint8_t* p = center - 15 * stride - 15;
    for (int r = 0; r < 31; ++r, p += stride) {
      for (int h = 0; h < 2; ++h) {
        const __m128i px = _mm_loadu_si128(reinterpret_cast<const __m128i*>(p + 16 * h));
        const __m128i su = _mm_maddubs_epi16(
            px, _mm_load_si128(reinterpret_cast<const __m128i*>(w.wu[r] + 16 * h)));
        const __m128i sv = _mm_maddubs_epi16(
            px, _mm_load_si128(reinterpret_cast<const __m128i*>(w.wv[r] + 16 * h)));
        a10 = _mm_add_epi32(a10, _mm_madd_epi16(su, ones));
        a01 = _mm_add_epi32(a01, _mm_madd_epi16(sv, ones));
      }
    }
    auto hsum = [](__m128i s) {
      s = _mm_add_epi32(s, _mm_shuffle_epi32(s, 0x4E));
      s = _mm_add_epi32(s, _mm_shuffle_epi32(s, 0xB1));
      return _mm_cvtsi128_si32(s);
    };
    m10 = hsum(a10);
    m01 = hsum(a01);
    return;
  }
#endif
#if QUADNAV_HAS_NEON
  if constexpr (std::is_same_v<Backend, simd::neon_t>) {
    int32x4_t a10 = vdupq_n_s32(0), a01 = vdupq_n_s32(0);
    const std::uint8_t* p = center - 15 * stride - 15;
    for (int r = 0; r < 31; ++r, p += stride) {
      for (int h = 0; h < 2; ++h) {
        const uint8x16_t px = vld1q_u8(p + 16 * h);
        const int16x8_t lo = vreinterpretq_s16_u16(vmovl_u8(vget_low_u8(px)));
        const int16x8_t hi = vreinterpretq_s16_u16(vmovl_u8(vget_high_u8(px)));
        const int16x8_t u0 = vld1q_s16(w.wu16[r] + 16 * h), u1 = vld1q_s16(w.wu16[r] + 16 * h + 8);
        const int16x8_t v0 = vld1q_s16(w.wv16[r] + 16 * h), v1 = vld1q_s16(w.wv16[r] + 16 * h + 8);
        // |pixel * weight| <= 3825 and two of them fit int16: multiply in 16 bits, widen pairs.
        a10 = vpadalq_s16(a10, vmulq_s16(lo, u0));
        a10 = vpadalq_s16(a10, vmulq_s16(hi, u1));
        a01 = vpadalq_s16(a01, vmulq_s16(lo, v0));
        a01 = vpadalq_s16(a01, vmulq_s16(hi, v1));
      }
    }
    m10 = vaddvq_s32(a10);
    m01 = vaddvq_s32(a01);
    return;
  }
#endif
  static_cast<void>(w);  // the scalar sums weigh by position, not by the table
  patch_moments(center, stride, umax, 15, m10, m01);
}

/// OpenCV's `cv::fastAtan2` (degrees in [0, 360), about 0.3 degree accuracy), written out so that
/// angles equal OpenCV's and ORB-SLAM's bit for bit: products not fused on x86 (OpenCV's baseline
/// build), fused on AArch64 (as GCC compiles OpenCV there); both checked against cv::fastAtan2.
inline float fast_atan2_deg(float y, float x) noexcept {
  constexpr float k = static_cast<float>(180.0 / 3.14159265358979323846);
  const float p1 = 0.9997878412794807f * k, p3 = -0.3258083974640975f * k,
              p5 = 0.1555786518463281f * k, p7 = -0.04432655554792128f * k;
  const float eps = static_cast<float>(2.220446049250313e-16);
  const float ax = std::fabs(x), ay = std::fabs(y);
  const bool flat = ax >= ay;
  float c = flat ? ay / (ax + eps) : ax / (ay + eps);
  float c2 = c * c;
  QUADNAV_FP_BARRIER(c2);
#if defined(__aarch64__)
  // OpenCV's AArch64 build fuses the polynomial's multiply-adds (GCC contracts by default there),
  // so the same fused operations reproduce its fastAtan2 bit for bit.
  float t = std::fma(p7, c2, p5);
  t = std::fma(t, c2, p3);
  t = std::fma(t, c2, p1);
#else
  float t = p7 * c2;
  QUADNAV_FP_BARRIER(t);
  t = t + p5;
  t = t * c2;
  QUADNAV_FP_BARRIER(t);
  t = t + p3;
  t = t * c2;
  QUADNAV_FP_BARRIER(t);
  t = t + p1;
#endif
#if defined(__aarch64__)
  float a = flat ? t * c : std::fma(-t, c, 90.f);
#else
  float a = t * c;
  QUADNAV_FP_BARRIER(a);
  if (!flat) a = 90.f - a;
#endif
  if (x < 0) a = 180.f - a;
  if (y < 0) a = 360.f - a;
  return a;
}

}  // namespace quadnav::features::detail
